"""Hours-long runs that watch for leaks: resident memory, open files and threads over time.

    python examples/soak.py train --minutes 120 --out runs/soak-train -- \
        target/release/brickgrasp train --config assets/configs/recipes/p6-precision-her-average.toml \
        --minutes 120 --out runs/soak-train/run
    python examples/soak.py vec --minutes 120 --out runs/soak-vec [--worlds 8] [--threads 2]

`train` starts the command and samples its process; `vec` steps the Python `VecReachEnv`
with pseudo-random actions in this process and samples itself. Every `--every` seconds
(default 30) a row of `samples.csv` records the wall time, the resident set (VmRSS, MiB),
the open file descriptors and the threads; `summary.json` gives the first and last counts,
the RSS over the last half of the run against its first sample after the warm-up
(`--warmup-minutes`, default: a quarter of the run), and for `train` what the progress
lines said against `done.json`. Linux only (it reads /proc).
"""

import argparse
import csv
import json
import os
import pathlib
import re
import subprocess
import sys
import time


def proc_counts(pid: int) -> dict:
    """VmRSS (MiB), open fds and threads of `pid`, read from /proc."""
    rss_kib, threads = 0, 0
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                rss_kib = int(line.split()[1])
            elif line.startswith("Threads:"):
                threads = int(line.split()[1])
    fds = len(os.listdir(f"/proc/{pid}/fd"))
    return {"rss_mib": rss_kib / 1024.0, "fds": fds, "threads": threads}


class Sampler:
    """Writes one row per sample to samples.csv, flushed, so a killed run keeps its curve."""

    def __init__(self, out: pathlib.Path, pid: int, every_s: float):
        self.pid, self.every_s = pid, every_s
        self.start = time.monotonic()
        self.next_at = self.start
        self.rows = []
        self.file = open(out / "samples.csv", "w", newline="")
        self.writer = csv.writer(self.file)
        self.writer.writerow(["wall_s", "rss_mib", "fds", "threads", "note"])

    def due(self) -> bool:
        return time.monotonic() >= self.next_at

    def sample(self, note: str = "") -> None:
        try:
            c = proc_counts(self.pid)
        except (FileNotFoundError, ProcessLookupError):
            return
        t = time.monotonic() - self.start
        row = {"wall_s": round(t, 1), **c, "note": note}
        self.rows.append(row)
        self.writer.writerow([row["wall_s"], f"{c['rss_mib']:.1f}", c["fds"], c["threads"], note])
        self.file.flush()
        self.next_at += self.every_s


def summarise(rows: list, warmup_s: float) -> dict:
    if not rows:
        return {"samples": 0}
    after = [r for r in rows if r["wall_s"] >= warmup_s] or rows[-1:]
    end = rows[-1]["wall_s"]
    second_half = [r for r in rows if r["wall_s"] >= end / 2] or rows[-1:]
    base = after[0]["rss_mib"]
    return {
        "samples": len(rows),
        "wall_s": end,
        "first": {k: rows[0][k] for k in ("rss_mib", "fds", "threads")},
        "last": {k: rows[-1][k] for k in ("rss_mib", "fds", "threads")},
        "rss_after_warmup_mib": base,
        "rss_second_half_min_mib": min(r["rss_mib"] for r in second_half),
        "rss_second_half_max_mib": max(r["rss_mib"] for r in second_half),
        "rss_growth_after_warmup_mib": rows[-1]["rss_mib"] - base,
        "fds_range_after_warmup": [min(r["fds"] for r in after), max(r["fds"] for r in after)],
        "threads_range_after_warmup": [
            min(r["threads"] for r in after),
            max(r["threads"] for r in after),
        ],
    }


PROGRESS = re.compile(r"^ep\s+(\d+) steps\s+(\d+) \|")


def check_progress(log: pathlib.Path, run: pathlib.Path) -> dict:
    """The train's progress lines: counters that only grow, and a last line that agrees
    with done.json (the episodes of the last line are at most the run's)."""
    episodes, steps = [], []
    for line in log.read_text(errors="replace").splitlines():
        m = PROGRESS.match(line)
        if m:
            episodes.append(int(m.group(1)))
            steps.append(int(m.group(2)))
    grows = all(b > a for a, b in zip(episodes, episodes[1:])) and all(
        b > a for a, b in zip(steps, steps[1:])
    )
    out = {"progress_lines": len(episodes), "counters_increase": grows}
    done = run / "done.json"
    if done.exists():
        d = json.loads(done.read_text())
        out["done_episodes"] = d.get("episodes")
        out["done_env_steps"] = d.get("env_steps")
        if episodes:
            out["last_line_episodes"] = episodes[-1]
            out["last_line_env_steps"] = steps[-1]
            out["last_line_within_done"] = (
                episodes[-1] <= d.get("episodes", 0) and steps[-1] <= d.get("env_steps", 0)
            )
    return out


def run_train(args, out: pathlib.Path) -> dict:
    log = out / "train.log"
    with open(log, "w") as f:
        child = subprocess.Popen(args.command, stdout=f, stderr=subprocess.STDOUT)
        sampler = Sampler(out, child.pid, args.every)
        deadline = time.monotonic() + args.minutes * 60 + args.grace_minutes * 60
        while child.poll() is None:
            if sampler.due():
                sampler.sample()
            if time.monotonic() > deadline:
                child.kill()
                break
            time.sleep(1.0)
    summary = summarise(sampler.rows, args.warmup_minutes * 60)
    summary["exit_code"] = child.wait()
    run = pathlib.Path(args.command[args.command.index("--out") + 1]) if "--out" in args.command else None
    if run is not None:
        summary["progress"] = check_progress(log, run)
    return summary


def run_vec(args, out: pathlib.Path) -> dict:
    import numpy as np

    from brickgrasp import VecReachEnv

    env = VecReachEnv(num_envs=args.worlds, seed=args.seed, threads=args.threads)
    sampler = Sampler(out, os.getpid(), args.every)
    obs, _ = env.reset(seed=args.seed)
    act_dim = env.single_action_space.shape[0]
    rng = np.random.default_rng(args.seed)
    end_at = time.monotonic() + args.minutes * 60
    steps, episodes, finite = 0, 0, True
    while time.monotonic() < end_at:
        actions = rng.uniform(-1.0, 1.0, size=(args.worlds, act_dim)).astype(np.float32)
        obs, reward, terminated, truncated, _ = env.step(actions)
        finite &= bool(np.isfinite(obs).all() and np.isfinite(reward).all())
        steps += args.worlds
        episodes += int(np.sum(terminated | truncated))
        if sampler.due():
            sampler.sample(f"steps={steps}")
    env.close()
    sampler.sample(f"steps={steps} closed")
    summary = summarise(sampler.rows, args.warmup_minutes * 60)
    summary.update({"env_steps": steps, "episodes": episodes, "all_finite": finite})
    return summary


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=["train", "vec"])
    p.add_argument("--minutes", type=float, required=True)
    p.add_argument("--out", type=pathlib.Path, required=True)
    p.add_argument("--every", type=float, default=30.0, help="seconds between samples")
    p.add_argument("--warmup-minutes", type=float, default=None)
    p.add_argument("--grace-minutes", type=float, default=10.0, help="train: time past --minutes for the final evaluation")
    p.add_argument("--worlds", type=int, default=8)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = p.parse_args(argv[:cut])
    args.command = argv[cut + 1 :]
    if args.mode == "train" and not args.command:
        p.error("train needs the command to run after --")
    if args.warmup_minutes is None:
        args.warmup_minutes = args.minutes / 4
    args.out.mkdir(parents=True, exist_ok=True)
    summary = run_train(args, args.out) if args.mode == "train" else run_vec(args, args.out)
    summary["mode"] = args.mode
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
