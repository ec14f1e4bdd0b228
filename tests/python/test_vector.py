"""The vector env: N worlds in one call, the same worlds as N single envs."""

import gymnasium as gym
import numpy as np
import pytest

from brickgrasp import GraspEnv, ReachEnv, VecGraspEnv, VecReachEnv


def test_vector_env_runs_and_resets_worlds_in_the_same_step(short_config):
    envs = VecReachEnv(4, config=short_config, seed=1, threads=2)
    assert envs.num_envs == 4
    assert envs.observation_space.shape == (4, 18)
    assert envs.action_space.shape == (4, 6)
    obs, _ = envs.reset()
    envs.action_space.seed(1)
    finals = 0
    for t in range(45):
        assert envs.observation_space.contains(obs)
        obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
        assert rewards.shape == (4,) and rewards.dtype == np.float32
        done = terminated | truncated
        # A world that reset this step has no info of its own at the top level; its
        # last step's is in final_info (goals included), as SyncVectorEnv does it.
        assert infos["distance_mm"].shape == (4,)
        assert np.array_equal(infos["_distance_mm"], ~done)
        assert infos["achieved_goal"].shape == (4, 7)
        if done.any():
            final = infos["final_info"]
            assert np.array_equal(final["_distance_mm"], done)
            assert final["desired_goal"].shape == (4, 7) and np.array_equal(final["_desired_goal"], done)
        if (t + 1) % 20 == 0:
            assert truncated.all()
            assert infos["_final_obs"].all()
            finals += 1
            for i in range(4):
                assert envs.single_observation_space.contains(infos["final_obs"][i])
            # The new episodes start where the arm starts: the joints are home again.
            assert np.allclose(obs[:, :6], obs[0, :6])
        else:
            assert not done.any() and "final_obs" not in infos
    assert finals == 2
    envs.close()


def test_vector_worlds_are_the_single_envs_with_the_same_seeds(short_config):
    n, seed = 3, 11
    envs = VecReachEnv(n, config=short_config, seed=seed, threads=2)
    obs, _ = envs.reset()
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, size=(30, n, 6)).astype(np.float32)
    vec_obs, vec_rew = [obs], []
    for a in actions:
        obs, rew, *_ = envs.step(a)
        vec_obs.append(obs)
        vec_rew.append(rew)
    # World i of the vector env is world i of `train --seed` and of the reference
    # rollout; world 0 is also the single env of the same seed.
    single = ReachEnv(config=short_config, seed=seed)
    o, _ = single.reset()
    assert np.array_equal(o, vec_obs[0][0])
    for t, a in enumerate(actions):
        o, r, term, trunc, _ = single.step(a[0])
        if term or trunc:
            o, _ = single.reset()
        assert np.array_equal(o, vec_obs[t + 1][0])
        assert np.float32(r) == vec_rew[t][0]
    # Reseeding rebuilds: the same seed gives the same first observations again.
    again, _ = envs.reset(seed=seed)
    assert np.array_equal(again, vec_obs[0])


def test_thread_count_does_not_change_the_numbers(short_config):
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, size=(25, 4, 6)).astype(np.float32)
    runs = []
    for threads in (1, 2):
        envs = VecReachEnv(4, config=short_config, seed=2, threads=threads)
        obs, _ = envs.reset()
        out = [obs]
        for a in actions:
            out.append(envs.step(a)[0])
        runs.append(np.stack(out))
    assert np.array_equal(runs[0], runs[1])


def test_make_vec_uses_the_rust_vector_env():
    envs = gym.make_vec("brickgrasp/Reach-v0", num_envs=2)
    assert isinstance(envs, VecReachEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 18)
    with pytest.raises(ValueError, match="actions has shape"):
        envs.step(np.zeros((3, 6), np.float32))
    with pytest.raises(ValueError):
        VecReachEnv(0)
    # Used to build worlds until the memory ran out.
    with pytest.raises(ValueError, match="more than the 4096"):
        VecReachEnv(100_000_000)


def test_make_vec_of_the_grasp_task_gives_the_single_grasp_worlds():
    envs = gym.make_vec("brickgrasp/Grasp-v0", num_envs=2, config="[grasp]\nmax_steps = 12\n", seed=4)
    assert isinstance(envs, VecGraspEnv)
    assert envs.single_observation_space.shape == (25,) and envs.single_action_space.shape == (7,)
    obs, _ = envs.reset()
    single = GraspEnv(config="[grasp]\nmax_steps = 12\n", seed=4)
    o, _ = single.reset()
    assert np.array_equal(o, obs[0])
    rng = np.random.default_rng(8)
    ends = 0
    for t in range(15):
        a = rng.uniform(-1, 1, size=(2, 7)).astype(np.float32)
        obs, rew, terminated, truncated, infos = envs.step(a)
        o, r, term, trunc, _ = single.step(a[0])
        assert np.float32(r) == rew[0] and (term, trunc) == (terminated[0], truncated[0])
        ends += int((terminated | truncated).sum())
        if term or trunc:
            assert np.array_equal(infos["final_obs"][0], o)
            o, _ = single.reset()
        assert np.array_equal(o, obs[0])
        assert "achieved_goal" not in infos
    assert ends == 2  # both worlds' 12-step episodes, at step 12
    with pytest.raises(ValueError, match="GraspEnv"):
        VecReachEnv(2, config="[task]\nkind = 'grasp'\n")
