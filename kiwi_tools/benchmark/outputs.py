"""Everything ``kiwi benchmark`` writes: the results (:mod:`~kiwi_tools.benchmark.results`), then the figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from kiwi_tools.benchmark.config import BenchmarkConfig
from kiwi_tools.benchmark.results import traces_of, write_results

__all__ = ["write_outputs"]


def write_outputs(
    out: Path, cfg: BenchmarkConfig, records: list[dict[str, Any]], rows: list[dict[str, Any]], workers: int = 1
) -> None:
    """results.json, summary.csv and the figures (drawn in up to ``workers`` processes)."""
    write_results(out, cfg, records, rows)
    from kiwi_tools.benchmark.plots import plot_all  # matplotlib only when drawing

    plot_all(out, records, traces_of(records), workers=workers)
