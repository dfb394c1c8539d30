"""Time-optimal reference moves: rest to rest, under MODEL.md's limits.

Two references for the time-to-goal benchmark:

* :func:`time_optimal`: the minimum time with the path and the heading free,
  by direct (trapezoidal) collocation with CasADi's ``Opti`` and IPOPT.
  Decision variables are the world pose (x, y, θ), the body twist q, the body
  acceleration ξ (MODEL.md's: the derivative of the twist's body components)
  at K = n_intervals + 1 nodes, and the total time T. Every node satisfies
  the wheel-speed limit, no slip with load transfer, no tipover and the motor
  torque–speed envelope, all built from :func:`kiwi_env.mechanics.linear_maps`
  so there is one source of the physics.
* :func:`straight_line_optimal`: the straight path at fixed heading, with its
  speed profile from forward–backward integration over distance using the
  acceleration reserve σ. A feasible (so slower or equal) check on the first.

:func:`reference_time` caches either by a hash of the robot's physical fields
and the scenario: it reads the committed ``configs/benchmark/reference_cache.json``
and the user's cache (:func:`user_cache_path`), and writes new times to the
user's, never into the package. The committed cache was made with::

    kiwi optimal --robot kiwi --robot kiwi_tall --cache configs/benchmark/reference_cache.json

which solves the default scenarios (:func:`default_scenarios`: from rest,
start heading 0, goals every 15° at 1 m and 3 m) and prints a table. On this
2-core machine that took 71 s (about 0.7 s per move: seven IPOPT starts of
~0.1 s each); mean collocation / straight-line time was 0.927 on ``kiwi`` and
0.908 on ``kiwi_tall``, never above 1.001. Goals are relative to the start:
a benchmark that starts elsewhere passes ``goal − start``.

The limits hold at the nodes; between nodes the trapezoidal interpolant can
overshoot them a little where the acceleration switches (σ down to about 0.86
at interval midpoints, λ to 0.98, at 40 intervals). The time itself is
converged: 40 and 80 intervals agree within 0.15 %.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import tempfile
import time as _time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import config_dir
from kiwi_model.spec import RobotSpec, load_robot
from shields.reserve import Margins, acceleration_reserve, velocity_reserve

__all__ = [
    "METHODS",
    "Trajectory",
    "default_cache_path",
    "default_scenarios",
    "precompute",
    "reference_time",
    "scenario_key",
    "straight_line_optimal",
    "time_optimal",
    "user_cache_path",
]

#: what :func:`reference_time` can compute.
METHODS: tuple[str, ...] = ("collocation", "straight_line")

#: bump when the formulation changes, so stale cache entries are not reused.
FORMULATION_VERSION = 1

_DEFAULT_INTERVALS = 40
_DEFAULT_DS = 1e-3  # [m] straight-line integration step

#: a goal position (x, y) in the world frame, relative to the start [m].
GoalXY = Sequence[float] | np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A rest-to-rest move sampled at K nodes.

    Attributes:
        time: total duration T [s].
        t: node times, (K,) [s].
        pose: world pose (x, y, θ) at the nodes, (K, 3) [m, m, rad].
        twist: body twist q = (v_x, v_y, ω) at the nodes, (K, 3).
        accel: body acceleration ξ at the nodes, (K, 3); for the straight line
            the constant value on the segment that starts at the node (the
            last node repeats the last segment's).
        solver_status: IPOPT's return status, or ``"integrated"``.
        method: ``"collocation"`` or ``"straight_line"``.
    """

    time: float
    t: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    solver_status: str
    method: str

    @property
    def success(self) -> bool:
        """True when the solver reports an optimum (always for the straight line)."""
        return self.solver_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level", "integrated")


# ------------------------------------------------------------------ straight line
def _unit_direction(goal_world_xy: GoalXY, heading: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Distance, world unit direction and body unit direction of the goal."""
    goal = np.asarray(goal_world_xy, dtype=float)
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal_world_xy must be two finite numbers [m], got {goal_world_xy!r}")
    dist = float(np.hypot(*goal))
    if dist <= 0:
        raise ValueError("goal_world_xy must differ from the start (the origin)")
    u_world = goal / dist
    c, s = math.cos(heading), math.sin(heading)
    u_body = np.array([c * u_world[0] + s * u_world[1], -s * u_world[0] + c * u_world[1]])
    return dist, u_world, u_body


_SPEED_GRID = 4096  # speed samples of the reserve along the line


def _sweep(accel: np.ndarray, v_top: float, n_steps: int, ds: float) -> np.ndarray:
    """Speeds after accelerating from rest for ``n_steps`` steps of ``ds``.

    ``accel`` samples the reserve on a uniform speed grid over [0, v_top]. The
    reserve only shrinks with speed (the torque–speed line), so reading it at
    the grid point above a predicted end speed under-estimates the speed,
    never over-estimates it: the profile stays feasible.
    """
    cells = len(accel) - 1
    v = np.zeros(n_steps + 1)
    vk = 0.0
    for k in range(n_steps):
        a_start = accel[min(cells, math.ceil(vk / v_top * cells))]
        v_pred = min(v_top, math.sqrt(vk * vk + 2.0 * max(a_start, 0.0) * ds))
        a_end = accel[min(cells, math.ceil(v_pred / v_top * cells))]
        vk = min(v_top, math.sqrt(vk * vk + 2.0 * max(a_end, 0.0) * ds))
        v[k + 1] = vk
    return v


def straight_line_optimal(
    spec: RobotSpec,
    goal_world_xy: GoalXY,
    heading: float = 0.0,
    ds: float = _DEFAULT_DS,
    margins: Margins | None = None,
) -> Trajectory:
    """Fastest rest-to-rest move along the straight line at fixed heading (ω = 0).

    Forward pass: from rest, accelerate along the line by the reserve σ(v u, u)
    (the largest acceleration in direction u at speed v); backward pass: from
    rest at the goal, σ(v u, −u). The speed is the least of the two and the
    top speed λ(u) along u; time is integrated over distance.

    Args:
        spec: the robot.
        goal_world_xy: goal position in the world frame; the start is the origin [m].
        heading: the fixed heading θ [rad].
        ds: distance step [m].
        margins: optional shield margins (default: the exact boundary).
    """
    dist, u_world, u_body = _unit_direction(goal_world_xy, heading)
    if not ds > 0:
        raise ValueError(f"ds must be > 0 m, got {ds}")
    n_steps = max(math.ceil(dist / ds), 2)
    step = dist / n_steps
    u3 = np.array([u_body[0], u_body[1], 0.0])
    v_top = float(velocity_reserve(spec, u3))

    q = np.linspace(0.0, v_top, _SPEED_GRID + 1)[:, None] * u3
    ones = np.ones_like(q) * u3
    forward = np.asarray(acceleration_reserve(spec, q, ones, margins))
    backward = np.asarray(acceleration_reserve(spec, q, -ones, margins))
    v = np.minimum(_sweep(forward, v_top, n_steps, step), _sweep(backward, v_top, n_steps, step)[::-1])
    dt = 2.0 * step / (v[:-1] + v[1:])
    t = np.concatenate([[0.0], np.cumsum(dt)])
    s = np.linspace(0.0, dist, n_steps + 1)
    seg_accel = np.diff(v) / dt
    accel_along = np.append(seg_accel, seg_accel[-1])
    pose = np.column_stack([s * u_world[0], s * u_world[1], np.full_like(s, heading)])
    return Trajectory(
        time=float(t[-1]),
        t=t,
        pose=pose,
        twist=v[:, None] * u3,
        accel=accel_along[:, None] * u3,
        solver_status="integrated",
        method="straight_line",
    )


# ------------------------------------------------------------------ collocation
#: heading changes over the move tried as initial guesses [rad]. The straight
#: line is a stationary point by symmetry in many directions, and turning has
#: several local optima (on a kiwi, 30° and 60° apart), so turning is seeded
#: both ways by up to 90° and the fastest successful solve is kept.
_TURN_GUESSES = tuple(math.radians(d) for d in (0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0))


def _initial_guess(
    spec: RobotSpec, goal: np.ndarray, heading: float, n_intervals: int, turn: float
) -> dict[str, np.ndarray]:
    """The straight-line profile on a uniform time grid, turning by ``turn`` with progress."""
    dist = float(np.hypot(*goal))
    ref = straight_line_optimal(spec, goal, heading, ds=dist / 400)
    t = np.linspace(0.0, ref.time, n_intervals + 1)
    s = np.interp(t, ref.t, np.linspace(0.0, dist, len(ref.t)))
    speed = np.interp(t, ref.t, np.hypot(ref.twist[:, 0], ref.twist[:, 1]))
    theta = heading + turn * s / dist
    u = goal / dist
    # Body components of the world velocity speed·u, and θ̇ = turn · ṡ / d.
    vx = speed * (np.cos(theta) * u[0] + np.sin(theta) * u[1])
    vy = speed * (-np.sin(theta) * u[0] + np.cos(theta) * u[1])
    twist = np.column_stack([vx, vy, turn * speed / dist])
    pose = np.column_stack([s * u[0], s * u[1], theta])
    return {"T": np.array(ref.time), "pose": pose, "twist": twist, "accel": np.gradient(twist, t, axis=0)}


def _limit_rows(spec: RobotSpec, Q: Any, Xi: Any, margins: Margins) -> list[Any]:
    """Every limit as an expression that must be <= 0, for nodes in columns.

    Q and Xi are 3×K CasADi expressions. The motor envelope uses both lines
    τ <= τ_s (1 − ω/Ω_0) and −τ <= τ_s (1 + ω/Ω_0) with |τ| <= τ_p: exactly
    :func:`kiwi_env.mechanics.torque_bounds` when τ_s >= τ_p (the far line is
    then above τ_p), and a little conservative on the braking side near ω = 0
    otherwise, where the envelope itself jumps at ω = 0.
    """
    import casadi as ca

    mp = mechanics.linear_maps(spec)
    cx, cy = spec.cog
    vx, vy, w = Q[0, :], Q[1, :], Q[2, :]
    a0 = ca.vertcat(-w * vy - w * w * cx, w * vx - w * w * cy)
    force = ca.DM(mp.force_a0) @ a0 + ca.DM(mp.force_xi) @ Xi
    load = ca.repmat(ca.DM(mp.load_const), 1, Q.shape[1]) + ca.DM(mp.load_a0) @ a0 + ca.DM(mp.load_xi) @ Xi
    torque = ca.DM(mp.torque_a0) @ a0 + ca.DM(mp.torque_xi) @ Xi
    omega = ca.DM(spec.jacobian) @ Q / spec.wheel_radius
    mot = spec.motor
    mu = spec.ground.mu_static * margins.k_mu
    n_min = (1.0 - margins.k_n) * spec.weight / spec.n_wheels
    tau_p, tau_s = mot.peak_torque * margins.k_tau, mot.stall_torque * margins.k_tau
    return [
        force - mu * load,  # no slip, both signs
        -force - mu * load,
        n_min - load,  # no tipover
        torque - tau_p,  # current limit
        -torque - tau_p,
        torque - tau_s * (1.0 - omega / mot.no_load_speed),  # torque–speed line, motoring forward
        -torque - tau_s * (1.0 + omega / mot.no_load_speed),  # motoring backward
        omega - mot.max_speed,  # wheel-speed setpoint
        -omega - mot.max_speed,
    ]


def _body_to_world(pose: Any, twist: Any) -> Any:
    """ẋ_world = R(θ) (v_x, v_y), θ̇ = ω, column-wise."""
    import casadi as ca

    th = pose[2, :]
    vx, vy = twist[0, :], twist[1, :]
    return ca.vertcat(ca.cos(th) * vx - ca.sin(th) * vy, ca.sin(th) * vx + ca.cos(th) * vy, twist[2, :])


def time_optimal(
    spec: RobotSpec,
    goal_world_xy: GoalXY,
    start_heading: float = 0.0,
    n_intervals: int = _DEFAULT_INTERVALS,
    margins: Margins | None = None,
) -> Trajectory:
    """Minimum-time rest-to-rest move with the path and the final heading free.

    Trapezoidal collocation on a uniform grid of ``n_intervals`` intervals of
    length T / n_intervals; the limits hold at every node. The problem is not
    convex (the heading enters through R(θ) and ω v), so IPOPT starts from the
    fixed-heading straight-line profile and from the same profile turning by
    ±30°, ±60° and ±90° on the way; the fastest successful local optimum is
    returned (about 0.1 s per start at 40 intervals).

    Args:
        spec: the robot.
        goal_world_xy: goal position in the world frame; the start is the origin [m].
        start_heading: heading θ at the start [rad].
        n_intervals: collocation intervals (K = n_intervals + 1 nodes).
        margins: optional shield margins (default: the exact boundary).

    Returns:
        The :class:`Trajectory`; check :attr:`Trajectory.success`.
    """
    import casadi as ca

    if n_intervals < 2:
        raise ValueError(f"n_intervals must be >= 2, got {n_intervals}")
    goal = np.asarray(goal_world_xy, dtype=float)
    _unit_direction(goal, start_heading)  # validates the goal
    n_nodes = n_intervals + 1

    opti = ca.Opti()
    T = opti.variable()
    X = opti.variable(3, n_nodes)
    Q = opti.variable(3, n_nodes)
    Xi = opti.variable(3, n_nodes)
    h = T / n_intervals

    opti.minimize(T)
    f = _body_to_world(X, Q)
    opti.subject_to(X[:, 1:] == X[:, :-1] + h / 2 * (f[:, :-1] + f[:, 1:]))
    opti.subject_to(Q[:, 1:] == Q[:, :-1] + h / 2 * (Xi[:, :-1] + Xi[:, 1:]))
    opti.subject_to(X[:, 0] == ca.DM([0.0, 0.0, start_heading]))
    opti.subject_to(X[:2, -1] == ca.DM(goal))
    opti.subject_to(Q[:, 0] == 0)
    opti.subject_to(Q[:, -1] == 0)
    opti.subject_to(T >= 1e-3)
    decisions = ca.veccat(Q, Xi)
    for row in _limit_rows(spec, Q, Xi, margins or Margins()):
        # With h = 0 the loads are constants (the static ones), which Opti refuses as constraints.
        if ca.depends_on(ca.vec(row), decisions):
            opti.subject_to(ca.vec(row) <= 0)
        elif np.any(np.asarray(ca.evalf(row)) > 0):
            raise ValueError("the robot violates its limits even at rest (static loads below the tipover margin)")
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 3000})

    best: Trajectory | None = None
    for turn in _TURN_GUESSES:
        guess = _initial_guess(spec, goal, start_heading, n_intervals, turn)
        opti.set_initial(T, guess["T"])
        opti.set_initial(X, guess["pose"].T)
        opti.set_initial(Q, guess["twist"].T)
        opti.set_initial(Xi, guess["accel"].T)
        try:
            sol = opti.solve()
            value, status = sol.value, sol.stats()["return_status"]
        except RuntimeError:  # IPOPT gave up: keep its last iterate and status
            value, status = opti.debug.value, opti.debug.stats()["return_status"]
        T_opt = float(value(T))
        traj = Trajectory(
            time=T_opt,
            t=np.linspace(0.0, T_opt, n_nodes),
            pose=np.asarray(value(X)).T,
            twist=np.asarray(value(Q)).T,
            accel=np.asarray(value(Xi)).T,
            solver_status=str(status),
            method="collocation",
        )
        if best is None or (traj.success, -traj.time) > (best.success, -best.time):
            best = traj
    assert best is not None
    return best


# ------------------------------------------------------------------ cache
def default_cache_path() -> Path:
    """``configs/benchmark/reference_cache.json``: the committed cache (read-only for the benchmark)."""
    return config_dir() / "benchmark" / "reference_cache.json"


def user_cache_path() -> Path:
    """Where new reference times go: the user's cache folder (``KIWI_CACHE_DIR`` overrides it).

    The benchmark never writes into the package or the checkout: times for a
    robot or scenario the committed cache lacks are solved once and kept here.
    """
    import os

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
    resolution = {"n_intervals": int(n_intervals)} if method == "collocation" else {"ds": _DEFAULT_DS}
    return {"goal": goal, "heading": round(float(start_heading), 6), "method": method, **resolution}


def scenario_key(
    spec: RobotSpec,
    goal_world_xy: GoalXY,
    start_heading: float = 0.0,
    method: str = "collocation",
    n_intervals: int = _DEFAULT_INTERVALS,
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
    n_intervals: int = _DEFAULT_INTERVALS,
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


# ------------------------------------------------------------------ precompute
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
    n_intervals: int = _DEFAULT_INTERVALS,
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


def _print_table(rows: list[dict[str, Any]]) -> None:
    print(f"{'robot':<12} {'dir°':>5} {'dist':>5} {'colloc s':>9} {'line s':>8} {'ratio':>6}")
    for r in rows:
        print(
            f"{r['robot']:<12} {r['direction_deg']:5.0f} {r['distance']:5.1f} "
            f"{r['collocation']:9.4f} {r['straight_line']:8.4f} {r['ratio']:6.3f}"
        )
    print()
    print(f"{'robot':<12} {'moves':>5} {'mean ratio':>10} {'min':>6} {'max':>6} {'solve s/move':>12}")
    for name in dict.fromkeys(r["robot"] for r in rows):
        mine = [r for r in rows if r["robot"] == name]
        ratios = np.array([r["ratio"] for r in mine])
        solve = np.mean([r["solve_seconds"] for r in mine])
        print(f"{name:<12} {len(mine):5d} {ratios.mean():10.4f} {ratios.min():6.3f} {ratios.max():6.3f} {solve:12.3f}")


def main(argv: list[str] | None = None) -> int:
    """``kiwi optimal --robot NAME_OR_PATH ...``: precompute and print the table."""
    parser = argparse.ArgumentParser(prog="kiwi optimal", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--robot", action="append", help="preset name or YAML path (repeatable; default: kiwi, kiwi_tall)"
    )
    parser.add_argument("--n-intervals", type=int, default=_DEFAULT_INTERVALS, help="collocation intervals")
    parser.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="cache file to read and write (default: the committed one, then the user's for new times)",
    )
    args = parser.parse_args(argv)
    rows = precompute(args.robot or ["kiwi", "kiwi_tall"], default_scenarios(), args.n_intervals, args.cache)
    _print_table(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
