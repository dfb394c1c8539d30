"""Fill the cache for the benchmark's default moves and tabulate collocation against the straight line."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.optimal.cache import reference_time
from agents.optimal.trajectory import DEFAULT_INTERVALS
from kiwi_model.spec import RobotSpec, load_robot

__all__ = ["default_scenarios", "precompute", "table_text"]


def default_scenarios() -> list[tuple[tuple[float, float], float]]:
    """The benchmark's open-arena moves: (goal, start heading) from rest at the origin.

    24 goal directions every 15° from 0°, at 1 m and 3 m, start heading 0.
    """
    out = []
    for dist in (1.0, 3.0):
        for k in range(24):
            a = math.radians(15.0 * k)
            out.append(((dist * math.cos(a), dist * math.sin(a)), 0.0))
    return out


def precompute(
    specs: Iterable[RobotSpec | str | Path],
    scenarios: Iterable[tuple[Sequence[float], float]],
    n_intervals: int = DEFAULT_INTERVALS,
    cache_path: str | Path | None = None,
) -> list[dict[str, Any]]:
    """Fill the cache for every spec × scenario, both methods, with a progress bar.

    Returns:
        One row per spec × scenario: robot, goal, heading, distance, direction
        (deg), collocation and straight-line times, their ratio, and the
        collocation solve time (0 on a cache hit).
    """
    from tqdm import tqdm

    spec_list = [load_robot(s) for s in specs]
    scenario_list = list(scenarios)
    rows = []
    with tqdm(total=len(spec_list) * len(scenario_list), desc="reference", unit="move") as bar:
        for spec in spec_list:
            for goal, heading in scenario_list:
                start = _time.perf_counter()
                colloc = reference_time(spec, goal, heading, "collocation", n_intervals, cache_path)
                solve_s = _time.perf_counter() - start
                line = reference_time(spec, goal, heading, "straight_line", n_intervals, cache_path)
                rows.append(
                    {
                        "robot": spec.name,
                        "goal": (float(goal[0]), float(goal[1])),
                        "heading": float(heading),
                        "distance": float(math.hypot(goal[0], goal[1])),
                        "direction_deg": math.degrees(math.atan2(goal[1], goal[0])) % 360.0,
                        "collocation": colloc,
                        "straight_line": line,
                        "ratio": colloc / line,
                        "solve_seconds": solve_s,
                    }
                )
                bar.update()
    return rows


def table_text(rows: list[dict[str, Any]]) -> str:
    """:func:`precompute`'s rows as text: one line per move, then one summary line per robot."""
    lines = [f"{'robot':<12} {'dir°':>5} {'dist':>5} {'colloc s':>9} {'line s':>8} {'ratio':>6}"]
    for r in rows:
        lines.append(
            f"{r['robot']:<12} {r['direction_deg']:5.0f} {r['distance']:5.1f} "
            f"{r['collocation']:9.4f} {r['straight_line']:8.4f} {r['ratio']:6.3f}"
        )
    lines.append("")
    lines.append(f"{'robot':<12} {'moves':>5} {'mean ratio':>10} {'min':>6} {'max':>6} {'solve s/move':>12}")
    for name in dict.fromkeys(r["robot"] for r in rows):
        mine = [r for r in rows if r["robot"] == name]
        ratios = np.array([r["ratio"] for r in mine])
        solve = np.mean([r["solve_seconds"] for r in mine])
        lines.append(
            f"{name:<12} {len(mine):5d} {ratios.mean():10.4f} {ratios.min():6.3f} {ratios.max():6.3f} {solve:12.3f}"
        )
    return "\n".join(lines)
