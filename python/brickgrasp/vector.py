"""N worlds of the reach (or grasp) task behind Gymnasium's vector API, stepped in Rust
threads."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._brickgrasp import VecReachCore
from ._config import ConfigLike, config_text
from .envs import _root_seed, _seed


class VecReachEnv(VectorEnv):
    """``num_envs`` reach worlds stepped by one call: the crate's ``VecEnv``, on its own
    threads with the GIL released.

    World ``i`` is seeded as world ``i`` of ``brickgrasp train --seed seed``
    (``seed::derive(seed, "world", i)``); ``reset(seed=s)`` rebuilds every world from root
    seed ``s`` (one int, not a list). ``threads``: workers stepping the worlds (0 = one per
    core, 1 = the calling thread). Autoreset is Gymnasium's ``SAME_STEP`` mode: a world
    whose episode ends starts its next one in the same step; its true last observation is
    ``infos["final_obs"][i]`` (masked by ``infos["_final_obs"]``) and its last info is in
    ``infos["final_info"]`` (masked by ``done``); at the top level such a world shows its
    reset's info, which is empty, so its ``_key`` masks are False. ``infos`` holds
    ``(num_envs,)`` arrays of distance_mm, rotation_deg, success, collision, joint_limit,
    unstable, and the transition's ``achieved_goal`` and ``desired_goal`` ``(num_envs, 7)``
    (reach task only).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}
    _KIND = "reach"

    def __init__(
        self,
        num_envs: int = 8,
        config: ConfigLike = None,
        seed: int | None = None,
        threads: int = 0,
        max_episode_steps: int | None = None,
    ):
        if max_episode_steps is not None:
            raise ValueError("max_episode_steps: set task.max_steps in the config instead")
        text, origin = config_text(config)
        #: The root seed the worlds were built from (drawn when ``seed`` was None).
        self.root_seed = _root_seed(seed)
        self._core = VecReachCore(int(num_envs), text, origin, self.root_seed, int(threads), self._KIND)
        self.num_envs = self._core.num_envs
        low, high = self._core.bounds()["observation"]
        self.single_observation_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(self._core.act_dim,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset every world (``options`` are not used)."""
        if seed is not None and not np.isscalar(seed):
            raise ValueError("seed: one root seed (an int) seeds all worlds; lists are not supported")
        seed = _seed(seed)
        super().reset(seed=seed)
        return self._core.reset(seed), {}

    def step(self, actions):
        obs, rewards, terminated, truncated, final_obs, raw = self._core.step(
            np.asarray(actions, dtype=np.float32).reshape(self.num_envs, -1)
        )
        done = terminated | truncated
        # As Gymnasium's SyncVectorEnv in same-step mode: at the top level a world that
        # just reset shows its reset's info (ours has none, so its masks are False), and
        # the step's own info goes to final_info.
        infos: dict[str, Any] = {}
        for key, value in raw.items():
            infos[key] = value
            infos["_" + key] = ~done
        if done.any():
            finals = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                finals[i] = final_obs[i]
            infos["final_obs"] = finals
            infos["_final_obs"] = done
            final_info: dict[str, Any] = {}
            for key, value in raw.items():
                final_info[key] = value
                final_info["_" + key] = done
            infos["final_info"] = final_info
            infos["_final_info"] = done
        return obs, rewards, terminated, truncated, infos


class VecGraspEnv(VecReachEnv):
    """``num_envs`` worlds of the grasp task (``brickgrasp.GraspEnv``) stepped by one call;
    otherwise as ``VecReachEnv`` (no goals in ``infos``)."""

    _KIND = "grasp"
