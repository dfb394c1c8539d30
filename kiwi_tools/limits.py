"""``kiwi limits``: what a robot can do, as a table and as phase-space pictures.

The table lists the top speed by direction (velocity reserve λ), the
acceleration limits by direction at rest and at a given twist (acceleration
reserve σ, with what binds and on which wheel), the front-/rear-wheel-driven
asymmetry, the tipover limits and the two constant-limit boxes. The figures
draw the feasible velocity set {q : λ(q) >= 1} and the feasible acceleration
set {ξ : σ(q, ξ) >= 1} against those boxes.

Every boundary here comes from :func:`shields.velocity_reserve` and
:func:`shields.acceleration_reserve` (or their constraint rows): a ray from
the origin in direction u leaves the set at λ(u) u, resp. σ(q, u) u. Nothing
in this module re-derives the model.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import ConfigError
from kiwi_model.spec import RobotSpec, load_robot
from shields import reserve as _reserve
from shields.base import BINDING_NAMES
from shields.constant import LimitBox, datasheet_box, safe_box
from shields.reserve import acceleration_reserve, acceleration_reserve_detail, constraint_values, velocity_reserve

__all__ = [
    "FIGURE_NAMES",
    "accel_boundary",
    "add_parser",
    "format_table",
    "limits_table",
    "run",
    "velocity_boundary",
    "velocity_slice",
    "write_figures",
]

#: the PNG files :func:`write_figures` writes, in order.
FIGURE_NAMES: tuple[str, ...] = ("velocity_space.png", "accel_space.png", "accel_slices.png", "polar.png")

_FAMILIES: tuple[str, ...] = ("slip", "tipover", "torque")
_TIE = 1e-9  # relative: constraints this close to the minimum bind together (symmetry)
_MESH = (181, 241)  # polar x azimuth directions of the 3-D surfaces; finer shows edges sharper, slower
_SLICE_FRACTIONS = (0.0, 1 / 6, 1 / 3, 1 / 2, 2 / 3, 5 / 6)  # ω / (pure-rotation top speed) of the slices


# ----------------------------------------------------------------- geometry
def _planar(angle: float) -> np.ndarray:
    """The unit twist/acceleration (cos, sin, 0) pointing at ``angle`` in the body frame."""
    return np.array([math.cos(angle), math.sin(angle), 0.0])


def _wheel_angle(spec: RobotSpec, i: int) -> float:
    """Body-frame angle of the direction from the origin toward wheel i's contact point."""
    x, y = spec.positions[i]
    return math.atan2(y, x)


def _direction_notes(spec: RobotSpec, angle: float) -> list[str]:
    """Names of the wheels / drive directions a planar direction points along."""
    notes = []
    for i in range(spec.n_wheels):
        if abs(math.remainder(angle - _wheel_angle(spec, i), 2 * math.pi)) < 1e-9:
            notes.append(f"toward wheel {i}")
        drive = math.atan2(spec.directions[i, 1], spec.directions[i, 0])
        if abs(math.remainder(angle - drive, 2 * math.pi)) < 1e-9:
            notes.append(f"along d{i}")
        elif abs(math.remainder(angle - drive - math.pi, 2 * math.pi)) < 1e-9:
            notes.append(f"against d{i}")
    return notes


def _between_wheels_angle(spec: RobotSpec) -> float:
    """Bisector of the directions toward wheels 0 and 1."""
    a0, a1 = _wheel_angle(spec, 0), _wheel_angle(spec, 1)
    return a0 + 0.5 * math.remainder(a1 - a0, 2 * math.pi)


def _table_directions(spec: RobotSpec) -> dict[str, tuple[str, np.ndarray]]:
    """Key -> (label, unit planar direction) for the velocity and acceleration tables."""
    between = _between_wheels_angle(spec)
    dirs = {"+x": 0.0, "-x": math.pi, "+y": math.pi / 2, "-y": -math.pi / 2, "between": between}
    out: dict[str, tuple[str, np.ndarray]] = {}
    for key, ang in dirs.items():
        name = key if key != "between" else f"between wheels 0, 1 ({math.degrees(between):.0f}°)"
        notes = _direction_notes(spec, ang) if key != "between" else []
        out[key] = (name + (f" ({', '.join(notes)})" if notes else ""), _planar(ang))
    return out


# ---------------------------------------------------------------- boundaries
def velocity_boundary(spec: RobotSpec, directions: np.ndarray) -> np.ndarray:
    """Points λ(u) u where rays from rest leave {q : λ(q) >= 1}, shape (N, 3)."""
    u = np.asarray(directions, dtype=float)
    return np.asarray(velocity_reserve(spec, u))[..., None] * u


def accel_boundary(
    spec: RobotSpec, twist: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Points σ(q, u) u where rays from ξ = 0 leave {ξ : σ(q, ξ) >= 1}.

    Returns:
        (points (N, 3), binding code (N,), binding wheel (N,), state infeasible).
        Where the state at ``twist`` is already infeasible every point is 0.
    """
    u = np.asarray(directions, dtype=float)
    q = np.broadcast_to(np.asarray(twist, dtype=float), u.shape)
    sigma, binding, wheel, infeasible = acceleration_reserve_detail(spec, q, u)
    return sigma[..., None] * u, binding, wheel, bool(np.any(infeasible))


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


def _sphere(n_polar: int, n_azimuth: int, scale: np.ndarray) -> np.ndarray:
    """Directions on an ellipsoid with semi-axes ``scale``, shape (n_polar, n_azimuth, 3)."""
    th = np.linspace(0.0, math.pi, n_polar)[:, None]
    ph = np.linspace(0.0, 2 * math.pi, n_azimuth)[None, :]
    unit = np.stack(np.broadcast_arrays(np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)), axis=-1)
    return unit * scale


def _circle(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Angles and planar unit directions (α = 0) around a full turn, (n,), (n, 3)."""
    ang = np.linspace(0.0, 2 * math.pi, n)
    return ang, np.column_stack([np.cos(ang), np.sin(ang), np.zeros(n)])


# --------------------------------------------------------------------- table
def _row_labels(spec: RobotSpec) -> tuple[np.ndarray, np.ndarray]:
    """(kind name, wheel) of each row of :func:`shields.reserve.constraint_values`, each (5n,).

    Read from the shield (it owns the row layout), so the labels follow it.
    """
    kinds, wheels = _reserve.constraint_labels(spec)
    return np.array(kinds), np.asarray(wheels)


def _row_scales(spec: RobotSpec, q: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """For each constraint row, the scale on ξ at which it becomes tight (+inf if never), (..., 5n)."""
    return _reserve.tight_scales(*constraint_values(spec, q, xi))


def _binds_text(kinds: list[str], wheels: list[list[int]]) -> str:
    parts = [f"{k} {','.join(f'w{i}' for i in w)}" if w else k for k, w in zip(kinds, wheels, strict=True)]
    return " & ".join(parts)


def _accel_row(spec: RobotSpec, q: np.ndarray, xi: np.ndarray, label: str, unit: str) -> dict[str, Any]:
    """σ(q, ξ) with what binds (ties included) and the limit of each constraint family alone."""
    sigma, code, wheel, infeasible = (np.asarray(x).item() for x in acceleration_reserve_detail(spec, q, xi))
    r = _row_scales(spec, q, xi)
    kinds, wheels = _row_labels(spec)
    row: dict[str, Any] = {"label": label, "vector": tuple(float(v) for v in xi), "value": float(sigma), "unit": unit}
    row.update({fam: float(np.min(r[kinds == fam])) for fam in _FAMILIES})
    row["infeasible"] = bool(infeasible)
    row["binding"] = BINDING_NAMES[int(code)]
    if infeasible or not math.isfinite(sigma):
        row["wheels"] = [int(wheel)] if wheel >= 0 else []
        row["binds"] = ("state infeasible: " if infeasible else "") + _binds_text([row["binding"]], [row["wheels"]])
        return row
    tight = r <= sigma * (1.0 + _TIE) + 1e-12
    order = [row["binding"]] + [k for k in _FAMILIES if k != row["binding"] and np.any(tight & (kinds == k))]
    tied = [sorted({int(w) for w in wheels[tight & (kinds == k)]}) for k in order]
    row["wheels"] = tied[0]
    row["binds"] = _binds_text(order, tied)
    return row


def _accel_rows(spec: RobotSpec, q: np.ndarray) -> dict[str, dict[str, Any]]:
    rows = {key: _accel_row(spec, q, u, label, "m/s²") for key, (label, u) in _table_directions(spec).items()}
    for key, sign in (("+alpha", 1.0), ("-alpha", -1.0)):
        rows[key] = _accel_row(spec, q, np.array([0.0, 0.0, sign]), f"{key[0]}α (yaw)", "rad/s²")
    return rows


def _speed_row(spec: RobotSpec, u: np.ndarray, label: str, unit: str) -> dict[str, Any]:
    lam = float(velocity_reserve(spec, u))
    w = np.abs(mechanics.wheel_speeds(spec, lam * u))
    at_max = [int(i) for i in np.flatnonzero(w >= spec.motor.max_speed * (1.0 - _TIE))]
    return {"label": label, "vector": tuple(float(v) for v in u), "value": lam, "unit": unit, "wheels": at_max}


def _box_dict(box: LimitBox) -> dict[str, tuple[float, float, float]]:
    return {"max_velocity": box.max_velocity, "max_accel": box.max_accel, "max_decel": box.max_decel}


def limits_table(spec: RobotSpec, twist: np.ndarray | None = None) -> dict[str, Any]:
    """Every number ``kiwi limits`` prints, for reuse and testing.

    Args:
        spec: the robot.
        twist: optional twist (v_x, v_y, ω) [m/s, m/s, rad/s] for a second set
            of acceleration limits.

    Returns:
        A dict with ``top_speed`` and ``accel_rest`` (and ``accel_twist`` when a
        twist is given), each mapping a direction key (``+x``, ``-x``, ``+y``,
        ``-y``, ``between``, and ``rotation`` resp. ``+alpha``/``-alpha``) to a
        row with ``label``, ``vector``, ``value``, ``unit`` and ``wheels`` (the
        acceleration rows add ``binding``, ``binds`` and the limit of each
        constraint family alone: ``slip``, ``tipover``, ``torque``);
        ``front_rear`` (rows ``toward`` / ``away`` from wheel 0 at rest and
        their ``ratio``); ``tipover`` (``toward`` / ``away``, tipover rows alone);
        ``boxes`` (``constant-safe``, ``constant-datasheet``).
    """
    rest = np.zeros(3)
    speeds = {key: _speed_row(spec, u, label, "m/s") for key, (label, u) in _table_directions(spec).items()}
    speeds["rotation"] = _speed_row(spec, np.array([0.0, 0.0, 1.0]), "pure rotation ω", "rad/s")
    toward = _planar(_wheel_angle(spec, 0))
    front_rear = {
        "toward": _accel_row(spec, rest, toward, "toward wheel 0", "m/s²"),
        "away": _accel_row(spec, rest, -toward, "away from wheel 0", "m/s²"),
    }
    front_rear["ratio"] = front_rear["toward"]["value"] / front_rear["away"]["value"]
    table: dict[str, Any] = {
        "robot": spec.name or "robot",
        "twist": None if twist is None else tuple(float(v) for v in twist),
        "top_speed": speeds,
        "accel_rest": _accel_rows(spec, rest),
        "accel_twist": None if twist is None else _accel_rows(spec, np.asarray(twist, dtype=float)),
        "front_rear": front_rear,
        "tipover": {"toward": front_rear["toward"]["tipover"], "away": front_rear["away"]["tipover"]},
        "boxes": {"constant-safe": _box_dict(safe_box(spec)), "constant-datasheet": _box_dict(datasheet_box(spec))},
    }
    return table


def _fmt(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:.4f}"


def _aligned(header: list[str], rows: list[list[str]], right: set[int]) -> list[str]:
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    out = []
    for r in [header, *rows]:
        cells = [c.rjust(w) if k in right else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths, strict=True))]
        out.append("  " + "  ".join(cells).rstrip())
    return out


def _accel_block(rows: dict[str, dict[str, Any]]) -> list[str]:
    header = ["direction", "limit", "unit", "binds", "slip", "tipover", "torque"]
    body = [
        [r["label"], _fmt(r["value"]), r["unit"], r["binds"], _fmt(r["slip"]), _fmt(r["tipover"]), _fmt(r["torque"])]
        for r in rows.values()
    ]
    return _aligned(header, body, right={1, 4, 5, 6})


def format_table(table: dict[str, Any]) -> str:
    """The plain-text table ``kiwi limits`` prints."""
    lines = [f"kiwi limits: {table['robot']}", "", "Top speed (velocity reserve λ; wheels at Ω_max):"]
    body = [
        [r["label"], _fmt(r["value"]), r["unit"], ",".join(f"w{w}" for w in r["wheels"])]
        for r in table["top_speed"].values()
    ]
    lines += _aligned(["direction", "top speed", "unit", "saturated"], body, right={1})
    lines += ["", "Acceleration limits at rest (acceleration reserve σ; the last three: each constraint alone):"]
    lines += _accel_block(table["accel_rest"])
    if table["accel_twist"] is not None:
        vx, vy, w = table["twist"]
        lines += ["", f"Acceleration limits at twist (vx, vy, ω) = ({vx:g} m/s, {vy:g} m/s, {w:g} rad/s):"]
        lines += _accel_block(table["accel_twist"])
    fr = table["front_rear"]
    lines += ["", "Front-/rear-wheel-driven at rest (σ toward vs away from wheel 0):"]
    body = [[r["label"], _fmt(r["value"]), r["unit"], r["binds"]] for r in (fr["toward"], fr["away"])]
    body.append(["ratio toward / away", f"{fr['ratio']:.3f}", "", ""])
    lines += _aligned(["direction", "limit", "unit", "binds"], body, right={1})
    tip = table["tipover"]
    lines += ["", "Tipover limits at rest (a wheel lifts; tipover constraint alone):"]
    body = [["toward wheel 0", _fmt(tip["toward"]), "m/s²"], ["away from wheel 0", _fmt(tip["away"]), "m/s²"]]
    lines += _aligned(["direction", "limit", "unit"], body, right={1})
    lines += ["", "Constant-limit boxes (per axis x, y, θ; SI units):"]
    body = [
        [name, *(" ".join(f"{v:.4f}" for v in box[k]) for k in ("max_velocity", "max_accel", "max_decel"))]
        for name, box in table["boxes"].items()
    ]
    lines += _aligned(["preset", "max_velocity", "max_accel", "max_decel"], body, right=set())
    return "\n".join(lines)


# ------------------------------------------------------------------- figures
# Distinct colours per wheel within a family: blues/purple slip, reds tipover, greens torque.
_FAMILY_COLORS = {
    "slip": ("#1f77b4", "#17becf", "#9467bd", "#9ecae1", "#6baed6", "#2171b5"),
    "tipover": ("#d62728", "#ff7f0e", "#8c2d04", "#fdae6b", "#fb6a4a", "#a50f15"),
    "torque": ("#2ca02c", "#bcbd22", "#00441b", "#a1d99b", "#74c476", "#238b45"),
}
_BOX_STYLE = {
    "constant-safe": {"color": "black", "linestyle": "-", "linewidth": 1.4},
    "constant-datasheet": {"color": "#e7298a", "linestyle": "--", "linewidth": 1.6},
}
_EQUAL_LOAD_STYLE = {"color": "dimgray", "linestyle": ":", "linewidth": 1.8}


def _binding_color(kind: str, wheel: int) -> tuple[float, float, float, float]:
    from matplotlib.colors import to_rgba

    colors = _FAMILY_COLORS.get(kind, ("gray",))
    return to_rgba(colors[wheel % len(colors)])


def _boxes(spec: RobotSpec) -> dict[str, LimitBox]:
    return {"constant-safe": safe_box(spec), "constant-datasheet": datasheet_box(spec)}


def _box_accel_extent(box: LimitBox, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) per axis of the accelerations a box allows at twist q (speeding up vs slowing down)."""
    acc, dec = np.asarray(box.max_accel), np.asarray(box.max_decel)
    # Nav2: the accel limit applies while |v| grows, the decel limit while it shrinks (rest: accel both ways).
    upper = np.where(q < 0, dec, acc)
    lower = -np.where(q > 0, dec, acc)
    return lower, upper


def _draw_cuboid(ax: Any, lo: np.ndarray, hi: np.ndarray, label: str, style: dict[str, Any]) -> None:
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    first = True
    for a in range(8):
        for b in range(a + 1, 8):
            if np.count_nonzero(corners[a] != corners[b]) == 1:
                seg = corners[[a, b]]
                ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], label=label if first else None, **style)
                first = False


def _draw_rect(ax: Any, lo: np.ndarray, hi: np.ndarray, label: str, style: dict[str, Any]) -> None:
    xs = [lo[0], hi[0], hi[0], lo[0], lo[0]]
    ys = [lo[1], lo[1], hi[1], hi[1], lo[1]]
    ax.plot(xs, ys, label=label, **style)


def _draw_surface(ax: Any, points: np.ndarray, colors: np.ndarray, alpha: float = 0.75) -> None:
    """A closed radial mesh (n_polar, n_azimuth, 3) as shaded quads; ``colors`` (n_polar − 1, n_azimuth − 1, 4)."""
    from matplotlib.colors import LightSource
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    quads = np.stack([points[:-1, :-1], points[:-1, 1:], points[1:, 1:], points[1:, :-1]], axis=2)
    face = colors.reshape(-1, 4).copy()
    face[:, 3] = alpha
    # No edges and no antialiasing: edges darken a dense mesh, antialiasing leaves seams between quads.
    light = LightSource(azdeg=300, altdeg=65)
    poly = Poly3DCollection(
        quads.reshape(-1, 4, 3), facecolors=face, linewidths=0, antialiased=False, shade=True, lightsource=light
    )
    ax.add_collection3d(poly)


def _set_limits_3d(ax: Any, points: np.ndarray) -> None:
    """Axis limits that hold every point (a 3-D collection does not autoscale)."""
    pts = points.reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * (hi - lo)
    ax.set(xlim=(lo[0] - pad[0], hi[0] + pad[0]), ylim=(lo[1] - pad[1], hi[1] + pad[1]))
    ax.set_zlim(lo[2] - pad[2], hi[2] + pad[2])


def _quad_centres(dirs: np.ndarray) -> np.ndarray:
    """Mean direction of each mesh quad, (n_polar − 1, n_azimuth − 1, 3)."""
    return 0.25 * (dirs[:-1, :-1] + dirs[1:, :-1] + dirs[1:, 1:] + dirs[:-1, 1:])


def _legend_patches(items: dict[str, Any]) -> list[Any]:
    from matplotlib.patches import Patch

    return [Patch(facecolor=c, label=k) for k, c in items.items()]


def _wheel_color(i: int) -> tuple[float, float, float, float]:
    import matplotlib

    # Set2 without its pink, which would read as the datasheet box.
    return matplotlib.colormaps["Set2"]((0, 1, 2, 4, 5, 6, 7)[i % 7])


def _velocity_surface(spec: RobotSpec) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The λ boundary on a direction mesh, each quad coloured by the wheel that reaches Ω_max."""
    scale = np.asarray(velocity_reserve(spec, np.eye(3)), dtype=float)
    dirs = _sphere(_MESH[0], _MESH[1], scale)
    pts = velocity_boundary(spec, dirs.reshape(-1, 3)).reshape(dirs.shape)
    centres = velocity_boundary(spec, _quad_centres(dirs).reshape(-1, 3))
    top = np.argmax(np.abs(mechanics.wheel_speeds(spec, centres)), axis=-1)
    palette = {f"w{i} at ±Ω_max": _wheel_color(i) for i in range(spec.n_wheels)}
    colors = np.array([_wheel_color(int(i)) for i in top]).reshape(dirs.shape[0] - 1, dirs.shape[1] - 1, 4)
    return pts, colors, palette


def _plot_velocity_space(spec: RobotSpec, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(16, 8.2))
    grid = fig.add_gridspec(2, 5, width_ratios=[1.25, 1.25, 1, 1, 1])
    # computed_zorder off: the slice rings stay visible through the translucent surface.
    ax3 = fig.add_subplot(grid[:, :2], projection="3d", computed_zorder=False)
    ax3.view_init(elev=14, azim=-58)
    pts, colors, palette = _velocity_surface(spec)
    _draw_surface(ax3, pts, colors)
    boxes = _boxes(spec)
    extent = [pts.reshape(-1, 3)]
    for name, box in boxes.items():
        v = np.asarray(box.max_velocity)
        _draw_cuboid(ax3, -v, v, name, _BOX_STYLE[name])
        extent.append(np.vstack([-v, v]))
    _set_limits_3d(ax3, np.vstack(extent))
    w_top = float(velocity_reserve(spec, np.array([0.0, 0.0, 1.0])))
    angles = np.linspace(0.0, 2 * math.pi, 721)
    rings = {frac: velocity_slice(spec, frac * w_top, angles) for frac in _SLICE_FRACTIONS}
    for frac, ring in rings.items():
        ax3.plot(ring[:, 0], ring[:, 1], np.full(len(ring), frac * w_top), color="indigo", lw=1.2, zorder=5)
    ax3.plot([], [], color="indigo", lw=1.2, label="slices drawn on the right")
    ax3.set(xlabel="v_x [m/s]", ylabel="v_y [m/s]", zlabel="ω [rad/s]")
    ax3.set_title("feasible twists {q : λ(q) ≥ 1}, coloured by the wheel at its speed limit")
    handles = _legend_patches(palette) + ax3.get_legend_handles_labels()[0]
    ax3.legend(handles=handles, loc="upper left", fontsize=8)
    v_reach = float(np.max(np.abs(pts[..., :2])))
    for k, (frac, ring) in enumerate(rings.items()):
        ax = fig.add_subplot(grid[k // 3, 2 + k % 3])
        omega = frac * w_top
        ax.fill(ring[:, 0], ring[:, 1], color="mediumpurple", alpha=0.3, lw=0)
        ax.plot(ring[:, 0], ring[:, 1], color="indigo", lw=1.5, label="reserve (λ = 1)")
        for name, box in boxes.items():
            v = np.asarray(box.max_velocity)
            if omega <= v[2]:
                _draw_rect(ax, -v[:2], v[:2], name, _BOX_STYLE[name])
        ax.set_title(f"ω = {omega:.2f} rad/s ({frac:.2f} of top)", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-1.1 * v_reach, 1.1 * v_reach)
        ax.set_ylim(-1.1 * v_reach, 1.1 * v_reach)
        ax.grid(alpha=0.3)
        ax.set_xlabel("v_x [m/s]", fontsize=9)
        ax.set_ylabel("v_y [m/s]", fontsize=9)
        if k == 0:
            ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"{spec.name}: velocity space (a box is drawn on a slice only while ω is inside it)")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _accel_scale(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Per-axis reach of the acceleration set at q (mesh scaling only)."""
    dirs = np.vstack([np.eye(3), -np.eye(3)])
    sig = np.asarray(acceleration_reserve(spec, np.broadcast_to(q, dirs.shape), dirs), dtype=float)
    sig = np.where(np.isfinite(sig) & (sig > 0), sig, 1.0)
    return np.maximum(sig[:3], sig[3:])


def _binding_labels(spec: RobotSpec, code: np.ndarray, wheel: np.ndarray) -> tuple[list[str], dict[str, Any]]:
    """A label per point ("slip w1") and the colour of each label present."""
    labels = [f"{BINDING_NAMES[int(c)]} w{int(w)}" for c, w in zip(code.ravel(), wheel.ravel(), strict=True)]
    palette = {}
    for c, w in sorted({(int(c), int(w)) for c, w in zip(code.ravel(), wheel.ravel(), strict=True)}):
        palette[f"{BINDING_NAMES[c]} w{w}"] = _binding_color(BINDING_NAMES[c], w)
    return labels, palette


def _twist_text(q: np.ndarray) -> str:
    return f"q = ({q[0]:.2f} m/s, {q[1]:.2f} m/s, {q[2]:.2f} rad/s)"


def _infeasible_text(code: np.ndarray, wheel: np.ndarray) -> str:
    what = f"{BINDING_NAMES[int(code.flat[0])]} w{int(wheel.flat[0])}"
    return f"state infeasible at this twist ({what} already violated):\nno acceleration is safe; the shield brakes"


def _draw_accel_slice(ax: Any, spec: RobotSpec, q: np.ndarray) -> None:
    """The α = 0 slice at q coloured by what binds, with equal-load shape, boxes and front/rear arrows."""
    from matplotlib.collections import LineCollection

    dirs = _circle(1441)[1]
    pts, code, wheel, infeasible = accel_boundary(spec, q, dirs)
    if infeasible:
        ax.text(0.5, 0.5, _infeasible_text(code, wheel), transform=ax.transAxes, ha="center")
        return
    labels, palette = _binding_labels(spec, code, wheel)
    segs = np.stack([pts[:-1, :2], pts[1:, :2]], axis=1)
    lc = LineCollection(list(segs), colors=[palette[lab] for lab in labels[:-1]], linewidths=4)
    ax.add_collection(lc)
    ax.fill(pts[:, 0], pts[:, 1], color="lightsteelblue", alpha=0.25, lw=0)
    flat = dataclasses.replace(spec, cog_height=0.0)
    eq = accel_boundary(flat, q, dirs)[0]
    ax.plot(eq[:, 0], eq[:, 1], label="equal loads (same robot, h = 0)", **_EQUAL_LOAD_STYLE)
    for name, box in _boxes(spec).items():
        lo, hi = _box_accel_extent(box, q)
        _draw_rect(ax, lo[:2], hi[:2], name, _BOX_STYLE[name])
    reach = float(np.max(np.abs(np.vstack([pts[:, :2], eq[:, :2]]))))
    _annotate_wheels(ax, spec, reach)
    _annotate_front_rear(ax, spec, q)
    handles = _legend_patches(palette) + ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, fontsize=8, loc="upper right", title="boundary: what binds", title_fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(-1.3 * reach, 1.3 * reach)
    ax.set_ylim(-1.3 * reach, 1.3 * reach)
    ax.grid(alpha=0.3)
    ax.set(xlabel="v̇_x [m/s²]", ylabel="v̇_y [m/s²]")


def _annotate_wheels(ax: Any, spec: RobotSpec, reach: float) -> None:
    for i in range(spec.n_wheels):
        a = _wheel_angle(spec, i)
        end = 1.08 * reach * np.array([math.cos(a), math.sin(a)])
        ax.plot([0, end[0]], [0, end[1]], color="gray", lw=0.6, ls=(0, (1, 3)))
        ax.text(*(1.1 * end), f"wheel {i}", fontsize=8, color="dimgray", ha="center", va="center")


def _annotate_front_rear(ax: Any, spec: RobotSpec, q: np.ndarray) -> None:
    """Arrows toward and away from wheel 0, labelled with σ along them (the paper's rear/front-driven cases)."""
    a = _wheel_angle(spec, 0)
    u = np.array([math.cos(a), math.sin(a), 0.0])
    texts = ((1.0, "toward wheel 0\n(wheels behind drive)"), (-1.0, "away from wheel 0\n(wheels in front drive)"))
    arrow = {"arrowstyle": "->", "color": "black", "lw": 1.5}
    for sign, text in texts:
        s = float(acceleration_reserve(spec, q, sign * u))
        tip = s * sign * u[:2]
        ax.annotate("", xy=tip, xytext=(0, 0), arrowprops=arrow, annotation_clip=False)
        # One label above the arrow, the other below, so short arrows do not stack them.
        ax.annotate(
            f"{text}\n{s:.2f} m/s²",
            xy=0.5 * tip,
            xytext=(0, 8 if sign > 0 else -8),
            textcoords="offset points",
            fontsize=8,
            ha="center",
            va="bottom" if sign > 0 else "top",
            bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none", "pad": 1},
        )


def _plot_accel_space(spec: RobotSpec, q: np.ndarray, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(16, 7.8))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d", computed_zorder=False)
    dirs = _sphere(_MESH[0], _MESH[1], _accel_scale(spec, q))
    pts = accel_boundary(spec, q, dirs.reshape(-1, 3))[0].reshape(dirs.shape)
    _, code, wheel, infeasible = accel_boundary(spec, q, _quad_centres(dirs).reshape(-1, 3))
    if infeasible:
        ax3.text2D(0.5, 0.5, _infeasible_text(code, wheel), transform=ax3.transAxes, ha="center")
    else:
        labels, palette = _binding_labels(spec, code, wheel)
        colors = np.array([palette[lab] for lab in labels]).reshape(dirs.shape[0] - 1, dirs.shape[1] - 1, 4)
        _draw_surface(ax3, pts, colors)
        ring = accel_boundary(spec, q, _circle(721)[1])[0]
        ax3.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="#ffd92f", lw=2, zorder=5, label="slice α = 0 (right)")
        extent = [pts.reshape(-1, 3)]
        for name, box in _boxes(spec).items():
            lo, hi = _box_accel_extent(box, q)
            _draw_cuboid(ax3, lo, hi, name, _BOX_STYLE[name])
            extent.append(np.vstack([lo, hi]))
        _set_limits_3d(ax3, np.vstack(extent))
        handles = _legend_patches(palette) + ax3.get_legend_handles_labels()[0]
        ax3.legend(handles=handles, loc="upper left", fontsize=8)
    ax3.set(xlabel="v̇_x [m/s²]", ylabel="v̇_y [m/s²]", zlabel="α [rad/s²]")
    ax3.set_title("feasible accelerations {ξ : σ(q, ξ) ≥ 1}, coloured by what binds")
    ax = fig.add_subplot(1, 2, 2)
    _draw_accel_slice(ax, spec, q)
    ax.set_title("slice at α = 0")
    fig.suptitle(f"{spec.name}: acceleration space at {_twist_text(q)}")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _reach_along(spec: RobotSpec, q0: np.ndarray, u: np.ndarray, iterations: int = 60) -> float:
    """Largest t with λ(q0 + t u) >= 1 (q0 feasible), by bisection on :func:`velocity_reserve`."""
    lo, hi = 0.0, 1.0
    while float(velocity_reserve(spec, q0 + hi * u)) >= 1.0:
        lo, hi = hi, 2.0 * hi
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(velocity_reserve(spec, q0 + mid * u)) >= 1.0 else (lo, mid)
    return lo


def _slice_twists(spec: RobotSpec, twist: np.ndarray | None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Twists for the two panels: straight ahead (+x) at growing speed, and turning at a fixed speed."""
    v_top = float(velocity_reserve(spec, np.array([1.0, 0.0, 0.0])))
    straight = [np.array([f * v_top, 0.0, 0.0]) for f in (0.0, 0.3, 0.6, 0.8, 0.95)]
    if twist is not None and np.any(twist != 0):
        straight.append(np.asarray(twist, dtype=float))
    v = 0.4 * v_top
    w_max = _reach_along(spec, np.array([v, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    turning = [np.array([v, 0.0, f * w_max]) for f in (0.0, 0.25, 0.5, 0.75, 0.95)]
    return straight, turning


def _plot_accel_slices(spec: RobotSpec, twist: np.ndarray | None, path: Path) -> Path:
    import matplotlib.pyplot as plt

    straight, turning = _slice_twists(spec, twist)
    v_turn = float(turning[0][0])
    dirs = _circle(721)[1]
    fig, axes = plt.subplots(1, 2, figsize=(15, 8.6))
    reach = 0.0
    for ax, twists, title in (
        (axes[0], straight, "driving straight along +x, faster and faster"),
        (axes[1], turning, f"driving along +x at {v_turn:.2f} m/s, turning faster and faster"),
    ):
        cmap = plt.get_cmap("viridis")
        for k, q in enumerate(twists):
            pts, _, _, infeasible = accel_boundary(spec, q, dirs)
            lam = float(velocity_reserve(spec, q))
            user = twist is not None and k == len(twists) - 1 and twists is straight and len(straight) > 5
            style = {"color": "black", "ls": "--"} if user else {"color": cmap(k / max(len(twists) - 1, 1))}
            label = f"{_twist_text(q)}, {100 / lam if math.isfinite(lam) else 0:.0f}% of the wheel-speed budget"
            if user:
                label = "--twist: " + label
            if infeasible:
                label += " (infeasible: no safe acceleration)"
            ax.plot(pts[:, 0], pts[:, 1], lw=2, label=label, **style)
            reach = max(reach, float(np.max(np.abs(pts[:, :2]))))
        ax.plot(0, 0, "k+", ms=10)
        ax.set_title(title, fontsize=11)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=1)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlim(-1.2 * reach, 1.2 * reach)
        ax.set_ylim(-1.2 * reach, 1.2 * reach)
        ax.grid(alpha=0.3)
        ax.set(xlabel="v̇_x [m/s²]", ylabel="v̇_y [m/s²]")
        _annotate_wheels(ax, spec, reach)
    fig.suptitle(f"{spec.name}: feasible accelerations (slice α = 0) at several twists")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _box_radius(half: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Distance from the centre to a rectangle's edge in each direction."""
    c, s = np.abs(np.cos(ang)), np.abs(np.sin(ang))
    with np.errstate(divide="ignore"):
        return np.minimum(np.where(c > 0, half[0] / c, np.inf), np.where(s > 0, half[1] / s, np.inf))


def _plot_polar(spec: RobotSpec, twist: np.ndarray | None, path: Path) -> Path:
    import matplotlib.pyplot as plt

    ang, dirs = _circle(721)
    fig, axes = plt.subplots(1, 2, figsize=(14, 8.4), subplot_kw={"projection": "polar"})
    boxes = _boxes(spec)
    speed = np.asarray(velocity_reserve(spec, dirs))
    axes[0].plot(ang, speed, color="indigo", lw=2.2, label="reserve: top speed λ(u) (ω = 0)")
    axes[0].fill(ang, speed, color="mediumpurple", alpha=0.2)
    rest = np.zeros(3)
    acc = np.asarray(acceleration_reserve(spec, np.broadcast_to(rest, dirs.shape), dirs))
    flat = dataclasses.replace(spec, cog_height=0.0)
    acc_flat = np.asarray(acceleration_reserve(flat, np.broadcast_to(rest, dirs.shape), dirs))
    axes[1].plot(ang, acc, color="tab:blue", lw=2.2, label="reserve at rest: σ(0, u)")
    axes[1].fill(ang, acc, color="lightsteelblue", alpha=0.3)
    axes[1].plot(ang, acc_flat, label="equal loads (h = 0) at rest", **_EQUAL_LOAD_STYLE)
    if twist is not None and np.any(twist != 0):
        acc_q = np.asarray(acceleration_reserve(spec, np.broadcast_to(twist, dirs.shape), dirs))
        axes[1].plot(ang, acc_q, color="tab:purple", lw=1.6, label=f"reserve at {_twist_text(twist)}")
    for name, box in boxes.items():
        axes[0].plot(ang, _box_radius(np.asarray(box.max_velocity[:2]), ang), label=name, **_BOX_STYLE[name])
        axes[1].plot(ang, _box_radius(np.asarray(box.max_accel[:2]), ang), label=name, **_BOX_STYLE[name])
    for ax, unit, title in (
        (axes[0], "m/s", "top speed by direction"),
        (axes[1], "m/s²", "top acceleration by direction (α = 0)"),
    ):
        top = ax.get_ylim()[1]
        for i in range(spec.n_wheels):
            a = _wheel_angle(spec, i)
            ax.plot([a, a], [0, top], color="gray", lw=0.6, ls=(0, (1, 3)))
            ax.text(a, 0.92 * top, f"wheel {i}", fontsize=9, color="dimgray", ha="center", va="center")
        ax.set_title(f"{title} [{unit}]\n(angle: direction in the body frame, 0° = +x)", fontsize=11)
        ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.06))
    fig.suptitle(f"{spec.name}: reserve vs constant-limit boxes")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def write_figures(spec: RobotSpec, out_dir: str | Path, twist: np.ndarray | None = None) -> list[Path]:
    """Write the phase-space PNGs (:data:`FIGURE_NAMES`) to ``out_dir``.

    Args:
        spec: the robot.
        out_dir: folder, created if missing.
        twist: the twist for the acceleration-space figure (default: rest).

    Returns:
        The paths written, in :data:`FIGURE_NAMES` order.
    """
    import matplotlib

    matplotlib.use("Agg")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    q = np.zeros(3) if twist is None else np.asarray(twist, dtype=float)
    t = None if twist is None else q
    names = dict(zip(("velocity", "accel", "slices", "polar"), FIGURE_NAMES, strict=True))
    return [
        _plot_velocity_space(spec, out / names["velocity"]),
        _plot_accel_space(spec, q, out / names["accel"]),
        _plot_accel_slices(spec, t, out / names["slices"]),
        _plot_polar(spec, t, out / names["polar"]),
    ]


# ----------------------------------------------------------------------- CLI
def _check_twist(spec: RobotSpec, twist: list[float] | None) -> np.ndarray | None:
    if twist is None:
        return None
    q = np.asarray(twist, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ConfigError("--twist", "", f"expected three finite numbers VX VY W, got {twist}")
    lam = float(velocity_reserve(spec, q))
    if lam < 1.0:
        raise ConfigError(
            "--twist",
            "",
            f"{_twist_text(q)} is beyond the wheel speed limit (λ = {lam:.3f} < 1); "
            f"the fastest twist in that direction is {np.round(lam * q, 3).tolist()}",
        )
    return q


def run(args: argparse.Namespace) -> int:
    """Print the table and (unless ``--no-plots``) write the figures."""
    spec = load_robot(args.robot)
    twist = _check_twist(spec, args.twist)
    print(format_table(limits_table(spec, twist)))
    if not args.no_plots:
        out = Path(args.out) if args.out else Path("out") / "limits" / (spec.name or "robot")
        paths = write_figures(spec, out, twist)
        print("\nFigures:")
        for p in paths:
            print(f"  {p}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``kiwi limits``."""
    p = subparsers.add_parser(
        "limits",
        help="print a robot's speed/acceleration limits and draw its velocity and acceleration spaces",
        description="Top speeds (λ), acceleration limits (σ) with what binds, tipover limits and the "
        "constant-limit boxes of a robot; writes phase-space PNGs.",
    )
    p.add_argument("--robot", required=True, metavar="NAME_OR_PATH", help="a preset name or a robot YAML path")
    p.add_argument(
        "--twist",
        nargs=3,
        type=float,
        metavar=("VX", "VY", "W"),
        help="also give acceleration limits at this twist [m/s, m/s, rad/s] (default: rest only)",
    )
    p.add_argument("--out", metavar="DIR", help="folder for the PNGs (default: out/limits/<robot>)")
    p.add_argument("--no-plots", action="store_true", help="print the table only")
    p.set_defaults(func=run)
    return p
