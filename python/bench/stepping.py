#!/usr/bin/env python3
"""What driving gamenav from Python costs against the command line, on the same world.

    python python/bench/stepping.py [--rounds 7]

For each world, alternated rounds of: `gamenav run WORLD --no-record` (the CLI: its summary's
wall time of the run, from its real-time factor), `Simulation(world).run()` from Python (the
same Summary's wall time) and a Python loop of `sim.step()` until the run's end (timed
around the loop: every step a call from Python, the state read never). The built-in game
decides for every robot. Prints each round and the medians, and the ratios to the CLI.
"""

import argparse
import os
import re
import statistics
import subprocess
import tempfile
import time

import gamenav

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")


def cli_wall(exe, path, steps):
    out = subprocess.run([exe, "run", path, "--no-record", "--steps", str(steps)], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    m = re.search(r"\(([\d.]+) s simulated, [\d.]+ s wall, ([\d.]+)x real time\)", out)
    return float(m.group(1)) / float(m.group(2))


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--cli", default=os.path.join(ROOT, "target", "release", "gamenav"))
    args = p.parse_args()
    tmp = tempfile.mkdtemp()
    swarm = gamenav.World.load(os.path.join(ROOT, "worlds", "swarm_10k.ron"))
    swarm.set("team.start.Grid.count", 1000.0)
    swarm_path = os.path.join(tmp, "swarm_1000.ron")
    with open(swarm_path, "w") as f:
        f.write(swarm.text)
    cases = [("obstacle_field (12 robots)", os.path.join(ROOT, "worlds", "obstacle_field.ron"), 900),
             ("swarm of 1,000 robots", swarm_path, 100)]
    print("world,round,cli_s,python_run_s,python_step_loop_s")
    for name, path, steps in cases:
        w = gamenav.World.load(path)
        rows = []
        for r in range(args.rounds):
            c = cli_wall(args.cli, path, steps)
            s = gamenav.Simulation(w, steps=steps).run()
            sim = gamenav.Simulation(w, steps=steps)
            t = time.perf_counter()
            while sim.end is None:
                sim.step()
            loop = time.perf_counter() - t
            assert sim.close().trajectory_hash == s.trajectory_hash
            rows.append((c, s.wall_time, loop))
            print(f"{name},{r},{c:.4f},{s.wall_time:.4f},{loop:.4f}", flush=True)
        med = [statistics.median(x) for x in zip(*rows)]
        print(f"# {name}: median CLI {med[0]:.4f} s, Python run() {med[1]:.4f} s "
              f"({med[1] / med[0]:.3f}x), Python step() loop {med[2]:.4f} s "
              f"({med[2] / med[0]:.3f}x); per-round ratios run {statistics.median(r[1] / r[0] for r in rows):.3f}, "
              f"loop {statistics.median(r[2] / r[0] for r in rows):.3f}", flush=True)


if __name__ == "__main__":
    main()
