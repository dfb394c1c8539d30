"""The ``kiwi perf`` table, as Markdown (readable in a terminal, pasteable into docs)."""

from __future__ import annotations

import math

from .config import PEER_MISSING
from .result import PerfResult


def _fmt(value: float | None) -> str:
    if value is None:
        return "n/a"
    if not math.isfinite(value):
        return str(value)
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    if abs(value) >= 100:
        return f"{value:.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    return f"{value:.3g}" if abs(value) < 1 else f"{value:.2f}"


def format_table(res: PerfResult) -> str:
    """The table as Markdown (readable in a terminal, pasteable into docs)."""
    m, c = res.meta, res.config
    cores = m.get("cores", {})
    head = (
        f"kiwi perf: robot {c.robot}, {c.env_steps:,} env steps × {c.repeats} (median), "
        f"pinned to core {cores.get('pinned')} of {cores.get('affinity_before')}, "
        f"load average {m.get('load_before', [0])[0]:.2f} → {m.get('load_after', [0])[0]:.2f}, "
        f"Python {m.get('python')}"
    )
    lines = [
        head,
        "",
        "| section | measurement | value | unit | target | met | note |",
        "|---|---|---:|---|---|---|---|",
    ]
    for r in res.rows:
        met = {True: "met", False: "missed", None: ""}[r.met]
        value = _fmt(r.value) if r.value is not None else (r.note if r.note.startswith(PEER_MISSING) else "n/a")
        note = "" if value == r.note else r.note
        lines.append(f"| {r.section} | {r.what} | {value} | {r.unit} | {r.target} | {met} | {note} |")
    return "\n".join(lines)
