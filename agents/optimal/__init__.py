"""Time-optimal reference moves: rest to rest, under MODEL.md's limits.

Two references for the time-to-goal benchmark:

* :func:`time_optimal` (``collocation``): the minimum time with the path and
  the heading free, by direct (trapezoidal) collocation with CasADi's ``Opti``
  and IPOPT; every node satisfies the wheel-speed limit, no slip with load
  transfer, no tipover and the motor torque–speed envelope, all built from
  :func:`kiwi_env.mechanics.linear_maps` (the formulation: its module's doc).
* :func:`straight_line_optimal` (``straight_line``): the straight path at fixed
  heading, with its speed profile from forward–backward integration over
  distance using the acceleration reserve σ. A feasible (so slower or equal)
  check on the first.

:func:`reference_time` (``cache``) caches either by a hash of the robot's
physical fields and the scenario: it reads the committed
``configs/benchmark/reference_cache.json`` and the user's cache
(:func:`user_cache_path`), and writes new times to the user's, never into the
package. The committed cache was made with::

    kiwi optimal --robot kiwi --robot kiwi_tall --cache configs/benchmark/reference_cache.json

which solves the default scenarios (:func:`default_scenarios` in
``precompute``: from rest, start heading 0, goals every 15° at 1 m and 3 m)
and prints a table of the collocation and straight-line times, their ratio
and the solve time per move (``cli``). Goals are relative to the start: a
benchmark that starts elsewhere passes ``goal − start``.

The limits hold at the nodes; between nodes the trapezoidal interpolant can
overshoot them a little where the acceleration switches. How much, how the
time converges with the number of intervals, and what the table above
measured on the shipped robots are in docs/optimal.md, with the commands.
"""

from __future__ import annotations

from agents.optimal.cache import (
    FORMULATION_VERSION,
    METHODS,
    default_cache_path,
    reference_time,
    scenario_key,
    user_cache_path,
)
from agents.optimal.cli import main
from agents.optimal.collocation import time_optimal
from agents.optimal.precompute import default_scenarios, precompute
from agents.optimal.straight_line import straight_line_optimal
from agents.optimal.trajectory import Trajectory

__all__ = [
    "FORMULATION_VERSION",
    "METHODS",
    "Trajectory",
    "default_cache_path",
    "default_scenarios",
    "main",
    "precompute",
    "reference_time",
    "scenario_key",
    "straight_line_optimal",
    "time_optimal",
    "user_cache_path",
]
