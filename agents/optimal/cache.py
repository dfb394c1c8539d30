"""Reference times cached by the robot's physics and the scenario (:func:`reference_time`).

The benchmark reads the committed ``configs/benchmark/reference_cache.json``
(:func:`default_cache_path`) and the user's cache (:func:`user_cache_path`),
and writes new times to the user's, never into the package.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import time as _time
from pathlib import Path
from typing import Any

from agents.optimal.collocation import time_optimal
from agents.optimal.straight_line import straight_line_optimal
from agents.optimal.trajectory import DEFAULT_DS, DEFAULT_INTERVALS, GoalXY
from kiwi_model.config import config_dir
from kiwi_model.spec import RobotSpec, load_robot

__all__ = [
    "FORMULATION_VERSION",
    "METHODS",
    "default_cache_path",
    "reference_time",
    "scenario_key",
    "user_cache_path",
]

#: what :func:`reference_time` can compute.
METHODS: tuple[str, ...] = ("collocation", "straight_line")

#: bump when the formulation changes, so stale cache entries are not reused.
FORMULATION_VERSION = 1


def default_cache_path() -> Path:
    """``configs/benchmark/reference_cache.json``: the committed cache (read-only for the benchmark)."""
    return config_dir() / "benchmark" / "reference_cache.json"


def user_cache_path() -> Path:
    """Where new reference times go: the user's cache folder (``KIWI_CACHE_DIR`` overrides it).

    The benchmark never writes into the package or the checkout: times for a
    robot or scenario the committed cache lacks are solved once and kept here.
    """
    import platformdirs

    folder = os.environ.get("KIWI_CACHE_DIR") or platformdirs.user_cache_dir("kiwi-reserve")
    return Path(folder) / "reference_cache.json"


def _plain(value: Any) -> Any:
    """Numbers as floats, tuples as lists: one spelling per physical value."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, bool) or not isinstance(value, int | float):
        return value
    return float(value)


def _spec_fields(spec: RobotSpec) -> dict[str, Any]:
    """The spec's physical fields (not its name: two files with one robot share entries)."""
    fields = dataclasses.asdict(spec)
    fields.pop("name", None)
    return _plain(fields)


def _scenario(goal_world_xy: GoalXY, start_heading: float, method: str, n_intervals: int) -> dict[str, Any]:
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of: {', '.join(METHODS)}")
    goal = [round(float(x), 4) for x in goal_world_xy]  # 0.1 mm
    resolution = {"n_intervals": int(n_intervals)} if method == "collocation" else {"ds": DEFAULT_DS}
    return {"goal": goal, "heading": round(float(start_heading), 6), "method": method, **resolution}


def scenario_key(
    spec: RobotSpec,
    goal_world_xy: GoalXY,
    start_heading: float = 0.0,
    method: str = "collocation",
    n_intervals: int = DEFAULT_INTERVALS,
) -> str:
    """The cache key: a SHA-256 of the spec's fields, the scenario and the formulation version."""
    payload = {
        "version": FORMULATION_VERSION,
        "spec": _spec_fields(spec),
        "scenario": _scenario(goal_world_xy, start_heading, method, n_intervals),
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:32]


def _read_cache(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except json.JSONDecodeError as exc:
        raise ValueError(f"reference cache {path} is not valid JSON ({exc}); delete it to rebuild") from None
    return dict(data.get("entries", {}))


def _write_entry(path: Path, key: str, entry: dict[str, Any]) -> None:
    """Merge one entry into the cache file atomically (temp file, then os.replace).

    Re-reading just before the replace keeps what parallel writers added in the
    meantime; a writer racing inside that window can still drop an entry, which
    only costs a re-solve later, never a corrupt file.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    entries = _read_cache(path)
    entries[key] = entry
    body = json.dumps({"format": 1, "entries": entries}, indent=1, sort_keys=True) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes the file private; the cache is shared, like any config.
        os.chmod(tmp, path.stat().st_mode & 0o777 if path.exists() else 0o644)
        with os.fdopen(fd, "w") as fh:
            fh.write(body)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _solve(spec: RobotSpec, scenario: dict[str, Any]) -> tuple[float, str]:
    """Time and status for a scenario; a failed collocation falls back to the straight line."""
    goal, heading = scenario["goal"], scenario["heading"]
    if scenario["method"] == "straight_line":
        return straight_line_optimal(spec, goal, heading).time, "integrated"
    traj = time_optimal(spec, goal, heading, scenario["n_intervals"])
    if traj.success:
        return traj.time, traj.solver_status
    # The last iterate of a failed solve need not be feasible; the straight line is.
    return straight_line_optimal(spec, goal, heading).time, f"{traj.solver_status} (straight-line fallback)"


def reference_time(
    spec: RobotSpec | str | Path,
    goal_world_xy: GoalXY,
    start_heading: float = 0.0,
    method: str = "collocation",
    n_intervals: int = DEFAULT_INTERVALS,
    cache_path: str | Path | None = None,
) -> float:
    """The reference time of a rest-to-rest move from the origin, cached by scenario.

    Args:
        spec: the robot (a spec, a preset name or a YAML path).
        goal_world_xy: goal position in the world frame [m] (rounded to 0.1 mm).
        start_heading: heading at the start [rad].
        method: ``"collocation"`` (:func:`time_optimal`) or ``"straight_line"``.
        n_intervals: collocation intervals.
        cache_path: the JSON cache to read and write; default: read the committed
            cache (:func:`default_cache_path`), then the user's
            (:func:`user_cache_path`), and write new times to the user's.

    Returns:
        The time [s]. A collocation solve that fails is stored and returned as
        the straight-line time, with the solver's status beside it.
    """
    spec = load_robot(spec)
    key = scenario_key(spec, goal_world_xy, start_heading, method, n_intervals)
    if cache_path is not None:
        path = Path(cache_path)
        reads = [path]
    else:
        path = user_cache_path()
        reads = [default_cache_path(), path]
    for candidate in reads:
        hit = _read_cache(candidate).get(key)
        if hit is not None:
            return float(hit["time"])
    scenario = _scenario(goal_world_xy, start_heading, method, n_intervals)
    start = _time.perf_counter()
    value, status = _solve(spec, scenario)
    entry = {
        "robot": spec.name,
        **scenario,
        "time": value,
        "status": status,
        "solve_seconds": round(_time.perf_counter() - start, 3),
    }
    _write_entry(path, key, entry)
    return value
