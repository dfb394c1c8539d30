"""The geometry of the limits: table directions and the boundaries of the feasible sets.

Every boundary comes from :func:`shields.velocity_reserve` and
:func:`shields.acceleration_reserve`: a ray from the origin in direction u
leaves the set at λ(u) u, resp. σ(q, u) u. Nothing here re-derives the model.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from kiwi_model.spec import RobotSpec
from shields.reserve import acceleration_reserve_detail, velocity_reserve


class AccelBoundary(NamedTuple):
    """Where rays from ξ = 0 leave {ξ : σ(q, ξ) >= 1}, with what binds there.

    Attributes:
        points: σ(q, u) u, shape (N, 3); all 0 where the state is infeasible.
        binding: binding code per point, (N,) (:data:`shields.base.BINDING_NAMES`).
        wheel: binding wheel per point, (N,).
        infeasible: the state at the twist is already infeasible.
    """

    points: np.ndarray
    binding: np.ndarray
    wheel: np.ndarray
    infeasible: bool


# ----------------------------------------------------------------- geometry
def planar_direction(angle: float) -> np.ndarray:
    """The unit twist/acceleration (cos, sin, 0) pointing at ``angle`` in the body frame."""
    return np.array([math.cos(angle), math.sin(angle), 0.0])


def wheel_angle(spec: RobotSpec, i: int) -> float:
    """Body-frame angle of the direction from the origin toward wheel i's contact point."""
    x, y = spec.positions[i]
    return math.atan2(y, x)


def _direction_notes(spec: RobotSpec, angle: float) -> list[str]:
    """Names of the wheels / drive directions a planar direction points along."""
    notes = []
    for i in range(spec.n_wheels):
        if abs(math.remainder(angle - wheel_angle(spec, i), 2 * math.pi)) < 1e-9:
            notes.append(f"toward wheel {i}")
        drive = math.atan2(spec.directions[i, 1], spec.directions[i, 0])
        if abs(math.remainder(angle - drive, 2 * math.pi)) < 1e-9:
            notes.append(f"along d{i}")
        elif abs(math.remainder(angle - drive - math.pi, 2 * math.pi)) < 1e-9:
            notes.append(f"against d{i}")
    return notes


def _between_wheels_angle(spec: RobotSpec) -> float:
    """Bisector of the directions toward wheels 0 and 1."""
    a0, a1 = wheel_angle(spec, 0), wheel_angle(spec, 1)
    return a0 + 0.5 * math.remainder(a1 - a0, 2 * math.pi)


def table_directions(spec: RobotSpec) -> dict[str, tuple[str, np.ndarray]]:
    """Key -> (label, unit planar direction) for the velocity and acceleration tables."""
    between = _between_wheels_angle(spec)
    dirs = {"+x": 0.0, "-x": math.pi, "+y": math.pi / 2, "-y": -math.pi / 2, "between": between}
    out: dict[str, tuple[str, np.ndarray]] = {}
    for key, ang in dirs.items():
        name = key if key != "between" else f"between wheels 0, 1 ({math.degrees(between):.0f}°)"
        notes = _direction_notes(spec, ang) if key != "between" else []
        out[key] = (name + (f" ({', '.join(notes)})" if notes else ""), planar_direction(ang))
    return out


# ---------------------------------------------------------------- boundaries
def velocity_boundary(spec: RobotSpec, directions: np.ndarray) -> np.ndarray:
    """Points λ(u) u where rays from rest leave {q : λ(q) >= 1}, shape (N, 3)."""
    u = np.asarray(directions, dtype=float)
    return np.asarray(velocity_reserve(spec, u))[..., None] * u


def accel_boundary(spec: RobotSpec, twist: np.ndarray, directions: np.ndarray) -> AccelBoundary:
    """Points σ(q, u) u where rays from ξ = 0 leave {ξ : σ(q, ξ) >= 1}.

    Returns:
        An :class:`AccelBoundary` (a named tuple: points (N, 3), binding code (N,),
        binding wheel (N,), state infeasible). Where the state at ``twist`` is
        already infeasible every point is 0.
    """
    u = np.asarray(directions, dtype=float)
    q = np.broadcast_to(np.asarray(twist, dtype=float), u.shape)
    sigma, binding, wheel, infeasible = acceleration_reserve_detail(spec, q, u)
    return AccelBoundary(sigma[..., None] * u, binding, wheel, bool(np.any(infeasible)))


def velocity_slice(spec: RobotSpec, omega: float, angles: np.ndarray, iterations: int = 64) -> np.ndarray:
    """Boundary of {(v_x, v_y) : λ(v_x, v_y, ω) >= 1} by ray bisection from (0, 0, ω), shape (N, 2).

    The slice is convex and (for |ω| below the pure-rotation top speed) holds
    (0, 0, ω), so each ray leaves it once; the returned points are on the
    feasible side, with λ = 1 to rounding. Empty (all zeros) if (0, 0, ω) is
    itself out of reach.
    """
    u = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    if float(velocity_reserve(spec, np.array([0.0, 0.0, omega]))) < 1.0:
        return np.zeros_like(u)

    def point(t: np.ndarray) -> np.ndarray:
        return np.column_stack([t[:, None] * u, np.full(len(u), omega)])

    # (0, 0, ω) is reachable, so turning uses at most Ω_max of any wheel and the slice lies
    # within twice the ω = 0 slice: that bounds the bracket, which is then halved.
    lo = np.zeros(len(u))
    hi = np.full(len(u), 2.0 * float(np.max(velocity_reserve(spec, np.column_stack([u, np.zeros(len(u))])))))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        ok = np.asarray(velocity_reserve(spec, point(mid))) >= 1.0
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return lo[:, None] * u


def sphere_directions(n_polar: int, n_azimuth: int, scale: np.ndarray) -> np.ndarray:
    """Directions on an ellipsoid with semi-axes ``scale``, shape (n_polar, n_azimuth, 3)."""
    th = np.linspace(0.0, math.pi, n_polar)[:, None]
    ph = np.linspace(0.0, 2 * math.pi, n_azimuth)[None, :]
    unit = np.stack(np.broadcast_arrays(np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)), axis=-1)
    return unit * scale


def circle_directions(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Angles and planar unit directions (α = 0) around a full turn, (n,), (n, 3)."""
    ang = np.linspace(0.0, 2 * math.pi, n)
    return ang, np.column_stack([np.cos(ang), np.sin(ang), np.zeros(n)])


def reach_along(spec: RobotSpec, q0: np.ndarray, u: np.ndarray, iterations: int = 60) -> float:
    """Largest t with λ(q0 + t u) >= 1 (q0 feasible), by bisection on :func:`velocity_reserve`."""
    lo, hi = 0.0, 1.0
    while float(velocity_reserve(spec, q0 + hi * u)) >= 1.0:
        lo, hi = hi, 2.0 * hi
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(velocity_reserve(spec, q0 + mid * u)) >= 1.0 else (lo, mid)
    return lo
