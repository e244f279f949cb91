#!/usr/bin/env python3
"""A random policy through gamenav's PettingZoo environment: one agent per robot, random
velocity targets, one episode (trains nothing: it shows the loop an RL library runs).

    python examples/python/random_policy.py [WORLD.ron] [--seed K] [--steps N]
"""

import argparse
import os

import numpy as np

from gamenav.env import parallel_env

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("world", nargs="?", default=os.path.join(ROOT, "worlds", "obstacle_field.ron"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    env = parallel_env(world=args.world, noise=0.1, max_steps=args.steps)
    observations, infos = env.reset(seed=args.seed)
    for agent in env.possible_agents:
        env.action_space(agent).seed(args.seed + int(agent.split("_")[1]))
    totals = {a: 0.0 for a in env.possible_agents}
    contacts = 0
    steps = 0
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        for a, r in rewards.items():
            totals[a] += r
        contacts += sum(i["contacts"] for i in infos.values())
        steps += 1
    print(f"{env.world.name}: instance {args.seed}, {steps} steps, "
          f"observation {env.observation_space('robot_0').shape}, action {env.action_space('robot_0')}")
    r = np.array(list(totals.values()))
    print(f"return per robot: mean {r.mean():.3f}, min {r.min():.3f}, max {r.max():.3f}; "
          f"contact pair-steps {contacts // 2}")


if __name__ == "__main__":
    main()
