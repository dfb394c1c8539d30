"""``kiwi perf``: what the env, the shields and the simulator cost, beside the alternatives, in one run.

One process run measures and prints a table (and writes ``DIR/perf.json``):

* env steps/s of ``KiwiDrive-v0`` with every shield (and each against the
  reserve shield's) and of ``KiwiDriveObstacles-v0`` (reserve, and its
  default ``reserve+stop``), random
  actions (sampled before the clock starts), resets included, median of the
  repeats;
* the same for Gymnasium's ``CartPole-v1`` (a floor: almost no physics) and
  for gym-pusht's ``PushT-v0`` (a pymunk env, state observations), the peer,
  run in a subprocess with another interpreter (``--peer-python``) because
  gym-pusht 0.1.8 pins pymunk < 7; the ratios ours/peer;
* :func:`shields.acceleration_reserve` and the whole :class:`ReserveShield`
  step, µs per call for one robot (on the states and commands an env run
  gives it, and on random ones) and per robot for batches; the raw base and
  the constant boxes per call beside it;
* :class:`shields.qp.QPShield` (an OSQP projection onto the same set) per call
  and its ratio to the reserve shield;
* :class:`kiwi_env.sim.Simulator` per control step and per substep (constant
  wheel setpoints);
* where an env step's time goes (shield, simulator, the rest);
* the cold start: imports and the first env step in a fresh interpreter,
  with the compiled kernels (numba's cache warm, and empty) and with the
  reference implementations;
* a small PPO training run (stable-baselines3's ``learn()``) and the env's
  share of its time.

Rows with a goal show it beside the figure and whether it is met.

Every figure is a median of the process's CPU time (``time.process_time``,
the peer's in its own interpreter too) with the process pinned to one core,
so the time the scheduler gives other jobs on a shared machine is not
counted; the cold start, a fresh interpreter's imports and first step, is
wall-clock. The table's header gives the core and the load average, because
on a shared machine both still matter (caches, memory bandwidth). These are
measurements, not tests.

Modules: :mod:`~kiwi_tools.perf.config` (the run's sizes, a table row),
:mod:`~kiwi_tools.perf.timing` (medians, the pinned core),
:mod:`~kiwi_tools.perf.envs` (env steps/s, the step breakdown, the profile),
:mod:`~kiwi_tools.perf.peer` (PushT-v0 in its own interpreter),
:mod:`~kiwi_tools.perf.costs` (shields and simulator per call),
:mod:`~kiwi_tools.perf.coldstart` (fresh interpreters),
:mod:`~kiwi_tools.perf.training` (PPO ``learn()``),
:mod:`~kiwi_tools.perf.result` (one run), :mod:`~kiwi_tools.perf.text` (the
table) and :mod:`~kiwi_tools.perf.cli` (the ``kiwi perf`` arguments).
``benchmarks/bench_reserve.py`` runs the shield section alone (``measure(..., sections=("shields",))``).
"""

from __future__ import annotations

from kiwi_tools.perf.cli import add_parser, run
from kiwi_tools.perf.coldstart import cold_rows, cold_start
from kiwi_tools.perf.config import PEER_ENV, PEER_MISSING, SHIELDS, PerfConfig, Row
from kiwi_tools.perf.costs import qp_rows, shield_rows, sim_rows
from kiwi_tools.perf.envs import env_rate, env_rows, env_states, profile_env, share_rows, step_breakdown
from kiwi_tools.perf.peer import peer_rate, peer_rows
from kiwi_tools.perf.result import SECTIONS, PerfResult, measure
from kiwi_tools.perf.text import format_table
from kiwi_tools.perf.timing import one_core
from kiwi_tools.perf.training import training_rows

__all__ = [
    "PEER_ENV",
    "PEER_MISSING",
    "SECTIONS",
    "SHIELDS",
    "PerfConfig",
    "PerfResult",
    "Row",
    "add_parser",
    "cold_rows",
    "cold_start",
    "env_rate",
    "env_rows",
    "env_states",
    "format_table",
    "measure",
    "one_core",
    "peer_rate",
    "peer_rows",
    "profile_env",
    "qp_rows",
    "run",
    "share_rows",
    "shield_rows",
    "sim_rows",
    "step_breakdown",
    "training_rows",
]
