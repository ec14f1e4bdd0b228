"""Shared helpers of the Python tests (run: `python -m pytest tests/python`)."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]

#: A short episode so that resets happen within a few dozen steps.
SHORT_EPISODES = "[task]\nmax_steps = 20\n"


@pytest.fixture
def short_config():
    return SHORT_EPISODES


def strict() -> bool:
    """In CI a missing tool (cargo, a graphics adapter) fails a test instead of skipping it."""
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def cargo_run(*args, timeout=900):
    """`cargo run --release --quiet ARGS` in the repository (the crate's own binary or,
    with `--example NAME` first, an example); without cargo the test is skipped, in CI
    it fails."""
    import shutil
    import subprocess

    cargo = shutil.which("cargo")
    if cargo is None:
        if strict():
            pytest.fail("cargo is needed for the Rust side of this test")
        pytest.skip("cargo not found: no Rust side to compare with")
    if args and args[0] == "--example":
        cmd = [cargo, "run", "--release", "--quiet", *args[:2], "--", *map(str, args[2:])]
    else:
        cmd = [cargo, "run", "--release", "--quiet", "--", *map(str, args)]
    return subprocess.run(cmd, cwd=REPO, check=True, timeout=timeout, capture_output=True, text=True)


def import_or_fail(name):
    """The module `name`; a missing one skips the test, in CI it fails (.ci/run installs it)."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError:
        if strict():
            pytest.fail(f"{name} is needed (.ci/run installs it)")
        pytest.skip(f"{name} is not installed")
