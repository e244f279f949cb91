"""Learning environments over gamenav's Rust core: PettingZoo, Gymnasium and a batched one.

- ``parallel_env(world=..., ...)``: a PettingZoo ``ParallelEnv``, one agent per robot;
- ``single_agent_env(world=..., robot=0, ...)``: a Gymnasium ``Env``, one learning robot
  among the others running the world's controller (the paper's game by default);
- ``VectorEnv(world, num_envs=64, ...)``: many worlds stepped at once in Rust, on rayon's
  threads, one Python call a step for all of them.

**Observation** (float32, ``obs_dim = 4 + 5 K + 3 L``, all relative to the robot, in the
world frame, metres and m/s): the goal's offset (2), the robot's own velocity (2), then
the K nearest sensed neighbours (``k_neighbours``, default 6), each its offset, its
velocity relative to the robot's and a presence flag (5), then the L nearest sensed
obstacle points (``k_obstacles``, default 6: each obstacle's nearest boundary point),
each its offset and a presence flag (3). Absent entries are zeros. What a robot senses is
what gamenav's controllers sense: within the world's sensing distance, with the run's
sensor noise (``noise``, the paper's 10% of the distance at 0.1).

**Action**: the robot's velocity target, ``Box(-v_max, v_max, (2,), float32)``; a target
longer than ``v_max`` is scaled down to it (the physics then limits the acceleration).

**Reward** per robot and step, from the paper's cost terms and the contacts (weights
``goal`` = beta1, ``cohesion`` = beta2, ``obstacle`` = 10 beta3 of the world's
``controller``, ``contact`` = 1, ``arrival`` = 1; any of them replaced through
``weights={...}``)::

    goal * (progress towards the robot's goal this step, m)
    - cohesion * control_period * ((mean distance to the sensed neighbours - R) / R)^2
    - obstacle * max(0, tau - clearance) / tau     (clearance: to the nearest sensed
                                                    obstacle surface)
    - contact * (contact pairs the robot was in this step)
    + arrival  (at the step it arrives)

**Episodes**: ``reset(seed=k)`` starts randomised instance k of the world (as
``gamenav run --instance k``; the world as written if it has no ``randomize``), so
episodes are paired with the evaluation's; ``reset()`` without a seed takes the next
instance. A robot terminates when it reaches its goal (within the world's reach
threshold; it then holds still, still a body others can touch); every robot is truncated
at the step limit (``max_steps``, default the world's).
"""

from __future__ import annotations

import functools
import os
from typing import Any, Optional

import numpy as np

from . import _native
from ._native import World

__all__ = ["parallel_env", "single_agent_env", "VectorEnv", "GamenavParallelEnv", "GamenavSingleAgentEnv"]


def _world(world) -> World:
    if isinstance(world, World):
        return world
    return World.load(os.fspath(world))


def _render_rgb(positions, goals, radius, size=400):
    """A top-down picture: robots as blue disks, goals as green squares (numpy only)."""
    pts = np.concatenate([positions, goals])
    lo = pts.min(axis=0) - 2.0
    hi = pts.max(axis=0) + 2.0
    scale = (size - 1) / max(float((hi - lo).max()), 1e-6)
    img = np.full((size, size, 3), 255, dtype=np.uint8)
    yy, xx = np.mgrid[0:size, 0:size]

    def px(p):
        q = (p - lo) * scale
        return q[0], size - 1 - q[1]

    for g in goals:
        cx, cy = px(g)
        r = max(2, int(0.15 * scale))
        img[max(0, int(cy) - r):int(cy) + r, max(0, int(cx) - r):int(cx) + r] = (40, 160, 60)
    rr = max(2.0, radius * scale)
    for p in positions:
        cx, cy = px(p)
        inside = (xx - cx) ** 2 + (yy - cy) ** 2 <= rr * rr
        img[inside] = (40, 90, 200)
    return img


try:  # The environments need PettingZoo and Gymnasium (pip install "./python[env]").
    import gymnasium
    from gymnasium import spaces
except ImportError:  # pragma: no cover - reported when an environment is made
    gymnasium = None
    spaces = None
try:
    from pettingzoo import ParallelEnv
except ImportError:  # pragma: no cover
    ParallelEnv = object


def _need(what):
    if spaces is None or (what == "pettingzoo" and ParallelEnv is object):
        raise ImportError(
            f"gamenav.env needs {what}: pip install gymnasium pettingzoo "
            "(or install gamenav with the [env] extra)"
        )


class GamenavParallelEnv(ParallelEnv):
    """A PettingZoo ``ParallelEnv`` over one gamenav world: one agent per robot (see the
    module's docs for the observation, action, reward and episodes)."""

    metadata = {"render_modes": ["rgb_array"], "name": "gamenav_v0"}

    def __init__(self, world="worlds/obstacle_field.ron", *, method=None, noise=0.0,
                 max_steps=None, k_neighbours=6, k_obstacles=6, weights=None,
                 render_mode=None):
        _need("pettingzoo")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: one of {self.metadata['render_modes']}")
        self.world = _world(world)
        self.render_mode = render_mode
        self._env = _native.TeamEnv(self.world, None, method, noise, max_steps,
                                    k_neighbours, k_obstacles, weights)
        self._robots = self._env.agents
        self.possible_agents = [f"robot_{i}" for i in self._robots]
        self._index = {a: k for k, a in enumerate(self.possible_agents)}
        self.agents = []
        self._next_instance = 0
        v = np.float32(self._env.max_speed)
        self._obs_space = spaces.Box(-np.inf, np.inf, (self._env.obs_dim,), np.float32)
        self._act_space = spaces.Box(-v, v, (2,), np.float32)

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        if seed is not None:
            self._next_instance = int(seed)
        instance = self._next_instance
        self._next_instance += 1
        obs = self._env.reset(instance)
        self.agents = list(self.possible_agents)
        observations = {a: obs[k] for k, a in enumerate(self.possible_agents)}
        infos = {a: {"instance": instance} for a in self.agents}
        return observations, infos

    def step(self, actions: dict):
        m = len(self.possible_agents)
        a = np.zeros((m, 2), dtype=np.float64)
        for agent, act in actions.items():
            if agent not in self._index:
                raise KeyError(f"no agent {agent!r}")
            a[self._index[agent]] = np.asarray(act, dtype=np.float64).reshape(2)
        obs, rewards, terminated, truncated, contacts = self._env.step(a)
        live = self.agents
        observations = {ag: obs[self._index[ag]] for ag in live}
        rew = {ag: float(rewards[self._index[ag]]) for ag in live}
        term = {ag: bool(terminated[self._index[ag]]) for ag in live}
        trunc = {ag: bool(truncated) and not term[ag] for ag in live}
        infos = {ag: {"contacts": int(contacts[self._index[ag]])} for ag in live}
        self.agents = [ag for ag in live if not (term[ag] or trunc[ag])]
        return observations, rew, term, trunc, infos

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return _render_rgb(self._env.positions(), self._env.goals(), self.world.radius)

    def close(self):
        pass


def parallel_env(world="worlds/obstacle_field.ron", **kwargs) -> GamenavParallelEnv:
    """A PettingZoo ``ParallelEnv`` of ``world`` (a path or a ``gamenav.World``): one agent
    per robot. Keywords: ``method`` (what no agent drives; unused here: every robot is an
    agent), ``noise``, ``max_steps``, ``k_neighbours``, ``k_obstacles``, ``weights``,
    ``render_mode="rgb_array"``."""
    return GamenavParallelEnv(world, **kwargs)


_GymEnv = gymnasium.Env if gymnasium is not None else object


class GamenavSingleAgentEnv(_GymEnv):
    """A Gymnasium ``Env``: robot ``robot`` learns, the other robots run ``method`` (the
    world's own by default: the paper's game). Observation, action and reward as in the
    module's docs; the episode terminates when the robot arrives."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world="worlds/obstacle_field.ron", *, robot=0, method=None,
                 noise=0.0, max_steps=None, k_neighbours=6, k_obstacles=6, weights=None,
                 render_mode=None):
        _need("gymnasium")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: one of {self.metadata['render_modes']}")
        self.world = _world(world)
        self.render_mode = render_mode
        self.robot = int(robot)
        self._env = _native.TeamEnv(self.world, [self.robot], method, noise, max_steps,
                                    k_neighbours, k_obstacles, weights)
        v = np.float32(self._env.max_speed)
        self.observation_space = spaces.Box(-np.inf, np.inf, (self._env.obs_dim,), np.float32)
        self.action_space = spaces.Box(-v, v, (2,), np.float32)
        self._next_instance = 0

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is not None:
            self._next_instance = int(seed)
        instance = self._next_instance
        self._next_instance += 1
        obs = self._env.reset(instance)
        return obs[0], {"instance": instance}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(1, 2)
        obs, rewards, terminated, truncated, contacts = self._env.step(a)
        term = bool(terminated[0])
        return (obs[0], float(rewards[0]), term, bool(truncated) and not term,
                {"contacts": int(contacts[0])})

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return _render_rgb(self._env.positions(), self._env.goals(), self.world.radius)


if gymnasium is not None:
    # gymnasium.make("gamenav/SingleAgent-v0", world=..., ...) makes the same environment.
    gymnasium.register(id="gamenav/SingleAgent-v0",
                       entry_point="gamenav.env:GamenavSingleAgentEnv")


def single_agent_env(world="worlds/obstacle_field.ron", **kwargs) -> GamenavSingleAgentEnv:
    """A Gymnasium ``Env`` of ``world``: one learning robot (``robot=0``) among the others
    running the world's controller. Keywords as ``parallel_env``'s, and ``robot``."""
    return GamenavSingleAgentEnv(world, **kwargs)


class VectorEnv:
    """``num_envs`` worlds stepped at once in Rust (rayon's threads), every robot an agent:
    one Python call a step for all of them. Arrays are batched (num_envs, agents, ...):

    - ``reset(seed=0)`` -> observations (num_envs, agents, obs_dim) float32 (world k on
      instance seed + k);
    - ``step(actions)`` with actions (num_envs, agents, 2) (or None: every robot runs the
      world's controller, for timing it) -> (observations, rewards, terminated, truncated,
      infos): rewards and terminated (num_envs, agents), truncated (num_envs,), and
      ``infos["ended"]`` (num_envs,): the worlds whose episode ended at this step (every
      robot arrived, or the step limit) and that were reset at once to the next instance
      (the observations returned are then the new episode's).
    """

    def __init__(self, world="worlds/obstacle_field.ron", num_envs=64, *, method=None,
                 noise=0.0, max_steps=None, k_neighbours=6, k_obstacles=6, weights=None,
                 seed=0):
        self.world = _world(world)
        self._kw = dict(method=method, noise=noise, max_steps=max_steps,
                        k_neighbours=k_neighbours, k_obstacles=k_obstacles, weights=weights)
        self.num_envs = int(num_envs)
        self._env = _native.VectorEnv(self.world, self.num_envs, seed=seed, **self._kw)
        self.agents = self._env.agents
        self.obs_dim = self._env.obs_dim
        self.max_speed = self._env.max_speed
        if spaces is not None:
            v = np.float32(self.max_speed)
            self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
            self.single_action_space = spaces.Box(-v, v, (2,), np.float32)

    def reset(self, seed: int = 0):
        self._env = _native.VectorEnv(self.world, self.num_envs, seed=seed, **self._kw)
        return self._env.observations()

    def step(self, actions=None):
        obs, rewards, terminated, truncated, ended = self._env.step(actions)
        return obs, rewards, terminated, truncated, {"ended": ended}

    def close(self):
        pass
