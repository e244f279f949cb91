"""The environments: PettingZoo's and Gymnasium's own checkers, determinism, the
documented observation, reward and episode, and the batched VectorEnv."""

import warnings

import numpy as np
import pytest

import gamenav
from gamenav import env as genv
from conftest import PAPER_WORLDS, WORLDS

pettingzoo_test = pytest.importorskip("pettingzoo.test")
from gymnasium.utils.env_checker import check_env  # noqa: E402


@pytest.mark.parametrize("name", PAPER_WORLDS)
def test_parallel_api_test_passes_on_the_paper_worlds(name):
    e = genv.parallel_env(world=str(WORLDS / name), noise=0.1)
    pettingzoo_test.parallel_api_test(e, num_cycles=300)


def test_parallel_seed_test_passes():
    pettingzoo_test.parallel_seed_test(
        lambda: genv.parallel_env(world=str(WORLDS / "obstacle_field.ron"), noise=0.1),
        num_cycles=200)


def test_single_agent_env_passes_gymnasiums_checker():
    import gymnasium
    e = gymnasium.make("gamenav/SingleAgent-v0", world=str(WORLDS / "obstacle_field.ron"),
                       robot=2, noise=0.1, render_mode="rgb_array").unwrapped
    assert isinstance(e, genv.GamenavSingleAgentEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings are failures too, but
        # for its note on unbounded observations (offsets and sensor noise are unbounded,
        # as in Gymnasium's own MuJoCo environments)
        warnings.filterwarnings("ignore", message=".*observation space (minimum|maximum) value is")
        check_env(e)
    img = e.render()
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    assert (img != 255).any()


def test_observation_is_as_documented():
    w = gamenav.World.load(str(WORLDS / "obstacle_field.ron"))
    e = genv.parallel_env(world=w, k_neighbours=3, k_obstacles=2)
    obs, infos = e.reset(seed=5)
    assert infos["robot_0"]["instance"] == 5
    assert e.observation_space("robot_0").shape == (4 + 5 * 3 + 3 * 2,)
    sim = gamenav.Simulation(w, instance=5)
    p, goal = sim.positions, sim.goals
    o = obs["robot_4"]
    assert o.dtype == np.float32
    np.testing.assert_allclose(o[0:2], goal[4] - p[4], rtol=1e-6)
    np.testing.assert_allclose(o[2:4], 0.0)
    # The nearest 3 neighbours, nearest first, with their flags.
    d = np.linalg.norm(p - p[4], axis=1)
    d[4] = np.inf
    nearest = np.argsort(d, kind="stable")[:3]
    for slot, j in enumerate(nearest):
        np.testing.assert_allclose(o[4 + 5 * slot:6 + 5 * slot], p[j] - p[4], rtol=1e-5, atol=1e-6)
        assert o[4 + 5 * slot + 4] == 1.0


def straight_to_goal(obs, agents, speed):
    out = {}
    for a in agents:
        g = obs[a][0:2].astype(np.float64)
        out[a] = g / max(np.linalg.norm(g), 1e-9) * speed
    return out


def test_rewards_are_the_documented_terms_and_truncation_ends_the_episode():
    w = str(WORLDS / "obstacle_field.ron")
    only_goal = dict(cohesion=0.0, obstacle=0.0, contact=0.0, arrival=0.0)
    e = genv.parallel_env(world=w, max_steps=40, weights=only_goal)
    obs, _ = e.reset(seed=0)
    start = np.linalg.norm(e._env.goals() - e._env.positions(), axis=1)
    total = np.zeros(len(e.possible_agents))
    steps = 0
    while e.agents:
        obs, rew, term, trunc, infos = e.step(straight_to_goal(obs, e.agents, 1.0))
        steps += 1
        assert all(np.isfinite(r) for r in rew.values())
        total += [rew[a] for a in e.possible_agents]
    assert steps == 40 and all(trunc.values()) and not any(term.values())
    # The goal term alone: the progress made, m (beta1 = 1 in this world).
    end = np.linalg.norm(e._env.goals() - e._env.positions(), axis=1)
    np.testing.assert_allclose(total, start - end, atol=1e-4)
    assert np.all(total > 3.0)
    # The cohesion term takes from it (the team spreads out when every robot heads
    # straight for the goal); never more than its bound.
    e2 = genv.parallel_env(world=w, max_steps=40, weights=dict(obstacle=0.0, contact=0.0))
    obs, _ = e2.reset(seed=0)
    total2 = np.zeros(len(e2.possible_agents))
    while e2.agents:
        obs, rew, *_ = e2.step(straight_to_goal(obs, e2.agents, 1.0))
        total2 += [rew[a] for a in e2.possible_agents]
    assert np.all(total2 < total)


HEAD_ON = """
World(
    name: "head_on",
    simulation: (physics_dt: 0.02, control_period: 0.1, max_steps: 100, stop_at_goal: false,
                 allow_collisions: true),
    team: (start: Positions([(-2.0, 0.0), (2.0, 0.0)]),
           radius: 0.25, mass: 5.0, max_speed: 1.0, max_acceleration: 3.0),
    goal: Fixed((0.0, 0.0)),
    reach_threshold: 0.2,
    controller: (alpha: 0.1, beta1: 1.0, beta2: 0.0, beta3: 0.0, ideal_distance: 1.5, tau: 0.1,
                 sensing_distance: 5.0),
)
"""


def test_contacts_are_penalised_per_pair():
    # Two robots driven into each other (tests/contacts_and_signals.rs's head-on world).
    w = gamenav.World.from_str(HEAD_ON, name="head_on.ron")
    e = genv.parallel_env(world=w, weights=dict(goal=0.0, cohesion=0.0, obstacle=0.0, arrival=0.0))
    e.reset(seed=0)
    seen = 0
    for _ in range(40):
        acts = {"robot_0": np.array([1.0, 0.0]), "robot_1": np.array([-1.0, 0.0])}
        _, rew, _, _, infos = e.step({a: acts[a] for a in e.agents})
        for a in rew:
            assert rew[a] == -infos[a]["contacts"]
        seen += infos["robot_0"]["contacts"]
    assert seen > 0


def test_episodes_are_deterministic_and_paired_with_instances():
    def rollout(seed):
        e = genv.parallel_env(world=str(WORLDS / "area_obstacles.ron"), noise=0.1)
        obs, _ = e.reset(seed=seed)
        out = [np.stack([obs[a] for a in e.possible_agents])]
        rng = np.random.default_rng(0)
        for _ in range(30):
            acts = {a: rng.uniform(-1, 1, 2) for a in e.agents}
            obs, rew, *_ = e.step(acts)
            out.append(np.stack([obs[a] for a in e.possible_agents]))
        return np.stack(out)

    assert np.array_equal(rollout(7), rollout(7))
    assert not np.array_equal(rollout(7), rollout(8))


def test_vector_env_steps_many_worlds_at_once():
    w = str(WORLDS / "obstacle_field.ron")
    v = genv.VectorEnv(w, num_envs=4, max_steps=30)
    obs = v.reset(seed=10)
    assert obs.shape == (4, 12, v.obs_dim) and obs.dtype == np.float32
    # World k is instance seed + k: the same as a single environment on it.
    single = genv.parallel_env(world=w, max_steps=30)
    o, _ = single.reset(seed=12)
    np.testing.assert_array_equal(obs[2], np.stack([o[a] for a in single.possible_agents]))
    acts = np.zeros((4, 12, 2))
    acts[..., 0] = 1.0
    for t in range(30):
        obs, rew, term, trunc, info = v.step(acts)
        assert rew.shape == (4, 12) and trunc.shape == (4,)
        if t < 29:
            assert not info["ended"].any()
        o, r, *_ = single.step({a: acts[2, k] for k, a in enumerate(single.possible_agents)})
        if t < 29:
            np.testing.assert_array_equal(obs[2], np.stack([o[a] for a in single.possible_agents]))
            np.testing.assert_array_equal(rew[2], np.array([r[a] for a in single.possible_agents], dtype=np.float32))
    # The step limit ended every world, and each started its next instance.
    assert info["ended"].all() and trunc.all()
    with pytest.raises(gamenav.ActionError, match="shape"):
        v.step(np.zeros((3, 12, 2)))
    # With no actions every robot runs the world's controller (timing the built-in game).
    v.step(None)
