"""The time-to-goal benchmark, ``kiwi benchmark``: every robot × shield × agent on the default suite.

What it runs and writes is in ``kiwi benchmark --help`` (:mod:`kiwi_tools.benchmark.cli`).
The modules, each importing only those listed below it:

* :mod:`~kiwi_tools.benchmark.cli`: the ``kiwi benchmark`` command;
* :mod:`~kiwi_tools.benchmark.outputs`: everything written to ``--out`` (results, then figures);
* :mod:`~kiwi_tools.benchmark.plots`: the figures, drawn from the records, and the shields' colours;
* :mod:`~kiwi_tools.benchmark.runner`: every episode through the executor seam (streamed, resumable),
  then the time-optimal reference times;
* :mod:`~kiwi_tools.benchmark.episode`: one episode and its record;
* :mod:`~kiwi_tools.benchmark.results`: the record schema, the summary rows and table,
  ``results.json`` and ``summary.csv``;
* :mod:`~kiwi_tools.benchmark.tasks`: the suite's episodes and where a ``ppo:PATH`` policy lives;
* :mod:`~kiwi_tools.benchmark.config`: :class:`BenchmarkConfig`.
"""

from __future__ import annotations

from kiwi_tools.benchmark.cli import add_parser
from kiwi_tools.benchmark.config import BenchmarkConfig
from kiwi_tools.benchmark.episode import run_episode
from kiwi_tools.benchmark.outputs import write_outputs
from kiwi_tools.benchmark.results import RECORD_FIELDS, agent_label, format_table, summarize
from kiwi_tools.benchmark.runner import run_benchmark
from kiwi_tools.benchmark.tasks import Task, ppo_path, tasks_for

__all__ = [
    "RECORD_FIELDS",
    "BenchmarkConfig",
    "Task",
    "add_parser",
    "agent_label",
    "format_table",
    "ppo_path",
    "run_benchmark",
    "run_episode",
    "summarize",
    "tasks_for",
    "write_outputs",
]
