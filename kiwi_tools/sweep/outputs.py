"""A sweep's results: ``summary.csv``, the printed tables, and learning curves over seeds with a confidence band."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.jsonio import write_text
from kiwi_tools.curves import iqm, load_curves, plot_curves
from kiwi_tools.sweep.config import Trial, trial_name

__all__ = ["SUMMARY_FILE", "format_tables", "groups", "write_outputs"]

SUMMARY_FILE = "summary.csv"
#: the summary's columns after the grid's keys.
COLUMNS: tuple[str, ...] = (
    "trial",
    "shield",
    "robot",
    "seed",
    "timesteps",
    "success_rate",
    "time_to_goal_mean",
    "eval_violations",
    "tipovers",
    "slip_steps",
    "collisions",
    "violations",
    "wall_time_s",
)


def _varying(trials: Sequence[Trial]) -> set[str]:
    """The grid keys whose value is not the same in every trial."""
    values: dict[str, set[str]] = {}
    for t in trials:
        for k, v in t.point:
            values.setdefault(k, set()).add(json.dumps(v, sort_keys=True))
    return {k for k, vs in values.items() if len(vs) > 1}


def groups(trials: Sequence[Trial], leave_out: tuple[str, ...] = ("shield", "seed")) -> dict[str, list[Trial]]:
    """Trials by the grid values that vary, but for ``leave_out``, in trial order: ``{label: trials}``."""
    varying = _varying(trials) - set(leave_out)
    out: dict[str, list[Trial]] = {}
    for t in trials:
        out.setdefault(trial_name({k: v for k, v in t.point if k in varying}), []).append(t)
    return out


def _num(x: Any, fmt: str = ".2f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _mean(xs: Sequence[float | None]) -> float | None:
    vals = [x for x in xs if x is not None]
    return float(np.mean(vals)) if vals else None


def format_tables(trials: Sequence[Trial], records: Sequence[dict[str, Any]]) -> str:
    """Per trial, then per shield (and other grid values) over seeds: the text ``kiwi sweep`` prints."""
    w = max(len(t.name) for t in trials)
    head = f"{'trial':{w}s}  success  time-to-goal [s]  tipovers  slip steps  collisions  wall [s]"
    lines = [head, "-" * len(head)]
    for r in records:
        lines.append(
            f"{r['trial']:{w}s}  {r['success_rate']:7.0%}  {_num(r['time_to_goal_mean']):>16s}  {r['tipovers']:8d}  "
            f"{r['slip_steps']:10d}  {r['collisions']:10d}  {_num(r['wall_time_s'], '.1f'):>8s}"
        )
    by_name = {r["trial"]: r for r in records}
    grouped = groups(trials, ("seed",))
    one = len(grouped) == 1  # nothing but the seed varies: the row is the shield's
    rows = {(ts[0].shield if one else label): [by_name[t.name] for t in ts] for label, ts in grouped.items()}
    w = max(len(k) for k in rows)
    head = f"{'over seeds':{w}s}  seeds  success mean  success IQM  time-to-goal mean [s]  violations mean"
    lines += ["", head, "-" * len(head)]
    for label, rs in rows.items():
        success = np.array([r["success_rate"] for r in rs], dtype=float)
        ttg = _num(_mean([r["time_to_goal_mean"] for r in rs]))
        violations = _num(_mean([r["violations"] for r in rs]), ".1f")
        lines.append(
            f"{label:{w}s}  {len(rs):5d}  {float(np.mean(success)):12.0%}  {iqm(success):11.0%}  "
            f"{ttg:>21s}  {violations:>15s}"
        )
    return "\n".join(lines)


def _write_summary(out: Path, trials: Sequence[Trial], records: Sequence[dict[str, Any]]) -> Path:
    keys = [k for k, _ in trials[0].point if k not in COLUMNS]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=[*COLUMNS[:1], *keys, *COLUMNS[1:]], extrasaction="ignore")
    writer.writeheader()
    for r in records:
        writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in writer.fieldnames})
    write_text(out / SUMMARY_FILE, buf.getvalue())
    return out / SUMMARY_FILE


def _figure(out: Path, trials_dir: Path, label: str, members: Sequence[Trial], one: bool) -> Path:
    runs = load_curves([trials_dir / t.name for t in members])
    robots = ", ".join(sorted({Path(t.robot).stem for t in members}))
    seeds = len({t.seed for t in members})
    title = f"PPO on {members[0].env} ({robots}) through each shield, {seeds} seeds{'' if one else ': ' + label}"
    return plot_curves(runs, out / ("curves.png" if one else f"curves-{label}.png"), title=title, band=True)


def write_outputs(
    out: Path, trials: Sequence[Trial], records: Sequence[dict[str, Any]], trials_dir: Path
) -> list[Path]:
    """``summary.csv`` and one learning-curve figure per group of :func:`groups`; returns the paths written."""
    written = [_write_summary(out, trials, records)]
    grouped = groups(trials)
    for label, members in grouped.items():
        written.append(_figure(out, trials_dir, label, members, len(grouped) == 1))
    return written
