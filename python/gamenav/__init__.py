"""gamenav from Python: the Rust core of gamenav driven step by step or run whole.

    import gamenav
    world = gamenav.World.load("worlds/obstacle_field.ron")
    summary = gamenav.Simulation(world).run()
    print(summary.trajectory_hash)      # the hash `gamenav run` prints for this world

- ``World.load(path)``, ``World.from_str(text, name=...)``, ``world.set(path, value)``
  (the command line's ``--set`` paths), ``world.instance(k)``;
- ``Simulation(world, method=None, noise=0.0, instance=None, record=None,
  controller=None, steps=None)``: ``step(actions=None)``, ``run(steps=None,
  observers=[...])``, ``close()``, and the state as NumPy arrays (``positions``,
  ``velocities``, ``headings``, ``goal``, ``goals``, ``arrived``), ``time``,
  ``step_count``, ``metrics``, ``contacts``, ``observations()``;
- ``evaluate(worlds, methods, runs=100, out="eval", ...)``: ``gamenav eval``'s files;
- ``gamenav.env``: PettingZoo ``parallel_env``, Gymnasium ``single_agent_env`` and the
  batched ``VectorEnv``.

A Python controller is a callable given the whole team's observations at once (a dict of
padded arrays, see ``Controller``) and returning an (M, 2) array of velocity targets, one
call per control step. Errors are exceptions carrying the command line's text:
``WorldError`` (a bad world file: its file, line, column and field), ``ActionError`` (a
bad velocity target), ``GamenavError`` (a failed run).
"""

from ._native import (
    METHODS,
    ActionError,
    Frame,
    GamenavError,
    RunSummary,
    Simulation,
    World,
    WorldError,
    __version__,
    evaluate,
)

__all__ = [
    "METHODS",
    "ActionError",
    "Controller",
    "Frame",
    "GamenavError",
    "RunSummary",
    "Simulation",
    "World",
    "WorldError",
    "__version__",
    "evaluate",
]


class Controller:
    """A base for Python controllers (any callable will do; this one documents the call).

    Each control step the simulation calls ``controller(obs)`` once for every robot not
    driven from outside, with ``obs`` a dict of NumPy arrays, one row per robot (M rows;
    K = the most neighbours and L = the most obstacle points any robot senses this step;
    shorter rows are padded with zeros and masked out):

    - ``robot`` (M,) int64: which robot each row is;
    - ``position``, ``velocity``, ``goal`` (M, 2): own state and goal, world frame;
    - ``heading`` (M,): radians (NaN for holonomic robots);
    - ``neighbours``, ``neighbour_velocities`` (M, K, 2), ``neighbour_mask`` (M, K);
    - ``obstacles`` (M, L, 2): each sensed obstacle's nearest boundary point, and
      ``obstacle_mask`` (M, L);
    - ``step`` (int), ``sensing_range`` (float).

    It returns an (M, 2) array of velocity targets (m/s) in the order of ``obs["robot"]``;
    a target faster than the team's speed limit is scaled down to it, one that is not
    finite ends the run with ``GamenavError`` naming the robot. ``name`` names the
    controller in summaries and recordings.
    """

    name = "python"

    def __call__(self, obs):
        return self.decide(obs)

    def decide(self, obs):  # pragma: no cover - the method subclasses write
        raise NotImplementedError("a Controller subclass decides in decide(obs)")
