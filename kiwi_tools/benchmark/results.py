"""The benchmark's results: the record schema, the summary rows, the text table, ``results.json`` and ``summary.csv``.

The figures (:mod:`kiwi_tools.benchmark.plots`) are drawn from these; nothing here draws.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from agents.jsonio import write_json, write_text
from kiwi_tools.benchmark.config import BenchmarkConfig

__all__ = [
    "RECORD_FIELDS",
    "agent_label",
    "format_table",
    "record_from_stream",
    "summarize",
    "traces_of",
    "write_results",
]

#: keys of every episode record in results.json
RECORD_FIELDS: tuple[str, ...] = (
    "robot",
    "shield",
    "margins",
    "fault",
    "agent",
    "suite",
    "scenario",
    "direction_deg",
    "distance",
    "seed",
    "success",
    "time_to_goal",
    "episode_time",
    "slip_steps",
    "tipped",
    "collided",
    "odometry_error",
    "lambda_use",
    "sigma_use",
    "intervention_rate",
    "reference_time",
    "ratio_to_reference",
)


def record_from_stream(line: dict[str, Any]) -> dict[str, Any]:
    """A record as :func:`~kiwi_tools.benchmark.episode.run_episode` returned it, from its JSON in the stream.

    JSON has no NaN (:func:`agents.jsonio.json_safe` writes null); every value of a record
    outside its trace is a number or a flag, so a null there was NaN. A trace keeps its nulls.
    """
    return {k: (math.nan if v is None and k != "trace" else v) for k, v in line.items()}


def _mean(xs: Iterable[float]) -> float:
    vals = [x for x in xs if x is not None and not math.isnan(x)]
    return float(np.mean(vals)) if vals else math.nan


def _median(xs: Iterable[float]) -> float:
    vals = [x for x in xs if x is not None and not math.isnan(x)]
    return float(np.median(vals)) if vals else math.nan


def summarize(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per robot × shield × agent × suite (and "all")."""
    rows = []
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in records:
        for suite in (r["suite"], "all"):
            groups.setdefault((r["robot"], r["fault"], r["shield"], r["margins"], r["agent"], suite), []).append(r)
    for (robot, fault, shield, margins, agent, suite), rs in groups.items():
        rows.append(
            {
                "robot": robot,
                "fault": fault,
                "shield": shield,
                "margins": margins,
                "agent": agent,
                "suite": suite,
                "episodes": len(rs),
                "success_rate": sum(r["success"] for r in rs) / len(rs),
                "median_ttg": _median(r["time_to_goal"] for r in rs),
                "mean_ttg": _mean(r["time_to_goal"] for r in rs),
                "mean_ratio": _mean(r["ratio_to_reference"] for r in rs),
                "slip_steps": sum(r["slip_steps"] for r in rs),
                "slip_episodes": sum(r["slip_steps"] > 0 for r in rs),
                "tipovers": sum(r["tipped"] for r in rs),
                "collisions": sum(r["collided"] for r in rs),
                "mean_odometry_error": _mean(r["odometry_error"] for r in rs),
            }
        )
    order = {"open": 0, "obstacles": 1, "all": 2}
    rows.sort(key=lambda r: (r["robot"], r["fault"], r["agent"], order.get(r["suite"], 3), r["shield"], r["margins"]))
    return rows


def agent_label(agent: str) -> str:
    """A short name for tables: ``goto``, or ``ppo:`` and the policy's folder (``ppo:kiwi_tall-reserve``)."""
    if not agent.startswith("ppo:"):
        return agent
    path = Path(agent.split(":", 1)[1])
    return f"ppo:{path.parent.name if path.stem == 'model' and path.parent.name else path.stem}"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The summary as an aligned text table (robot and shield columns as wide as their longest name)."""
    extra = any(r["fault"] != "none" or r["margins"] != "default" for r in rows)
    rw = max([10, *(len(r["robot"]) for r in rows)])
    sw = max([19, *(len(r["shield"]) for r in rows)])
    head = (
        (f"{'fault':<11} {'margins':<11} " if extra else "")
        + f"{'robot':<{rw}} {'suite':<9} {'agent':<24} {'shield':<{sw}} {'eps':>4} {'success':>8} {'med TTG':>8} "
        f"{'mean TTG':>9} {'/ optimum':>9} {'slip st':>8} {'slip ep':>8} {'tipped':>7} {'collided':>8} {'odo err':>8}"
    )
    lines = [head, "-" * len(head)]

    def num(x: float, fmt: str = ".2f") -> str:
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)

    for r in rows:
        lines.append(
            (f"{r['fault'][:11]:<11} {r['margins'][:11]:<11} " if extra else "")
            + f"{r['robot']:<{rw}} {r['suite']:<9} {agent_label(r['agent'])[:24]:<24} {r['shield']:<{sw}} "
            f"{r['episodes']:>4} "
            f"{100 * r['success_rate']:>7.1f}% {num(r['median_ttg']):>8} {num(r['mean_ttg']):>9} "
            f"{num(r['mean_ratio'], '.3f'):>9} {r['slip_steps']:>8} {r['slip_episodes']:>8} {r['tipovers']:>7} "
            f"{r['collisions']:>8} {num(r['mean_odometry_error'], '.3f'):>8}"
        )
    return "\n".join(lines)


def traces_of(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The traced episodes' paths and λ/σ, with the robot, shield, agent and scenario they belong to."""
    return [{k: r[k] for k in ("robot", "shield", "agent", "scenario", "trace")} for r in records if "trace" in r]


def write_results(out: Path, cfg: BenchmarkConfig, records: list[dict[str, Any]], rows: list[dict[str, Any]]) -> None:
    """``results.json``, ``traces.json`` and ``summary.csv`` in ``out`` (the figures: :func:`write_outputs`)."""
    out.mkdir(parents=True, exist_ok=True)
    episodes = [{k: r[k] for k in RECORD_FIELDS} for r in records]
    doc = {"schema": 1, "config": asdict(cfg), "record_fields": list(RECORD_FIELDS), "episodes": episodes}
    write_json(out / "results.json", doc)
    write_json(out / "traces.json", traces_of(records), indent=None)
    buf = io.StringIO(newline="")
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["robot"])
    writer.writeheader()
    writer.writerows(rows)
    write_text(out / "summary.csv", buf.getvalue())
