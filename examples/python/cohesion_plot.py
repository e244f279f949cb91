#!/usr/bin/env python3
"""Run a world from Python and plot the team's cohesion and connectivity over time with
matplotlib, the game beside ORCA, with the paper's 10% sensor noise.

    python examples/python/cohesion_plot.py [WORLD.ron] [--out cohesion.png]
"""

import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import gamenav  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def series(world, method):
    """Time, cohesion and connectivity at every frame of one run."""
    frames = []
    sim = gamenav.Simulation(world, method=method, noise=0.1)
    m = sim.metrics
    frames.append((sim.time, m["cohesion"], m["connectivity"]))
    summary = sim.run(observers=[lambda f: frames.append(
        (f.time, f.metrics["cohesion"], f.metrics["connectivity"]))])
    return frames, summary


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("world", nargs="?", default=os.path.join(ROOT, "worlds", "obstacle_field.ron"))
    ap.add_argument("--out", default=os.path.join(ROOT, "recordings", "cohesion.png"))
    args = ap.parse_args()
    world = gamenav.World.load(args.world)
    fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for method in ("game", "orca"):
        frames, summary = series(world, method)
        t, coh, con = zip(*frames)
        a.plot(t, coh, label=f"{method} ({summary.end}, step {summary.steps})")
        b.plot(t, con, label=method)
        print(f"{method:5} {summary.end:14} steps {summary.steps:4}  mean cohesion "
              f"{summary.mean_metrics['cohesion']:.3f} m  hash {summary.trajectory_hash}")
    a.axhline(world.ideal_distance, color="grey", ls="--", lw=0.8, label="ideal distance R")
    a.set_ylabel("cohesion (m)")
    b.set_ylabel("connectivity (%)")
    b.set_xlabel("time (s)")
    a.set_title(f"{world.name}: {world.robot_count} robots, 10% sensor noise")
    a.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"figure           {args.out}")


if __name__ == "__main__":
    main()
