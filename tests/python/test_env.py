"""The single-world envs against Gymnasium's API and checker."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import brickgrasp
from brickgrasp import GraspEnv, ReachEnv, ReachGoalEnv, VecReachEnv


def test_check_env_passes_for_the_flat_env():
    check_env(ReachEnv(seed=1), skip_render_check=True)


def test_check_env_passes_for_the_goal_env():
    check_env(ReachGoalEnv(seed=1), skip_render_check=True)


def test_check_env_passes_for_the_grasp_env():
    check_env(GraspEnv(config="[grasp]\nmax_steps = 40\n", seed=1), skip_render_check=True)


def test_registered_ids_make_the_envs():
    env = gym.make("brickgrasp/Reach-v0", seed=2)
    assert isinstance(env.unwrapped, ReachEnv)
    obs, info = env.reset(seed=5)
    assert obs.shape == (18,) and obs.dtype == np.float32
    goal = gym.make("brickgrasp/ReachGoal-v0")
    assert isinstance(goal.unwrapped, ReachGoalEnv)
    assert set(goal.observation_space.spaces) == {"observation", "achieved_goal", "desired_goal"}
    grasp = gym.make("brickgrasp/Grasp-v0", seed=2)
    assert isinstance(grasp.unwrapped, GraspEnv)
    obs, _ = grasp.reset(seed=5)
    # The reach block, the phase one-hot (5), the closing and the pad force; 6 joints
    # and the gripper.
    assert obs.shape == (25,) and grasp.action_space.shape == (7,)
    assert obs[18] == 1.0 and np.all(obs[19:23] == 0.0)


def test_spaces_have_the_true_bounds():
    env = ReachEnv()
    space = env.observation_space
    assert space.shape == (18,) and space.dtype == np.float32
    # Joint ranges (A1 +-185 deg) plus the 2 deg slack; rotation vector within pi;
    # the tanh channels within 1.
    assert np.isclose(space.high[0], np.radians(187.0), atol=1e-5)
    assert np.isclose(space.low[1], np.radians(-177.0), atol=1e-5)
    assert np.allclose(space.high[9:12], np.pi, atol=1e-6)
    assert np.all(space.low[12:] == -1.0) and np.all(space.high[12:] == 1.0)
    assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    assert env.action_space.shape == (6,)
    assert np.all(env.action_space.low == -1.0) and np.all(env.action_space.high == 1.0)
    study = ReachEnv(config="[task]\nobservation = 'study'\n")
    assert study.observation_space.shape == (12,)
    # Target angles: altitude 0..90 deg, 0, azimuth -90..0 deg.
    assert np.isclose(study.observation_space.high[9], np.pi / 2, atol=1e-6)
    assert study.observation_space.low[10] == 0.0 == study.observation_space.high[10]
    assert np.isclose(study.observation_space.low[11], -np.pi / 2, atol=1e-6)


def test_random_rollout_stays_in_the_spaces_and_reports_info(short_config):
    env = ReachEnv(config=short_config, seed=3)
    env.action_space.seed(0)
    obs, _ = env.reset()
    ends = 0
    for _ in range(60):
        assert env.observation_space.contains(obs)
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(reward, float) and reward <= 1.0
        assert set(info) == set(brickgrasp.envs.INFO_KEYS)
        assert info["distance_mm"] > 0.0 and 0.0 <= info["rotation_deg"] <= 180.0
        if terminated or truncated:
            ends += 1
            obs, _ = env.reset()
    assert ends == 3  # 60 steps of 20-step episodes


def test_reset_with_a_seed_repeats_and_without_continues():
    env = ReachEnv(seed=4)
    a, _ = env.reset(seed=9)
    b, _ = env.reset()
    c, _ = env.reset(seed=9)
    assert np.array_equal(a, c)
    assert not np.array_equal(a, b)
    # The constructor's seed is the first reset's seed.
    d, _ = ReachEnv(seed=9).reset()
    assert np.array_equal(a, d)


def test_config_from_a_file_a_string_and_bad_input(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text("[task]\nmax_steps = 7\n")
    assert ReachEnv(config=path).max_steps == 7
    assert ReachEnv(config=str(path)).max_steps == 7
    assert ReachEnv(config="[task]\nmax_steps = 9").max_steps == 9
    assert "max_steps = 9" in ReachEnv(config="[task]\nmax_steps = 9").config_toml()
    with pytest.raises(ValueError, match="no_such_key"):
        ReachEnv(config="[task]\nno_such_key = 1\n")
    with pytest.raises(ValueError, match="max_steps"):
        ReachEnv(config="[task]\nmax_steps = 0\n")
    with pytest.raises(ValueError, match="has no Python env"):
        ReachEnv(config="[task]\nkind = 'point'\n")
    with pytest.raises(ValueError, match="has no Python env"):
        GraspEnv(config="[task]\nkind = 'point'\n")
    with pytest.raises(ValueError, match="GraspEnv"):
        ReachEnv(config="[task]\nkind = 'grasp'\n")
    # The grasp env reads [grasp]; its episode length is grasp.max_steps.
    assert GraspEnv(config="[task]\nkind = 'grasp'\n[grasp]\nmax_steps = 11\n").max_steps == 11
    with pytest.raises(ValueError, match="no_such_key"):
        GraspEnv(config="[grasp]\nno_such_key = 1\n")
    with pytest.raises(FileNotFoundError):
        ReachEnv(config=tmp_path / "missing.toml")
    env = ReachEnv()
    env.reset()
    with pytest.raises(ValueError, match=r"action of shape \(3,\)"):
        env.step(np.zeros(3, np.float32))
    # Six values in another shape used to be flattened into an action.
    with pytest.raises(ValueError, match=r"action of shape \(2, 3\)"):
        env.step(np.zeros((2, 3), np.float32))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)


def test_goal_env_rewards_recompute_the_step_rewards(short_config):
    env = ReachGoalEnv(config=short_config, seed=6)
    obs, _ = env.reset()
    rng = np.random.default_rng(0)
    achieved, desired, infos, rewards = [], [], [], []
    for _ in range(15):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 6))
        assert env.observation_space.contains(obs)
        one = env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        assert isinstance(one, float)
        # Goals travel as f32, the step's reward from f64 errors: equal to rounding.
        assert abs(one - reward) < 1e-4
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
    batch = env.compute_reward(np.array(achieved), np.array(desired), np.array(infos))
    assert batch.shape == (15,)
    assert np.allclose(batch, rewards, atol=1e-4)
    # A goal reached exactly is a success and pays the success reward.
    hit = env.compute_reward(np.array(achieved), np.array(achieved), None)
    assert np.all(hit > 0.9)
    assert np.all(env.compute_terminated(np.array(achieved), np.array(achieved), None))
    # A blown-up step reports the desired goal as achieved; relabelled, it must stay the
    # failure the step was (it used to score as a success).
    blown = [dict(i, unstable=True) for i in infos]
    relabelled = env.compute_reward(np.array(achieved), np.array(achieved), np.array(blown))
    assert np.all(relabelled == brickgrasp.UNSTABLE_REWARD)
    assert not np.any(env.compute_terminated(np.array(achieved), np.array(achieved), blown[0]))
    # The flat observation is rebuilt from the dict exactly as ReachEnv reports it.
    flat = ReachEnv(config=short_config, seed=6)
    flat.reset()
    fobs = None
    rng = np.random.default_rng(0)
    for _ in range(15):
        fobs, *_ = flat.step(rng.uniform(-1, 1, 6))
    assert np.allclose(env.task_observation(obs), fobs, atol=1e-5)


def test_render_draws_the_workcell():
    env = ReachEnv(render_mode="rgb_array", render_width=160, render_height=120)
    env.reset(seed=1)
    try:
        frame = env.render()
    except RuntimeError as e:  # no graphics adapter on this machine
        from conftest import strict

        if strict():
            raise
        pytest.skip(f"no adapter: {e}")
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    # Not a blank image: ground, arm and brick differ in colour.
    assert frame.std() > 5.0
    env.step(np.ones(6, np.float32))
    for _ in range(10):
        env.step(np.ones(6, np.float32))
    moved = env.render()
    assert np.abs(moved.astype(int) - frame.astype(int)).sum() > 0
    assert env.render_adapter()
    assert ReachEnv().render() is None


def test_grasp_env_steps_the_pick_and_its_spaces_hold():
    env = GraspEnv(config="[grasp]\nmax_steps = 30\n", seed=3)
    space = env.observation_space
    assert np.all(space.low[18:23] == 0.0) and np.all(space.high[18:23] == 1.0)
    # The closing and the pad force are not bounded by the physics (see GraspEnv).
    assert space.low[23] == -np.inf and space.high[23] == np.inf
    assert space.high[24] == np.inf and space.low[24] == 0.0
    # The lift pose is above every pre-grasp pose: the target block's z reaches higher
    # than the reach task's.
    assert space.high[8] > ReachEnv().observation_space.high[8]
    obs, _ = env.reset(options={"eval_episode": 4})
    again, _ = env.reset(options={"eval_episode": 4})
    assert np.array_equal(obs, again)
    closed = []
    for t in range(30):
        # Close the gripper (last action > 0) from step 10 on; the arm holds still.
        action = np.zeros(7, np.float32)
        action[6] = 1.0 if t >= 10 else -1.0
        obs, reward, terminated, truncated, info = env.step(action)
        assert space.contains(obs)
        assert set(info) == set(brickgrasp.envs.INFO_KEYS)
        # No phase is done: the reward is the reach task's cost towards the pre-grasp
        # pose (never positive), with no phase reward on top.
        assert reward < 0.0
        closed.append(obs[23])
    assert truncated and not terminated and not info["success"]
    assert obs[18] == 1.0  # still reaching
    # The fingers closed: their stroke fraction rose from open to (nearly) shut.
    assert closed[9] < 0.05 and closed[-1] > 0.5
    assert not hasattr(env, "compute_reward")


def test_unseeded_envs_side_by_side_are_different_worlds():
    # Every unseeded env used to be world 0 of seed 0: a SyncVectorEnv of them stepped
    # N copies of one world.
    a, b = ReachEnv(), ReachEnv()
    assert a.root_seed != b.root_seed
    assert not np.array_equal(a.reset()[0], b.reset()[0])
    again = ReachEnv(seed=a.root_seed)
    assert np.array_equal(again.reset()[0], ReachEnv(seed=a.root_seed).reset()[0])
    v = VecReachEnv(2)
    assert v.root_seed != VecReachEnv(2).root_seed
