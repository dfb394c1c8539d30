"""Everything ``kiwi stress`` writes: ``results.json`` (:meth:`StressResult.to_json`), then the figure."""

from __future__ import annotations

from pathlib import Path

from kiwi_tools.stress.plots import plot_stress
from kiwi_tools.stress.results import StressResult

__all__ = ["write_outputs"]


def write_outputs(out: Path, result: StressResult) -> list[Path]:
    """``results.json`` and ``stress.png`` in ``out``; returns their paths."""
    from agents.jsonio import write_json

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "results.json", result.to_json())
    return [out / "results.json", plot_stress(result, out / "stress.png")]
