"""Shared helpers of the Python package's tests: the repository, and the command line
built from it (the tests compare the package with it)."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
WORLDS = ROOT / "worlds"
PAPER_WORLDS = ["obstacle_field.ron", "area_obstacles.ron", "dynamic_goal.ron"]


def target_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))


@pytest.fixture(scope="session")
def cli():
    """The `gamenav` command line of this checkout (built if it is not)."""
    exe = target_dir() / "release" / "gamenav"
    subprocess.run(["cargo", "build", "--release", "--quiet", "--bin", "gamenav"],
                   cwd=ROOT, check=True)
    assert exe.exists(), exe
    return exe


def cli_hash(cli, *args) -> str:
    """The trajectory hash `gamenav run ARGS --no-record` prints."""
    out = subprocess.run([str(cli), "run", "--no-record", *args], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = [l for l in out.stdout.splitlines() if l.startswith("trajectory hash")]
    assert len(lines) == 1, out.stdout
    return lines[0].split()[-1]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Under CI a skipped test is a failed one: every test here must run there."""
    outcome = yield
    rep = outcome.get_result()
    if os.environ.get("CI") and rep.skipped:
        rep.outcome = "failed"
        rep.longrepr = f"skipped under CI: {rep.longrepr}"
