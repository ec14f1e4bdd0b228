"""One world of the reach task as a ``gymnasium.Env`` (flat or goal-conditioned), and one of
the grasp task."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._brickgrasp import UNSTABLE_REWARD, ReachCore
from ._config import ConfigLike, config_text

#: The keys of every step's ``info``.
INFO_KEYS = ("distance_mm", "rotation_deg", "success", "collision", "joint_limit", "unstable")


def _seed(seed: Any) -> int | None:
    if seed is None:
        return None
    s = int(seed)
    if s < 0 or s >= 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return s


def _root_seed(seed: Any) -> int:
    """The constructor's root seed: ``seed`` itself, or fresh OS entropy for ``None``
    (Gymnasium's convention), so that unseeded envs made side by side (a
    ``SyncVectorEnv``, an evaluation env beside a training one) are different worlds."""
    s = _seed(seed)
    return int(np.random.SeedSequence().entropy) % 2**64 if s is None else s


def _box(bounds: tuple[np.ndarray, np.ndarray]) -> spaces.Box:
    low, high = bounds
    return spaces.Box(low=low, high=high, dtype=np.float32)


class _WorkcellEnv(gym.Env):
    """What the reach and the grasp env share: one world of ``task.kind`` ``_KIND``."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    _KIND = "reach"

    def __init__(
        self,
        config: ConfigLike = None,
        seed: int | None = None,
        render_mode: str | None = None,
        render_width: int = 640,
        render_height: int = 480,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: only 'rgb_array' (or None) is supported")
        text, origin = config_text(config)
        #: The root seed the worlds were built from (drawn when ``seed`` was None).
        self.root_seed = _root_seed(seed)
        self._core = ReachCore(text, origin, self.root_seed, self._KIND)
        self.render_mode = render_mode
        self.render_width = int(render_width)
        self.render_height = int(render_height)
        self.metadata = dict(self.metadata, render_fps=round(1.0 / self._core.control_period_s))
        b = self._core.bounds()
        self.observation_space = _box(b["observation"])
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._core.act_dim,), dtype=np.float32)
        self._bounds = b

    @property
    def max_steps(self) -> int:
        """The episode length limit, control steps."""
        return self._core.max_steps

    def config_toml(self) -> str:
        """The resolved configuration as TOML (every key, defaults filled in)."""
        return self._core.config_toml()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode. ``options={"eval_episode": k}`` starts held-out evaluation
        episode ``k``, the target pose that ``brickgrasp eval`` and ``render --episode k``
        use (from ``train.eval_seed``); the next plain ``reset()`` continues from there."""
        seed = _seed(seed)  # a bad seed is our ValueError before Gymnasium's error
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"eval_episode"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: ['eval_episode']")
        if "eval_episode" in options:
            if seed is not None:
                raise ValueError("reset: give either seed or options['eval_episode'], not both")
            k = int(options["eval_episode"])
            if k < 0:
                raise ValueError(f"eval_episode must be >= 0, got {k}")
            return self._core.reset_eval(k), {}
        return self._core.reset(seed), {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float32)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action of shape {a.shape}: this env takes {self.action_space.shape}")
        obs, reward, terminated, truncated, info = self._core.step(a)
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            gym.logger.warn("render() needs render_mode='rgb_array'")
            return None
        return self._core.render(self.render_width, self.render_height)

    def render_adapter(self) -> str | None:
        """The graphics adapter the renderer runs on (``None`` before the first render)."""
        return self._core.render_adapter()


class ReachEnv(_WorkcellEnv):
    """The study's reach task: a KUKA KR 50 R2500 moves its tool to a brick's grasp pose.

    ``config``: ``None`` (the defaults), a path to a TOML file, or TOML text; the same
    keys as ``brickgrasp train --config`` (``task.kind`` must be "reach", the default).
    ``seed``: the root seed; the world's targets come from ``seed::derive(seed, "world",
    0)``, as world 0 of ``train --seed``. ``reset(seed=s)`` rebuilds the world from root
    seed ``s``; ``reset()`` draws the next target from the world's own stream. Episodes
    end by themselves: ``terminated`` on success (or a configured failure), ``truncated``
    at ``task.max_steps``.

    Observation: ``task.observation`` ("relative": 18 values, "study": 12), actions: one
    joint-target change per arm joint (6 for the default arm) in [-1, 1]; ``info``:
    distance_mm, rotation_deg, success, collision, joint_limit, unstable.
    ``render_mode="rgb_array"``: ``render()`` returns the current state drawn by the
    crate's wgpu renderer, ``(height, width, 3)`` uint8.
    """

    _KIND = "reach"

    # The goal-conditioned view of the task (the Env trait's goal methods).

    def achieved_goal(self) -> np.ndarray:
        """The TCP pose: position (m, base frame) then unit quaternion ``(x, y, z, w)``."""
        return self._core.achieved_goal()

    def desired_goal(self) -> np.ndarray:
        """The episode's grasp pose, in the same layout."""
        return self._core.desired_goal()

    def relabel_observation(self, obs, achieved_goal, desired_goal) -> np.ndarray:
        """Task observations ``(N, obs_dim)`` (or one) as if seen with other goals."""
        o = np.asarray(obs, dtype=np.float32)
        one = o.ndim == 1
        out = self._core.relabel_observation(
            np.atleast_2d(o),
            np.atleast_2d(np.asarray(achieved_goal, dtype=np.float32)),
            np.atleast_2d(np.asarray(desired_goal, dtype=np.float32)),
        )
        return out[0] if one else out

    def compute_reward(self, achieved_goal, desired_goal, info) -> float | np.ndarray:
        """The task's reward for reaching ``achieved_goal`` when ``desired_goal`` was asked.

        Goals are ``(7,)`` or ``(N, 7)``; ``info`` is a step's info dict, a sequence of them
        (one per pair), or ``None``: its ``joint_limit`` and ``collision`` flags are charged
        as the objective says, and a pair flagged ``unstable`` (the physics blew up) gets
        ``UNSTABLE_REWARD`` and no success whatever its goals. Returns a float for one pair,
        else an ``(N,)`` float32 array.
        """
        rewards, _ = self._goal_reward(achieved_goal, desired_goal, info)
        return rewards

    def compute_terminated(self, achieved_goal, desired_goal, info) -> bool | np.ndarray:
        """Whether the pair is a success (which ends the episode)."""
        _, success = self._goal_reward(achieved_goal, desired_goal, info)
        return success

    def compute_truncated(self, achieved_goal, desired_goal, info) -> bool | np.ndarray:
        """Goals never truncate; the time limit does (the env reports it in ``step``)."""
        n = np.asarray(achieved_goal).reshape(-1, 7).shape[0]
        return False if np.ndim(achieved_goal) == 1 else np.zeros(n, dtype=bool)

    def _goal_reward(self, achieved_goal, desired_goal, info):
        a = np.asarray(achieved_goal, dtype=np.float32)
        one = a.ndim == 1
        a = np.atleast_2d(a)
        d = np.atleast_2d(np.asarray(desired_goal, dtype=np.float32))
        n = a.shape[0]
        jl, co, unstable = _info_flags(info, n)
        rewards, success = self._core.goal_reward(a, d, jl, co)
        # A blown-up step reports the desired goal as achieved (its tool pose is not a
        # number): relabelled, it must stay the failure step() called it.
        rewards[unstable] = UNSTABLE_REWARD
        success[unstable] = False
        if one:
            return float(rewards[0]), bool(success[0])
        return rewards, success


class GraspEnv(_WorkcellEnv):
    """The whole pick (``task.kind = "grasp"``): reach the pre-grasp pose over the brick,
    approach, close the gripper, lift and hold; the brick is dynamic, in its support.

    Same arguments as ``ReachEnv``; the config's ``task.kind`` is set to "grasp" (a
    config naming another task is an error), ``[grasp]`` holds the task's keys and
    ``grasp.max_steps`` the episode length. Observation: the reach task's block (joint
    angles, then the ``task.observation`` block towards the current phase's target),
    the phase one-hot (reach, approach, close, lift, hold), how far the fingers have
    closed (fraction of the stroke) and the mean pad force (fraction of the grip force).
    Those two have no bounds in the space: a contact can push harder than the finger
    motors, and an arm slammed into the ground pushes the fingers past their stroke's
    joint limits (measured: -0.7 to 3.9 strokes under random actions; 0 to 1 in a pick). Action: the reach
    task's joint actions and the gripper (> 0 closes, else opens). ``terminated`` when
    the hold is done (``info["success"]`` says whether the brick came along), otherwise
    ``truncated`` at ``grasp.max_steps``. ``reset(options={"eval_episode": k})`` is
    the brick pose of ``brickgrasp eval --task grasp``'s episode ``k``.
    """

    _KIND = "grasp"


def _info_flags(info, n: int):
    """``joint_limit``, ``collision`` and ``unstable`` of ``n`` goal pairs from ``info``:
    one step's info dict (applied to every pair), a dict of ``(n,)`` arrays (a vector
    env's info), or a sequence of ``n`` info dicts (what HER replay buffers pass).
    ``None``: not set."""
    keys = ("joint_limit", "collision", "unstable")
    if info is None:
        return None, None, np.zeros(n, dtype=bool)
    if isinstance(info, dict):
        def flag(key):
            return np.ascontiguousarray(np.broadcast_to(np.asarray(info.get(key, False), dtype=bool), (n,)))

        return tuple(flag(k) for k in keys)
    infos = list(np.asarray(info, dtype=object).reshape(-1))
    if len(infos) != n:
        raise ValueError(f"info has {len(infos)} entries for {n} goal pairs")
    return tuple(np.array([bool(i.get(k, False)) for i in infos], dtype=bool) for k in keys)


class ReachGoalEnv(ReachEnv):
    """The reach task with goal-conditioned observations, as HER implementations expect.

    Observations are dicts: ``observation`` is the goal-independent state (the six joint
    angles, rad), ``achieved_goal`` the TCP pose and ``desired_goal`` the grasp pose
    (position m, then quaternion x, y, z, w). Replacing ``desired_goal`` therefore
    relabels a transition exactly, and ``compute_reward`` recomputes its reward with the
    same objective as ``step``. ``task_observation`` rebuilds the flat observation of
    ``ReachEnv`` from a dict. Same arguments as ``ReachEnv``.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._joint_dim = self._core.act_dim
        flat = self._bounds["observation"]
        joints = (flat[0][: self._joint_dim], flat[1][: self._joint_dim])
        self.observation_space = spaces.Dict(
            {
                "observation": _box(joints),
                "achieved_goal": _box(self._bounds["achieved_goal"]),
                "desired_goal": _box(self._bounds["desired_goal"]),
            }
        )

    def _dict(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "observation": flat[: self._joint_dim].copy(),
            "achieved_goal": self._core.achieved_goal(),
            "desired_goal": self._core.desired_goal(),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = super().reset(seed=seed, options=options)
        return self._dict(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return self._dict(obs), reward, terminated, truncated, info

    def task_observation(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The flat task observation (as ``ReachEnv`` gives it) of a dict observation."""
        joints = np.asarray(obs["observation"], dtype=np.float32)
        flat = np.concatenate([joints, np.zeros(self._core.obs_dim - self._joint_dim, np.float32)])
        return self.relabel_observation(flat, obs["achieved_goal"], obs["desired_goal"])
