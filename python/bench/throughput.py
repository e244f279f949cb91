#!/usr/bin/env python3
"""Throughput from Python of gamenav's environments beside two peers', one harness.

    python python/bench/throughput.py --peer gamenav --agents 12 --envs 64
    python python/bench/throughput.py --peer vmas --agents 12 --envs 64 --threads 1

Peers:
  gamenav    gamenav.env.VectorEnv (--envs worlds stepped in Rust on rayon's threads, one
             Python call a step; --envs 1 is one world) with random velocity targets for
             every robot: worlds/obstacle_field.ron for 12 agents (the paper's team),
             worlds/swarm_10k.ron cut to --agents robots (a Grid of 100 columns) otherwise.
             --builtin: every robot runs the world's own controller (the game) instead.
  vmas       VMAS "navigation" scenario on CPU (torch, batched over --envs).
  navground  navground_learning multi-agent PettingZoo env (Cross scenario,
             HL behavior, Discs sensor, like navground.learning.examples.cross).
             --envs 1 -> the plain PettingZoo ParallelEnv;
             --envs E>1 -> navground.learning.parallel_env.make_vec_from_penv
             (SuperSuit/SB3 VecEnv, E copies concatenated, in-process unless
             --processes > 1).

Counting: one "env-step" is one step of one environment instance, so a
batched/vectorised step over E envs counts E env-steps.
  env_steps_per_s   = steps * envs / seconds_median
  agent_steps_per_s = env_steps_per_s * agents

Output: one CSV line per measurement on stdout (header with --header):
  peer,agents,envs,steps,seconds_median,env_steps_per_s,agent_steps_per_s
Diagnostics (setup time, per-repeat times, budget reductions) go to stderr.

Time budget: after warm-up, if steps * repeats would exceed --budget seconds
(estimated from the warm-up step time) the step count is reduced to fit
(minimum 1); the CSV 'steps' column reports the count actually timed.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

HEADER = "peer,agents,envs,steps,seconds_median,env_steps_per_s,agent_steps_per_s"


def log(*a):
    print(*a, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------
# gamenav
# --------------------------------------------------------------------------
def make_gamenav(args):
    import os
    import numpy as np
    import gamenav
    from gamenav.env import VectorEnv

    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
    if args.agents == 12:
        world = gamenav.World.load(os.path.join(root, "worlds", "obstacle_field.ron"))
    else:
        world = gamenav.World.load(os.path.join(root, "worlds", "swarm_10k.ron"))
        world.set("team.start.Grid.count", float(args.agents))
    venv = VectorEnv(world, num_envs=args.envs, seed=args.seed)
    n = venv.agents
    rng = np.random.default_rng(args.seed)
    v = venv.max_speed
    pool = [None] * 4 if args.builtin else [
        (np.zeros((args.envs, n, 2)) if args.actions == "zero"
         else rng.uniform(-v, v, (args.envs, n, 2))) for _ in range(4)]
    log(f"gamenav {gamenav.__version__} world={world.name} robots={n} builtin={args.builtin}")
    k = [0]

    def step():
        venv.step(pool[k[0] & 3])
        k[0] += 1

    return step, n


# --------------------------------------------------------------------------
# VMAS
# --------------------------------------------------------------------------
def make_vmas(args):
    import torch
    import vmas

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    # Default spawning half-extent is 1 (VMAS default) for 12 agents; scale it
    # as sqrt(A/12) so density stays constant (1000 agents + 1000 goals do not
    # fit in the default 2x2 box with min distance 0.25).
    spawn = args.vmas_spawn if args.vmas_spawn > 0 else max(1.0, math.sqrt(args.agents / 12))
    kwargs = dict(n_agents=args.agents)
    if spawn != 1.0:
        kwargs.update(world_spawning_x=spawn, world_spawning_y=spawn)
    log(f"vmas {vmas.__version__} torch {torch.__version__} threads={torch.get_num_threads()} "
        f"spawn_half_extent={spawn}")
    env = vmas.make_env(scenario="navigation", num_envs=args.envs, device="cpu",
                        continuous_actions=True, seed=args.seed, **kwargs)
    env.reset()
    n = len(env.agents)
    pool = []
    for _ in range(4):
        if args.actions == "zero":
            pool.append([torch.zeros(args.envs, 2) for _ in range(n)])
        else:
            pool.append([torch.rand(args.envs, 2) * 2 - 1 for _ in range(n)])
    k = [0]

    def step():
        env.step(pool[k[0] & 3])
        k[0] += 1

    return step, n


# --------------------------------------------------------------------------
# navground
# --------------------------------------------------------------------------
SCENARIO = """
type: Cross
agent_margin: 0.1
side: {side}
target_margin: 0.1
tolerance: 0.5
groups:
  -
    type: thymio
    number: {n}
    radius: 0.1
    control_period: 0.1
    speed_tolerance: 0.02
    kinematics:
      type: 2WDiff
      wheel_axis: 0.094
      max_speed: 0.12
    behavior:
      type: {behavior}
      optimal_speed: 0.12
      horizon: 5.0
      safety_margin: 0.1
    state_estimation:
      type: Bounded
      range: {range}
"""

SENSOR = """
type: Discs
number: 5
range: {range}
max_speed: 0.12
max_radius: 0.1
"""


def make_navground_penv(args):
    from navground import sim
    from navground.learning import ControlActionConfig, DefaultObservationConfig
    from navground.learning.parallel_env import shared_parallel_env
    from navground.learning.rewards import SocialReward

    # navground.learning.examples.cross uses 20 agents in side 4; keep density.
    side = args.side if args.side > 0 else 4.0 * math.sqrt(args.agents / 20)
    scenario = sim.load_scenario(SCENARIO.format(side=side, n=args.agents,
                                                 behavior=args.behavior,
                                                 range=args.range))
    sensor = sim.load_state_estimation(SENSOR.format(range=args.range))
    obs_cfg = DefaultObservationConfig(flat=True, include_target_direction=True,
                                       include_target_distance=True,
                                       include_angular_speed=True,
                                       include_velocity=True)
    act_cfg = ControlActionConfig(use_acceleration_action=True,
                                  max_acceleration=1.0,
                                  max_angular_acceleration=10.0)
    env = shared_parallel_env(scenario=scenario, sensor=sensor, action=act_cfg,
                              observation=obs_cfg, reward=SocialReward(),
                              time_step=0.1)
    return env, side


def make_navground(args):
    import numpy as np
    import navground.sim
    import importlib.metadata as md

    rng = np.random.default_rng(args.seed)
    penv, side = make_navground_penv(args)
    log(f"navground {md.version('navground')} navground_learning "
        f"{md.version('navground_learning')} side={side:.2f} behavior={args.behavior} "
        f"range={args.range}")
    if args.envs == 1:
        penv.reset(seed=args.seed)
        n = len(penv.possible_agents)
        pool = []
        for _ in range(4):
            a = (np.zeros((n, 2), np.float32) if args.actions == "zero"
                 else rng.uniform(-1, 1, (n, 2)).astype(np.float32))
            pool.append(a)
        k = [0]
        resets = [0]

        def step():
            if not penv.agents:
                penv.reset()
                resets[0] += 1
            a = pool[k[0] & 3]
            penv.step({i: a[j] for j, i in enumerate(penv.agents)})
            k[0] += 1

        step.resets = resets
        return step, n
    else:
        from navground.learning.parallel_env import make_vec_from_penv
        venv = make_vec_from_penv(penv, num_envs=args.envs, processes=args.processes,
                                  seed=args.seed)
        venv.reset()
        n = len(penv.possible_agents)
        total = venv.num_envs  # = envs * agents
        assert total == n * args.envs, (total, n, args.envs)
        pool = []
        for _ in range(4):
            a = (np.zeros((total, 2), np.float32) if args.actions == "zero"
                 else rng.uniform(-1, 1, (total, 2)).astype(np.float32))
            pool.append(a)
        k = [0]

        def step():
            venv.step(pool[k[0] & 3])
            k[0] += 1

        return step, n


# --------------------------------------------------------------------------
def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--peer", choices=["gamenav", "vmas", "navground"], required=True)
    p.add_argument("--builtin", action="store_true",
                   help="gamenav: every robot runs the world's controller (no actions)")
    p.add_argument("--agents", type=int, default=12)
    p.add_argument("--envs", type=int, default=1)
    p.add_argument("--steps", type=int, default=None,
                   help="timed steps per repeat (default 200 if agents<=100 else 10)")
    p.add_argument("--warmup", type=int, default=None,
                   help="untimed warm-up steps (default 20 if agents<=100 else 2)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--budget", type=float, default=60.0,
                   help="max seconds for all timed repeats; steps reduced to fit")
    p.add_argument("--actions", choices=["random", "zero"], default="random")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--header", action="store_true", help="print CSV header first")
    # vmas
    p.add_argument("--threads", type=int, default=0,
                   help="vmas: torch.set_num_threads (0 = torch default)")
    p.add_argument("--vmas-spawn", type=float, default=0.0,
                   help="vmas: spawning half-extent (0 = max(1, sqrt(A/12)))")
    # navground
    p.add_argument("--behavior", default="HL", help="navground: HL, ORCA, ...")
    p.add_argument("--side", type=float, default=0.0,
                   help="navground: Cross side (0 = 4*sqrt(A/20))")
    p.add_argument("--range", type=float, default=5.0,
                   help="navground: state estimation / sensor range")
    p.add_argument("--processes", type=int, default=1,
                   help="navground vectorised: SuperSuit processes")
    args = p.parse_args()

    big = args.agents > 100
    steps = args.steps if args.steps is not None else (10 if big else 200)
    warmup = args.warmup if args.warmup is not None else (2 if big else 20)

    t0 = time.perf_counter()
    make = {"gamenav": make_gamenav, "vmas": make_vmas, "navground": make_navground}
    step, n = make[args.peer](args)
    t_setup = time.perf_counter() - t0
    log(f"setup {t_setup:.2f}s agents={n} envs={args.envs}")

    tw = time.perf_counter()
    for _ in range(max(1, warmup)):
        step()
    t_warm = (time.perf_counter() - tw) / max(1, warmup)
    log(f"warmup {max(1, warmup)} steps, {t_warm * 1e3:.3f} ms/step")

    if t_warm * steps * args.repeats > args.budget:
        new = max(1, int(args.budget / (t_warm * args.repeats)))
        log(f"budget: reducing steps {steps} -> {new} "
            f"(est. {t_warm * steps * args.repeats:.1f}s > {args.budget}s)")
        steps = new

    times = []
    for r in range(args.repeats):
        t = time.perf_counter()
        for _ in range(steps):
            step()
        times.append(time.perf_counter() - t)
        log(f"repeat {r}: {times[-1]:.4f}s ({times[-1] / steps * 1e3:.3f} ms/step)")
    if hasattr(step, "resets") and step.resets[0]:
        log(f"note: env was reset {step.resets[0]} times (all agents done)")

    med = statistics.median(times)
    eps = steps * args.envs / med
    if args.header:
        print(HEADER)
    peer = args.peer + ("-builtin" if args.builtin else "")
    print(f"{peer},{n},{args.envs},{steps},{med:.6f},{eps:.2f},{eps * n:.2f}",
          flush=True)


if __name__ == "__main__":
    main()
