"""``kiwi limits``: what a robot can do, as a table and as phase-space pictures.

The table lists the top speed by direction (velocity reserve λ), the
acceleration limits by direction at rest and at a given twist (acceleration
reserve σ, with what binds and on which wheel), the front-/rear-wheel-driven
asymmetry, the tipover limits and the two constant-limit boxes. The figures
draw the feasible velocity set {q : λ(q) >= 1} and the feasible acceleration
set {ξ : σ(q, ξ) >= 1} against those boxes.

Every boundary here comes from :func:`shields.velocity_reserve` and
:func:`shields.acceleration_reserve` (or their constraint rows): a ray from
the origin in direction u leaves the set at λ(u) u, resp. σ(q, u) u. Nothing
in this package re-derives the model.

Modules: :mod:`~kiwi_tools.limits.boundaries` (directions and the boundaries
of the feasible sets), :mod:`~kiwi_tools.limits.table` (the numbers),
:mod:`~kiwi_tools.limits.text` (the printed table),
:mod:`~kiwi_tools.limits.draw` and :mod:`~kiwi_tools.limits.plots` (the
figures; matplotlib loads only when they are drawn) and
:mod:`~kiwi_tools.limits.cli` (the ``kiwi limits`` arguments).
"""

from __future__ import annotations

from kiwi_tools.limits.boundaries import AccelBoundary, accel_boundary, velocity_boundary, velocity_slice
from kiwi_tools.limits.cli import add_parser, run
from kiwi_tools.limits.plots import FIGURE_NAMES, write_figures
from kiwi_tools.limits.table import limits_table
from kiwi_tools.limits.text import format_table

__all__ = [
    "FIGURE_NAMES",
    "AccelBoundary",
    "accel_boundary",
    "add_parser",
    "format_table",
    "limits_table",
    "run",
    "velocity_boundary",
    "velocity_slice",
    "write_figures",
]
