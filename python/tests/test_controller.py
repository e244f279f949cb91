"""Python controllers: a port of examples/custom_controller.rs gives the Rust example's
trajectory bit for bit; one call per step for the team; errors come back as exceptions;
the GIL is released while Rust steps."""

import importlib.util
import re
import subprocess
import threading
import time

import numpy as np
import pytest

import gamenav
from conftest import ROOT, WORLDS


def load_example():
    """examples/python/custom_controller.py, the Python port of the Rust example's
    controller (written in its order of operations, so every float is the same)."""
    spec = importlib.util.spec_from_file_location(
        "custom_controller", ROOT / "examples" / "python" / "custom_controller.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Counting:
    """A controller wrapped to count its calls."""

    def __init__(self, inner):
        self.inner, self.calls, self.name = inner, 0, inner.name

    def __call__(self, obs):
        self.calls += 1
        return self.inner(obs)


def rust_example_hash(tmp_path):
    """The trajectory hash of examples/custom_controller.rs's recorded run."""
    out = subprocess.run(
        ["cargo", "run", "--release", "--quiet", "--example", "custom_controller", "--",
         "--runs", "1", "--out", str(tmp_path / "example")],
        cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    m = re.search(r"^trajectory hash\s+([0-9a-f]{16})$", out.stdout, re.M)
    assert m, out.stdout
    return m.group(1)


def test_a_python_port_of_the_rust_example_gives_its_trajectory_bit_for_bit(tmp_path):
    w = gamenav.World.load(str(WORLDS / "obstacle_field.ron"))
    c = Counting(load_example().PotentialField(w))
    s = gamenav.Simulation(w, controller=c)
    summary = s.run()
    assert summary.trajectory_hash == rust_example_hash(tmp_path)
    # One call per control step for the whole team.
    assert c.calls == summary.steps
    assert s.controller_name == "potential-field"


def test_the_controller_gets_only_the_robots_not_driven_from_outside():
    w = gamenav.World.load(str(WORLDS / "obstacle_field.ron"))
    seen = []

    def ctrl(obs):
        seen.append(obs["robot"].tolist())
        return np.zeros((len(obs["robot"]), 2))

    s = gamenav.Simulation(w, controller=ctrl)
    s.step({1: (0.2, 0.0), 5: (0.0, 0.2)})
    s.step()
    n = w.robot_count
    assert seen[0] == [i for i in range(n) if i not in (1, 5)]
    assert seen[1] == list(range(n))


def test_controller_errors_are_raised_as_python_exceptions():
    w = gamenav.World.load(str(WORLDS / "obstacle_field.ron"))

    def raises(obs):
        raise ZeroDivisionError("inside the controller")

    with pytest.raises(ZeroDivisionError, match="inside the controller"):
        gamenav.Simulation(w, controller=raises).run()
    with pytest.raises(ZeroDivisionError):
        gamenav.Simulation(w, controller=raises).step()

    with pytest.raises(ValueError, match=r"shape \[12, 3\].*expected \(12, 2\)"):
        gamenav.Simulation(w, controller=lambda o: np.zeros((12, 3))).step()

    def nan_for_robot_4(obs):
        v = np.zeros((len(obs["robot"]), 2))
        v[4] = np.nan
        return v

    s = gamenav.Simulation(w, controller=nan_for_robot_4)
    with pytest.raises(gamenav.GamenavError, match="robot 4"):
        s.step()
    with pytest.raises(gamenav.GamenavError):
        s.step()
    with pytest.raises(TypeError, match="callable"):
        gamenav.Simulation(w, controller=42)
    with pytest.raises(ValueError, match="not both"):
        gamenav.Simulation(w, controller=raises, method="game")


def test_observers_see_every_frame_and_may_stop_the_run():
    w = gamenav.World.load(str(WORLDS / "obstacle_field.ron"))
    frames = []

    class Watch:
        def on_frame(self, frame):
            frames.append((frame.step, frame.positions.copy(), frame.metrics["cohesion"]))
            return frame.step < 25

    s = gamenav.Simulation(w)
    summary = s.run(observers=[Watch()])
    assert [f[0] for f in frames] == list(range(1, 26))
    assert summary.steps == 25 and "Python observer" in summary.end
    assert np.array_equal(frames[-1][1], s.positions)

    def boom(frame):
        raise KeyError("observer")

    with pytest.raises(KeyError):
        gamenav.Simulation(w).run(observers=[boom])

    def reads_the_sim(frame):
        return sim.positions

    sim = gamenav.Simulation(w)
    with pytest.raises(gamenav.GamenavError, match="running"):
        sim.run(observers=[reads_the_sim])


def test_the_gil_is_released_while_rust_steps():
    w = gamenav.World.load(str(WORLDS / "swarm_10k.ron"))
    sim = gamenav.Simulation(w, steps=40)
    started, done = threading.Event(), threading.Event()

    def run():
        started.set()
        sim.run()
        done.set()

    t = threading.Thread(target=run)
    t.start()
    started.wait()
    time.sleep(0.05)  # into the run
    ticks = 0
    start = time.perf_counter()
    while not done.is_set():
        ticks += 1
        time.sleep(0.005)
    wall = time.perf_counter() - start
    t.join()
    assert wall > 0.3, wall  # long enough to tell
    # With the GIL held by the run this thread would run no Python until it returned: a
    # tick or two. Released, it ticks all along (a loaded machine slows it, not to 15).
    assert ticks >= 15, (ticks, wall)
