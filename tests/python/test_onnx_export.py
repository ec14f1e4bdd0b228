"""`brickgrasp export`: onnxruntime, fed 1 000 observations recorded in a controller
loop that the exported model itself drives, gives the actions the Rust policy gives
(`examples/policy_actions.rs`, the policy loaded as `eval` loads it) to 1e-5."""

import numpy as np

from brickgrasp import ReachEnv
from conftest import cargo_run, import_or_fail

SMALL = """
[agent]
hidden = [64, 64]
batch_size = 64
[train]
learning_starts = 300
eval_every_episodes = 10
eval_episodes = 2
final_eval_episodes = 2
[task]
max_steps = 60
"""
RECORDED = 1000


def test_onnxruntime_gives_the_rust_policy_s_actions(tmp_path):
    ort = import_or_fail("onnxruntime")
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL)
    run = tmp_path / "run"
    cargo_run("train", "--config", cfg, "--out", run, "--steps", "1500", "--worlds", "2", "--threads", "1")
    model = tmp_path / "policy.onnx"
    printed = cargo_run("export", "--run", run, "--out", model).stdout
    assert "opset 17" in printed

    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    [obs_in] = session.get_inputs()
    assert (obs_in.name, obs_in.shape, obs_in.type) == ("observation", ["batch", 18], "tensor(float)")
    outs = {o.name: o.shape for o in session.get_outputs()}
    assert outs == {"action": ["batch", 6], "joint_target_delta": ["batch", 6]}
    meta = session.get_modelmeta()
    assert meta.producer_name == "brickgrasp"
    assert meta.custom_metadata_map["brickgrasp.task"] == "reach"

    # The controller loop of docs/export.md: the env under the run's own config, stepped
    # with the model's actions, one observation at a time.
    env = ReachEnv(config=run / "config.toml", seed=7)
    obs, _ = env.reset(seed=7)
    recorded, stepped = [], []
    for _ in range(RECORDED):
        recorded.append(obs)
        action = session.run(["action"], {"observation": obs[None, :]})[0][0]
        stepped.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    recorded = np.stack(recorded).astype(np.float32)
    assert len(np.unique(recorded, axis=0)) > RECORDED // 2, "the states differ"

    obs_file, act_file = tmp_path / "obs.f32", tmp_path / "actions.f32"
    obs_file.write_bytes(recorded.astype("<f4").tobytes())
    cargo_run("--example", "policy_actions", "--run", run, "--obs", obs_file, "--out", act_file)
    rust = np.frombuffer(act_file.read_bytes(), dtype="<f4").reshape(RECORDED, 6)

    action, delta = session.run(["action", "joint_target_delta"], {"observation": recorded})
    assert np.abs(action - rust).max() < 1e-5
    assert np.abs(np.stack(stepped) - rust).max() < 1e-5, "one at a time as in a batch"
    assert np.ptp(rust, axis=0).min() > 1e-3, "the actions vary with the state"
    # The joint-target change: the action times 2 degrees, within each joint's speed limit.
    scaled = action.astype(np.float64) * np.radians(2.0)
    limit = np.abs(delta).max(axis=0) + 1e-7
    np.testing.assert_allclose(delta, np.clip(scaled, -limit, limit), atol=1e-6)
