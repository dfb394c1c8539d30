"""Training sweeps, ``kiwi sweep``: ``kiwi train`` over a grid of shields, robots, seeds and settings.

What it runs and writes is in ``kiwi sweep --help`` (:mod:`kiwi_tools.sweep.cli`).
The modules, each importing only those listed below it:

* :mod:`~kiwi_tools.sweep.cli`: the ``kiwi sweep`` command;
* :mod:`~kiwi_tools.sweep.outputs`: ``summary.csv``, the printed tables, the learning curves;
* :mod:`~kiwi_tools.sweep.runner`: which trials are finished, the rest through
  :func:`kiwi_tools.executor.run_tasks`, ``sweep.jsonl`` as they finish;
* :mod:`~kiwi_tools.sweep.trials`: one trial in a worker (``agents.train.train``) and its done marker;
* :mod:`~kiwi_tools.sweep.config`: :class:`SweepConfig` and its expansion into :class:`Trial` s.
"""

from __future__ import annotations

from kiwi_tools.sweep.cli import add_parser
from kiwi_tools.sweep.config import SweepConfig, Trial, expand, load_sweep
from kiwi_tools.sweep.runner import SweepStoppedError, run_sweep
from kiwi_tools.sweep.trials import NONDETERMINISTIC, run_trial

__all__ = [
    "NONDETERMINISTIC",
    "SweepConfig",
    "SweepStoppedError",
    "Trial",
    "add_parser",
    "expand",
    "load_sweep",
    "run_sweep",
    "run_trial",
]
