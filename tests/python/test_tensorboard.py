"""`train`'s TensorBoard event files, read by TensorBoard's own event reader: the same
keys and values as metrics.csv, at step = env steps, written while the run trains."""

import csv
import shutil
import subprocess
import time

import pytest

from conftest import REPO, cargo_run, import_or_fail, strict

SMALL = """
[agent]
hidden = [32, 32]
batch_size = 32
[train]
learning_starts = 200
eval_every_episodes = 10
eval_episodes = 3
final_eval_episodes = 3
"""


def accumulator(run):
    event_accumulator = import_or_fail("tensorboard.backend.event_processing.event_accumulator")
    acc = event_accumulator.EventAccumulator(str(run), size_guidance={event_accumulator.SCALARS: 0})
    acc.Reload()
    return acc


def test_tensorboard_reads_the_values_of_metrics_csv(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL)
    run = tmp_path / "run"
    cargo_run("train", "--task", "point", "--config", cfg, "--out", run, "--episodes", "50", "--threads", "1")
    acc = accumulator(run)
    with open(run / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 4
    tags = set(acc.Tags()["scalars"])
    columns = [c for c in rows[0] if c != "env_steps"]
    assert "losses/qf_loss" in tags and "eval/success_rate" in tags
    for column in columns:
        expected = [(int(r["env_steps"]), float(r[column])) for r in rows if r[column] != ""]
        if not expected:
            assert column not in tags
            continue
        got = [(e.step, e.value) for e in acc.Scalars(column)]
        assert [s for s, _ in got] == [s for s, _ in expected], column
        for (_, v), (_, want) in zip(got, expected):
            # Scalars are float32 in the event file.
            assert v == pytest.approx(want, rel=1e-6, abs=1e-30), column


def test_tensorboard_sees_a_run_while_it_trains(tmp_path):
    cargo = shutil.which("cargo")
    if cargo is None:
        if strict():
            pytest.fail("cargo is needed to train")
        pytest.skip("cargo not found")
    import_or_fail("tensorboard")
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL)
    run = tmp_path / "run"
    # Build first, so the wait below is for training only.
    subprocess.run([cargo, "build", "--release", "--quiet", "--bin", "brickgrasp"], cwd=REPO, check=True, timeout=900)
    binary = REPO / "target" / "release" / "brickgrasp"
    proc = subprocess.Popen(
        [binary, "train", "--task", "point", "--config", cfg, "--out", run, "--episodes", "100000",
         "--threads", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        steps = []
        # A bound on the wait, not a timing: two periods of 10 episodes take seconds.
        deadline = time.monotonic() + 600
        while len(steps) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, "the training ended early"
            time.sleep(0.5)
            acc = accumulator(run) if run.is_dir() else None
            if acc is not None and "charts/SPS" in acc.Tags()["scalars"]:
                steps = [e.step for e in acc.Scalars("charts/SPS")]
        assert len(steps) >= 2, "two rows appeared while the run trained"
        assert proc.poll() is None, "and it is still training"
    finally:
        proc.terminate()
        proc.wait(timeout=120)
