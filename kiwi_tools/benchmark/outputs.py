"""Everything ``kiwi benchmark`` writes: the results (:mod:`~kiwi_tools.benchmark.results`), then the figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kiwi_tools.benchmark.config import BenchmarkConfig
from kiwi_tools.benchmark.results import traces_of, write_results
from kiwi_tools.warm_call import WarmCall

__all__ = ["PLOT_ALL", "write_outputs"]

#: The figures' function, for a :class:`~kiwi_tools.warm_call.WarmCall` that imports matplotlib during the run.
PLOT_ALL = ("kiwi_tools.benchmark.plots", "plot_all")


def write_outputs(
    out: Path,
    cfg: BenchmarkConfig,
    records: list[dict[str, Any]],
    rows: list[dict[str, Any]],
    workers: int = 1,
    figures: WarmCall | None = None,
) -> None:
    """results.json, summary.csv and the figures (drawn in up to ``workers`` processes).

    ``figures``: a :class:`~kiwi_tools.warm_call.WarmCall` of :data:`PLOT_ALL` started
    with the run, which draws them (the same files); without one they are drawn here.
    """
    write_results(out, cfg, records, rows)
    figures = figures or WarmCall(*PLOT_ALL, start=False)  # matplotlib only when drawing
    figures.call(out, records, traces_of(records), workers=workers)
