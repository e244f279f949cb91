"""Long runs from Python: no leak over 10,000 steps, Ctrl-C within a second with a valid
recording, and evaluate() writing gamenav eval's files."""

import csv
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import gamenav
from gamenav import env as genv
from conftest import ROOT, WORLDS


def rss_mb():
    for line in pathlib.Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def test_no_leak_over_10000_steps():
    w = gamenav.World.load(str(WORLDS / "obstacle_field.ron"))
    w.set("simulation.max_steps", 20000)
    s = gamenav.Simulation(w, noise=0.1)
    e = genv.parallel_env(world=str(WORLDS / "obstacle_field.ron"), max_steps=250)
    obs, _ = e.reset(seed=0)
    marks = {}
    for k in range(1, 10001):
        # Every state array read, and actions for some robots every other step.
        s.step({1: (0.3, 0.1)} if k % 2 else None)
        _ = (s.positions, s.velocities, s.metrics, s.contacts, s.arrived, s.goals)
        if k % 10 == 0:
            _ = s.observations()
        if not e.agents:
            obs, _ = e.reset()
        obs, *_ = e.step({a: np.zeros(2) for a in e.agents})
        if k in (2000, 10000):
            marks[k] = rss_mb()
    assert s.step_count == 10000
    # What the run keeps grows with its length (the summary's fold is constant-size): the
    # resident set may move by allocator noise, not by a leak of the arrays handed out.
    assert marks[10000] - marks[2000] < 20.0, marks


SCRIPT = """
import sys, time, gamenav
w = gamenav.World.load(sys.argv[1])
w.set("team.start.Grid.count", 1000)
sim = gamenav.Simulation(w, record=sys.argv[2])
print("running", flush=True)
try:
    sim.run()
except KeyboardInterrupt:
    print("interrupted at", sim.step_count, time.time(), flush=True)
    raise
"""


def rerun_cli():
    exe = pathlib.Path(sys.executable).parent / "rerun"
    if exe.exists():
        return str(exe)
    venv = os.environ.get("GAMENAV_RERUN_VENV")
    if venv:
        return str(pathlib.Path(venv) / "bin" / "rerun")
    return None


def test_ctrl_c_raises_keyboard_interrupt_within_a_second_and_the_recording_is_valid(tmp_path):
    world = tmp_path / "endless.ron"
    text = (WORLDS / "swarm_10k.ron").read_text()
    world.write_text(text)
    rrd = tmp_path / "run.rrd"
    p = subprocess.Popen([sys.executable, "-c", SCRIPT, str(world), str(rrd)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "running"
    time.sleep(2.0)
    sent = time.time()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode != 0
    assert "KeyboardInterrupt" in err, err
    line = [l for l in out.splitlines() if l.startswith("interrupted at")]
    assert line, (out, err)
    _, _, step, when = line[0].split()
    assert int(step) > 0
    assert float(when) - sent < 1.0, float(when) - sent
    # The recording keeps every frame up to there and is a valid Rerun recording.
    assert rrd.exists() and rrd.stat().st_size > 0
    rerun = rerun_cli()
    if rerun is None and os.environ.get("CI"):
        pytest.fail("no rerun CLI to verify the recording with")
    if rerun is not None:
        v = subprocess.run([rerun, "rrd", "verify", str(rrd)], capture_output=True, text=True)
        assert v.returncode == 0, v.stdout + v.stderr


def test_evaluate_writes_the_clis_files(cli, tmp_path):
    worlds = [str(WORLDS / "obstacle_field.ron")]
    out = gamenav.evaluate(worlds, ["game", "orca"], runs=2, out=str(tmp_path / "py"), jobs=2,
                           settings=["controller.tau=0.6,0.7"])
    assert pathlib.Path(out) == tmp_path / "py"
    c = subprocess.run([str(cli), "eval", "--worlds", worlds[0], "--methods", "game", "orca",
                        "--runs", "2", "--jobs", "2", "--set", "controller.tau=0.6,0.7",
                        "--out", str(tmp_path / "cli")], cwd=ROOT, capture_output=True, text=True)
    assert c.returncode == 0, c.stderr
    a = (tmp_path / "py" / "runs.csv").read_text()
    b = (tmp_path / "cli" / "runs.csv").read_text()
    assert a == b
    rows = list(csv.DictReader(a.splitlines()))
    assert len(rows) == 2 * 2 * 2
    try:
        import pandas
    except ImportError:
        if os.environ.get("CI"):
            raise
    else:
        df = pandas.read_csv(tmp_path / "py" / "runs.csv")
        assert len(df) == 8 and "method" in df.columns
    with pytest.raises(gamenav.WorldError):
        gamenav.evaluate(worlds, ["game"], runs=1, out=str(tmp_path / "bad"),
                         settings=["controller.tau=abc"])
    with pytest.raises(ValueError, match="unknown method"):
        gamenav.evaluate(worlds, ["nope"], runs=1, out=str(tmp_path / "bad2"))
