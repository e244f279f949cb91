"""The package against the command line: load errors as exceptions with the CLI's text,
bit-identical trajectories, actions that change exactly the robots they name, the state
as arrays, and the invariants of a run stepped from Python."""

import subprocess

import numpy as np
import pytest

import gamenav
from conftest import ROOT, WORLDS, cli_hash


def world(name="obstacle_field.ron"):
    return gamenav.World.load(str(WORLDS / name))


# --- errors --------------------------------------------------------------------------

def cli_error(cli, *args):
    out = subprocess.run([str(cli), *args], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert out.stderr.startswith("error: "), out.stderr
    return out.stderr[len("error: "):].strip()


def test_a_bad_world_raises_the_clis_text_naming_file_line_and_column(cli, tmp_path):
    bad = tmp_path / "bad.ron"
    text = (WORLDS / "obstacle_field.ron").read_text().replace("max_speed: 1.0", "max_speed: \"fast\"", 1)
    assert text != (WORLDS / "obstacle_field.ron").read_text()
    bad.write_text(text)
    with pytest.raises(gamenav.WorldError) as e:
        gamenav.World.load(str(bad))
    assert str(e.value) == cli_error(cli, "check", str(bad))
    assert str(bad) in str(e.value)
    # file:line:col
    line = text[: text.index('"fast"')].count("\n") + 1
    assert f"{bad}:{line}:" in str(e.value)


def test_an_invalid_value_names_the_field(cli, tmp_path):
    bad = tmp_path / "neg.ron"
    bad.write_text((WORLDS / "obstacle_field.ron").read_text().replace("max_speed: 1.0", "max_speed: -1.0", 1))
    with pytest.raises(gamenav.WorldError) as e:
        gamenav.World.load(str(bad))
    assert "team.max_speed" in str(e.value)
    assert str(e.value) == cli_error(cli, "check", str(bad))


def test_missing_file_and_bad_settings_raise():
    with pytest.raises(gamenav.WorldError, match="no_such_world.ron"):
        gamenav.World.load("no_such_world.ron")
    w = world()
    with pytest.raises(gamenav.WorldError, match="no such field"):
        w.set("controller.nope", 1.0)
    with pytest.raises(gamenav.WorldError, match="team.max_speed"):
        w.set("team.max_speed", -2.0)
    # A refused setting leaves the world as it was.
    assert w.get("team.max_speed") == 1.0
    with pytest.raises(ValueError, match="unknown method"):
        gamenav.Simulation(w, method="teleport")
    with pytest.raises(ValueError, match="noise"):
        gamenav.Simulation(w, noise=float("nan"))
    with pytest.raises(gamenav.WorldError):
        gamenav.World.from_str("World(name: 3)", name="inline.ron")


def test_set_changes_the_world_as_the_cli_set_does(cli):
    w = world()
    w.set("controller.tau", 0.7)
    assert w.get("controller.tau") == 0.7
    h = gamenav.Simulation(w, steps=60).run().trajectory_hash
    assert h == cli_hash(cli, str(WORLDS / "obstacle_field.ron"), "--set", "controller.tau=0.7", "--steps", "60")
    assert h != gamenav.Simulation(world(), steps=60).run().trajectory_hash


# --- the same trajectories -----------------------------------------------------------

@pytest.mark.parametrize("name", ["obstacle_field.ron", "area_obstacles.ron", "dynamic_goal.ron",
                                  "doorway.ron", "obstacle_field_diff_drive.ron", "room_map.ron"])
@pytest.mark.parametrize("method,noise,instance", [("game", 0.0, None), ("orca", 0.1, 3), ("random", 0.1, 1)])
def test_trajectory_hash_equals_the_clis(cli, name, method, noise, instance):
    w = world(name)
    kw = dict(method=method, noise=noise, instance=instance, steps=150)
    h = gamenav.Simulation(w, **kw).run().trajectory_hash
    args = [str(WORLDS / name), "--method", method, "--noise", str(noise), "--steps", "150"]
    if instance is not None:
        args += ["--instance", str(instance)]
    assert h == cli_hash(cli, *args)


def test_the_default_world_run_whole_as_the_readme_says(cli):
    h = gamenav.Simulation(world()).run().trajectory_hash
    assert h == cli_hash(cli)


def test_stepping_equals_running():
    a = gamenav.Simulation(world(), noise=0.1, steps=120)
    while a.end is None:
        a.step()
    sa = a.close()
    sb = gamenav.Simulation(world(), noise=0.1, steps=120).run()
    assert sa.trajectory_hash == sb.trajectory_hash
    assert sa.steps == sb.steps == 120


# --- actions -------------------------------------------------------------------------

def test_actions_change_exactly_the_robots_they_name():
    w = world()
    a, b = gamenav.Simulation(w, noise=0.1), gamenav.Simulation(w, noise=0.1)
    for _ in range(20):
        a.step(), b.step()
    assert np.array_equal(a.positions, b.positions)
    target = np.array([0.0, 0.8])
    a.step({3: target})
    b.step()
    pa, pb = a.positions, b.positions
    # Robot 3 was driven; no robot touched it, and every other robot decided on the same
    # frame: every other robot moved exactly as without the action.
    assert a.contacts["pairs"] == [] and b.contacts["pairs"] == []
    others = [i for i in range(w.robot_count) if i != 3]
    assert np.array_equal(pa[others], pb[others])
    assert not np.array_equal(pa[3], pb[3])
    # Later the others sense robot 3 where the action took it, and react to it.
    for _ in range(9):
        a.step({3: target})
        b.step()
    assert not np.array_equal(a.positions[others], b.positions[others])
    # Its velocity went to the target (within the acceleration limit of 10 steps).
    assert np.allclose(a.velocities[3], target, atol=1e-3), a.velocities[3]


def test_an_array_of_actions_drives_every_robot_and_clamps_to_the_speed_limit():
    w = world()
    s = gamenav.Simulation(w)
    v_max = w.max_speed
    fast = np.tile([5.0, 0.0], (w.robot_count, 1))
    for _ in range(40):
        s.step(fast)
        speeds = np.linalg.norm(s.velocities, axis=1)
        assert np.all(speeds <= v_max * 1.05), speeds.max()
    assert np.allclose(s.velocities[:, 0], v_max, atol=1e-3)


def test_bad_actions_raise_and_set_nothing():
    w = world()
    s = gamenav.Simulation(w)
    n = w.robot_count
    with pytest.raises(gamenav.ActionError, match="robot 2"):
        s.step({0: (0.1, 0.0), 2: (float("inf"), 0.0)})
    with pytest.raises(gamenav.ActionError, match="no such robot"):
        s.step({n: (0.1, 0.0)})
    with pytest.raises(gamenav.ActionError, match="shape"):
        s.step(np.zeros((n - 1, 2)))
    with pytest.raises(gamenav.ActionError, match="two numbers"):
        s.step({0: (1.0, 2.0, 3.0)})
    assert s.step_count == 0
    # Nothing was left set: the next step is the controller's, as in a fresh simulation.
    s.step()
    t = gamenav.Simulation(w)
    t.step()
    assert np.array_equal(s.positions, t.positions)


# --- the state and the run's invariants ----------------------------------------------

def test_state_arrays_and_run_invariants():
    w = world("area_obstacles.ron")
    s = gamenav.Simulation(w, noise=0.1)
    n, r = w.robot_count, w.radius
    assert s.positions.shape == (n, 2) and s.positions.dtype == np.float64
    assert s.headings.shape == (0,)
    assert s.goal.shape == (2,) and s.goals.shape == (n, 2)
    assert s.arrived.dtype == bool
    with pytest.raises(ValueError):
        s.positions[0, 0] = 1.0  # the state changes through the simulation only
    seen_contact_depth = 0.0
    while s.end is None:
        step = s.step()
        assert step == s.step_count
        p, v = s.positions, s.velocities
        assert np.all(np.isfinite(p)) and np.all(np.isfinite(v))
        assert np.all(np.linalg.norm(v, axis=1) <= w.max_speed * 1.05)
        d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(n) * 1e9
        # Real contacts: the robots may touch, never pass through each other.
        assert d.min() > 2 * r - 0.05, d.min()
        m = s.metrics
        assert set(m) >= {"cohesion", "connectivity", "distance_to_goal", "reached"}
        seen_contact_depth = max(seen_contact_depth, s.contacts["deepest_penetration"])
        assert abs(s.time - step * w.control_period) < 1e-9
    assert seen_contact_depth < 0.05
    summary = s.close()
    assert summary.steps == s.step_count
    with pytest.raises(gamenav.GamenavError, match="finished"):
        s.step()


def test_observations_are_what_a_controller_gets():
    w = world()
    s = gamenav.Simulation(w, noise=0.1)
    s.step()
    o = s.observations()
    n = w.robot_count
    assert o["robot"].tolist() == list(range(n))
    assert np.array_equal(o["position"], s.positions)
    k = o["neighbours"].shape[1]
    assert o["neighbour_mask"].shape == (n, k)
    # Sensed neighbours lie within the sensing range (plus the noise).
    p = o["position"][:, None, :]
    d = np.linalg.norm(o["neighbours"] - p, axis=2)[o["neighbour_mask"]]
    assert np.all(d <= w.sensing_range * 1.5)
    # Asking twice gives the same (noise is a function of seed, step and robot).
    assert np.array_equal(s.observations()["neighbours"], o["neighbours"])


def test_a_lidar_scan_reaches_python_controllers():
    text = (WORLDS / "room_map.ron").read_text().replace(
        "sensor: (occlusion: None, fov_deg: 360)", "sensor: (lidar: (rays: 32, range: 4.0))")
    w = gamenav.World.from_str(text, name=str(WORLDS / "room_map_lidar.ron"))
    seen = []

    def ctrl(obs):
        seen.append(obs["scan"].shape)
        assert np.all(obs["scan"][np.isfinite(obs["scan"])] <= 4.0)
        d = obs["goal"] - obs["position"]
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9) * 0.5

    s = gamenav.Simulation(w, controller=ctrl, steps=5)
    o = s.observations()
    n = w.robot_count
    assert o["scan"].shape == (n, 32) and o["scan_start"].shape == (n,)
    assert o["scan_step"] == pytest.approx(2 * np.pi / 32)
    # The room's walls are within 4 m of every robot: some beams return.
    assert np.isfinite(o["scan"]).any(axis=1).all()
    s.run()
    assert seen == [(n, 32)] * 5
