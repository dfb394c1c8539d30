"""``kiwi stress``: every shield against random full-stick commands, on presets and on random robots.

What it runs and writes is in ``kiwi stress --help`` (:mod:`kiwi_tools.stress.cli`).
The modules, each importing only those listed below it:

* :mod:`~kiwi_tools.stress.cli`: the ``kiwi stress`` command and :func:`config_from_args`;
* :mod:`~kiwi_tools.stress.outputs`: everything written to ``--out`` (``results.json``, then the figure);
* :mod:`~kiwi_tools.stress.plots`: the figure, drawn from the results;
* :mod:`~kiwi_tools.stress.runner`: the robots and every rollout through the executor seam (streamed, resumable);
* :mod:`~kiwi_tools.stress.rollout`: one rollout and its counts;
* :mod:`~kiwi_tools.stress.results`: the rows, the worst case per shield, the JSON document and the tables;
* :mod:`~kiwi_tools.stress.config`: :class:`StressConfig`, the presets and the sensing modes.
"""

from __future__ import annotations

from kiwi_tools.stress.cli import add_parser, config_from_args
from kiwi_tools.stress.config import DEFAULT_SHIELDS, PRESETS, REFERENCE_SHIELD, SENSING_FAULTS, StressConfig
from kiwi_tools.stress.outputs import write_outputs
from kiwi_tools.stress.plots import plot_stress
from kiwi_tools.stress.results import ShieldSummary, StressResult, StressRow, format_table, summarize
from kiwi_tools.stress.rollout import RolloutTask, run_rollout
from kiwi_tools.stress.runner import run_stress

__all__ = [
    "DEFAULT_SHIELDS",
    "PRESETS",
    "REFERENCE_SHIELD",
    "SENSING_FAULTS",
    "RolloutTask",
    "ShieldSummary",
    "StressConfig",
    "StressResult",
    "StressRow",
    "add_parser",
    "config_from_args",
    "format_table",
    "plot_stress",
    "run_rollout",
    "run_stress",
    "summarize",
    "write_outputs",
]
