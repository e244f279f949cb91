#!/usr/bin/env python3
"""A controller written in Python: examples/custom_controller.rs's potential field (attraction
to the goal, repulsion from every sensed neighbour and obstacle point within a range, and a
brake when too close), deciding for the whole team in one call with NumPy, run under
rapier's contacts and recorded.

    python examples/python/custom_controller.py [WORLD.ron] [--record OUT.rrd]

It is written in the Rust example's order of operations, so it gives the Rust example's
trajectory bit for bit (python/tests/test_controller.py checks the hashes).
"""

import argparse
import os

import numpy as np

import gamenav

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def norm(a):
    """|a| per row, as Rust's nalgebra computes it (sqrt(x*x + y*y))."""
    return np.sqrt(a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1])


class PotentialField(gamenav.Controller):
    """Attraction to the goal, repulsion from what is near, and a brake."""

    name = "potential-field"

    def __init__(self, world):
        self.max_speed = world.max_speed
        self.control_period = world.control_period
        self.range = 2.0 * world.ideal_distance   # repulsion within 2 R
        self.gain = 0.6                           # m^2/s
        self.stop_distance = world.tau            # the brake at the game's tau

    def decide(self, obs):
        p = obs["position"]
        to_goal = obs["goal"] - p
        dist = norm(to_goal)
        # Full speed to the goal, slower in the last control period.
        far = dist > 1e-9
        safe = np.where(far, dist, 1.0)
        scale = np.minimum(self.max_speed, safe / self.control_period) / safe
        v = np.where(far[:, None], to_goal * scale[:, None], 0.0)
        sensed = [(obs["neighbours"], obs["neighbour_mask"]),
                  (obs["obstacles"], obs["obstacle_mask"])]
        # Repulsion from every sensed point within range, neighbours then obstacles.
        for points, mask in sensed:
            for j in range(points.shape[1]):
                away = p - points[:, j]
                d = np.maximum(norm(away), 1e-6)
                push = mask[:, j] & (d < self.range)
                k = self.gain * (1.0 / d - 1.0 / self.range)
                v = np.where(push[:, None], v + away / d[:, None] * k[:, None], v)
        # The brake: drop the part of the velocity towards anything closer than tau.
        for points, mask in sensed:
            for j in range(points.shape[1]):
                toward = points[:, j] - p
                d = np.maximum(norm(toward), 1e-6)
                along = (v[:, 0] * toward[:, 0] + v[:, 1] * toward[:, 1]) / d
                brake = mask[:, j] & (d < self.stop_distance) & (along > 0.0)
                v = np.where(brake[:, None], v - toward / d[:, None] * along[:, None], v)
        speed = norm(v)
        over = speed > self.max_speed
        return np.where(over[:, None], v * (self.max_speed / np.where(over, speed, 1.0))[:, None], v)


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("world", nargs="?", default=os.path.join(ROOT, "worlds", "obstacle_field.ron"))
    ap.add_argument("--record", default=os.path.join(ROOT, "recordings", "python_potential_field.rrd"))
    args = ap.parse_args()
    world = gamenav.World.load(args.world)
    sim = gamenav.Simulation(world, controller=PotentialField(world), record=args.record)
    summary = sim.run()
    print(summary)
    print(f"recording        {args.record}; open it with: rerun {args.record}")


if __name__ == "__main__":
    main()
