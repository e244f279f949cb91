#!/usr/bin/env bash
# Throughput of gamenav's VectorEnv beside VMAS and navground_learning, measured in one
# session, the peers taking turns for each (agents, worlds) configuration. Needs a venv
# with gamenav (pip install ./python), vmas (and torch) and navground-learning:
#
#   python3 -m venv peers && peers/bin/pip install ./python vmas navground-learning supersuit stable-baselines3
#   PY=peers/bin/python bash python/bench/side_by_side.sh > side_by_side.csv
#
# VMAS with 1,000 agents takes over a minute a step here: one world, one step. navground
# with 1,000 agents: 1 and 4 worlds, a few steps.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PY:-python3}
run() { "$PY" throughput.py "$@" 2>>side_by_side.log; }
echo "peer,agents,envs,steps,seconds_median,env_steps_per_s,agent_steps_per_s"
for envs in 1 16 64; do
  run --peer gamenav --agents 12 --envs "$envs" --steps 200 --repeats 3
  run --peer gamenav --agents 12 --envs "$envs" --steps 200 --repeats 3 --builtin
  run --peer vmas --agents 12 --envs "$envs" --steps 200 --repeats 3 --budget 40
  run --peer navground --agents 12 --envs "$envs" --steps 200 --repeats 3 --budget 40
done
for envs in 1 16 64; do
  run --peer gamenav --agents 1000 --envs "$envs" --steps 20 --warmup 2 --repeats 3 --budget 40
  run --peer gamenav --agents 1000 --envs "$envs" --steps 20 --warmup 2 --repeats 3 --budget 40 --builtin
done
run --peer navground --agents 1000 --envs 1 --steps 10 --repeats 3 --budget 40
run --peer navground --agents 1000 --envs 4 --steps 3 --warmup 1 --repeats 1 --budget 40
run --peer vmas --agents 1000 --envs 1 --steps 1 --warmup 1 --repeats 1 --budget 1
