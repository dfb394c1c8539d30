"""The ``kiwi limits`` figures: velocity space, acceleration space, its slices, polar plots."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from agents.jsonio import save_figure
from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec
from shields.reserve import acceleration_reserve, velocity_reserve

from .boundaries import (
    accel_boundary,
    circle_directions,
    reach_along,
    sphere_directions,
    velocity_boundary,
    velocity_slice,
    wheel_angle,
)
from .draw import (
    BOX_STYLE,
    EQUAL_LOAD_STYLE,
    annotate_front_rear,
    annotate_wheels,
    binding_labels,
    box_accel_extent,
    box_radius,
    draw_cuboid,
    draw_rect,
    draw_surface,
    infeasible_text,
    legend_patches,
    limit_boxes,
    quad_centres,
    set_limits_3d,
    wheel_color,
)
from .stopping_plot import plot_stopping
from .text import twist_text

#: the PNG files :func:`write_figures` writes, in order.
FIGURE_NAMES: tuple[str, ...] = (
    "velocity_space.png",
    "accel_space.png",
    "accel_slices.png",
    "polar.png",
    "stopping.png",
)

_MESH = (181, 241)  # polar x azimuth directions of the 3-D surfaces; finer shows edges sharper, slower
_SLICE_FRACTIONS = (0.0, 1 / 6, 1 / 3, 1 / 2, 2 / 3, 5 / 6)  # ω / (pure-rotation top speed) of the slices


class _Surface(NamedTuple):
    """A boundary on a direction mesh: points, a colour per quad, and the legend's colours."""

    points: np.ndarray  # (n_polar, n_azimuth, 3)
    colors: np.ndarray  # (n_polar - 1, n_azimuth - 1, 4)
    palette: dict[str, Any]


def _velocity_surface(spec: RobotSpec) -> _Surface:
    """The λ boundary on a direction mesh, each quad coloured by the wheel that reaches Ω_max."""
    scale = np.asarray(velocity_reserve(spec, np.eye(3)), dtype=float)
    dirs = sphere_directions(_MESH[0], _MESH[1], scale)
    pts = velocity_boundary(spec, dirs.reshape(-1, 3)).reshape(dirs.shape)
    centres = velocity_boundary(spec, quad_centres(dirs).reshape(-1, 3))
    top = np.argmax(np.abs(mechanics.wheel_speeds(spec, centres)), axis=-1)
    palette = {f"w{i} at ±Ω_max": wheel_color(i) for i in range(spec.n_wheels)}
    colors = np.array([wheel_color(int(i)) for i in top]).reshape(dirs.shape[0] - 1, dirs.shape[1] - 1, 4)
    return _Surface(pts, colors, palette)


def _plot_velocity_space(spec: RobotSpec, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(16, 8.2))
    grid = fig.add_gridspec(2, 5, width_ratios=[1.25, 1.25, 1, 1, 1])
    # computed_zorder off: the slice rings stay visible through the translucent surface.
    ax3 = fig.add_subplot(grid[:, :2], projection="3d", computed_zorder=False)
    ax3.view_init(elev=14, azim=-58)
    pts, colors, palette = _velocity_surface(spec)
    draw_surface(ax3, pts, colors)
    boxes = limit_boxes(spec)
    extent = [pts.reshape(-1, 3)]
    for name, box in boxes.items():
        v = np.asarray(box.max_velocity)
        draw_cuboid(ax3, -v, v, name, BOX_STYLE[name])
        extent.append(np.vstack([-v, v]))
    set_limits_3d(ax3, np.vstack(extent))
    w_top = float(velocity_reserve(spec, np.array([0.0, 0.0, 1.0])))
    angles = np.linspace(0.0, 2 * math.pi, 721)
    rings = {frac: velocity_slice(spec, frac * w_top, angles) for frac in _SLICE_FRACTIONS}
    for frac, ring in rings.items():
        ax3.plot(ring[:, 0], ring[:, 1], np.full(len(ring), frac * w_top), color="indigo", lw=1.2, zorder=5)
    ax3.plot([], [], color="indigo", lw=1.2, label="slices drawn on the right")
    ax3.set(xlabel="v_x [m/s]", ylabel="v_y [m/s]", zlabel="ω [rad/s]")
    ax3.set_title("feasible twists {q : λ(q) ≥ 1}, coloured by the wheel at its speed limit")
    handles = legend_patches(palette) + ax3.get_legend_handles_labels()[0]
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
                draw_rect(ax, -v[:2], v[:2], name, BOX_STYLE[name])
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
    save_figure(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _accel_scale(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Per-axis reach of the acceleration set at q (mesh scaling only)."""
    dirs = np.vstack([np.eye(3), -np.eye(3)])
    sig = np.asarray(acceleration_reserve(spec, np.broadcast_to(q, dirs.shape), dirs), dtype=float)
    sig = np.where(np.isfinite(sig) & (sig > 0), sig, 1.0)
    return np.maximum(sig[:3], sig[3:])


def _draw_accel_slice(ax: Any, spec: RobotSpec, q: np.ndarray) -> None:
    """The α = 0 slice at q coloured by what binds, with equal-load shape, boxes and front/rear arrows."""
    from matplotlib.collections import LineCollection

    dirs = circle_directions(1441)[1]
    pts, code, wheel, infeasible = accel_boundary(spec, q, dirs)
    if infeasible:
        ax.text(0.5, 0.5, infeasible_text(code, wheel), transform=ax.transAxes, ha="center")
        return
    labels, palette = binding_labels(spec, code, wheel)
    segs = np.stack([pts[:-1, :2], pts[1:, :2]], axis=1)
    lc = LineCollection(list(segs), colors=[palette[lab] for lab in labels[:-1]], linewidths=4)
    ax.add_collection(lc)
    ax.fill(pts[:, 0], pts[:, 1], color="lightsteelblue", alpha=0.25, lw=0)
    flat = dataclasses.replace(spec, cog_height=0.0)
    eq = accel_boundary(flat, q, dirs)[0]
    ax.plot(eq[:, 0], eq[:, 1], label="equal loads (same robot, h = 0)", **EQUAL_LOAD_STYLE)
    for name, box in limit_boxes(spec).items():
        lo, hi = box_accel_extent(box, q)
        draw_rect(ax, lo[:2], hi[:2], name, BOX_STYLE[name])
    reach = float(np.max(np.abs(np.vstack([pts[:, :2], eq[:, :2]]))))
    annotate_wheels(ax, spec, reach)
    annotate_front_rear(ax, spec, q)
    handles = legend_patches(palette) + ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, fontsize=8, loc="upper right", title="boundary: what binds", title_fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(-1.3 * reach, 1.3 * reach)
    ax.set_ylim(-1.3 * reach, 1.3 * reach)
    ax.grid(alpha=0.3)
    ax.set(xlabel="v̇_x [m/s²]", ylabel="v̇_y [m/s²]")


def _plot_accel_space(spec: RobotSpec, q: np.ndarray, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(16, 7.8))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d", computed_zorder=False)
    dirs = sphere_directions(_MESH[0], _MESH[1], _accel_scale(spec, q))
    pts = accel_boundary(spec, q, dirs.reshape(-1, 3))[0].reshape(dirs.shape)
    _, code, wheel, infeasible = accel_boundary(spec, q, quad_centres(dirs).reshape(-1, 3))
    if infeasible:
        ax3.text2D(0.5, 0.5, infeasible_text(code, wheel), transform=ax3.transAxes, ha="center")
    else:
        labels, palette = binding_labels(spec, code, wheel)
        colors = np.array([palette[lab] for lab in labels]).reshape(dirs.shape[0] - 1, dirs.shape[1] - 1, 4)
        draw_surface(ax3, pts, colors)
        ring = accel_boundary(spec, q, circle_directions(721)[1])[0]
        ax3.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="#ffd92f", lw=2, zorder=5, label="slice α = 0 (right)")
        extent = [pts.reshape(-1, 3)]
        for name, box in limit_boxes(spec).items():
            lo, hi = box_accel_extent(box, q)
            draw_cuboid(ax3, lo, hi, name, BOX_STYLE[name])
            extent.append(np.vstack([lo, hi]))
        set_limits_3d(ax3, np.vstack(extent))
        handles = legend_patches(palette) + ax3.get_legend_handles_labels()[0]
        ax3.legend(handles=handles, loc="upper left", fontsize=8)
    ax3.set(xlabel="v̇_x [m/s²]", ylabel="v̇_y [m/s²]", zlabel="α [rad/s²]")
    ax3.set_title("feasible accelerations {ξ : σ(q, ξ) ≥ 1}, coloured by what binds")
    ax = fig.add_subplot(1, 2, 2)
    _draw_accel_slice(ax, spec, q)
    ax.set_title("slice at α = 0")
    fig.suptitle(f"{spec.name}: acceleration space at {twist_text(q)}")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    save_figure(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _slice_twists(spec: RobotSpec, twist: np.ndarray | None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Twists for the two panels: straight ahead (+x) at growing speed, and turning at a fixed speed."""
    v_top = float(velocity_reserve(spec, np.array([1.0, 0.0, 0.0])))
    straight = [np.array([f * v_top, 0.0, 0.0]) for f in (0.0, 0.3, 0.6, 0.8, 0.95)]
    if twist is not None and np.any(twist != 0):
        straight.append(np.asarray(twist, dtype=float))
    v = 0.4 * v_top
    w_max = reach_along(spec, np.array([v, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    turning = [np.array([v, 0.0, f * w_max]) for f in (0.0, 0.25, 0.5, 0.75, 0.95)]
    return straight, turning


def _plot_accel_slices(spec: RobotSpec, twist: np.ndarray | None, path: Path) -> Path:
    import matplotlib.pyplot as plt

    straight, turning = _slice_twists(spec, twist)
    v_turn = float(turning[0][0])
    dirs = circle_directions(721)[1]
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
            label = f"{twist_text(q)}, {100 / lam if math.isfinite(lam) else 0:.0f}% of the wheel-speed budget"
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
        annotate_wheels(ax, spec, reach)
    fig.suptitle(f"{spec.name}: feasible accelerations (slice α = 0) at several twists")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    save_figure(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _plot_polar(spec: RobotSpec, twist: np.ndarray | None, path: Path) -> Path:
    import matplotlib.pyplot as plt

    ang, dirs = circle_directions(721)
    fig, axes = plt.subplots(1, 2, figsize=(14, 8.4), subplot_kw={"projection": "polar"})
    boxes = limit_boxes(spec)
    speed = np.asarray(velocity_reserve(spec, dirs))
    axes[0].plot(ang, speed, color="indigo", lw=2.2, label="reserve: top speed λ(u) (ω = 0)")
    axes[0].fill(ang, speed, color="mediumpurple", alpha=0.2)
    rest = np.zeros(3)
    acc = np.asarray(acceleration_reserve(spec, np.broadcast_to(rest, dirs.shape), dirs))
    flat = dataclasses.replace(spec, cog_height=0.0)
    acc_flat = np.asarray(acceleration_reserve(flat, np.broadcast_to(rest, dirs.shape), dirs))
    axes[1].plot(ang, acc, color="tab:blue", lw=2.2, label="reserve at rest: σ(0, u)")
    axes[1].fill(ang, acc, color="lightsteelblue", alpha=0.3)
    axes[1].plot(ang, acc_flat, label="equal loads (h = 0) at rest", **EQUAL_LOAD_STYLE)
    if twist is not None and np.any(twist != 0):
        acc_q = np.asarray(acceleration_reserve(spec, np.broadcast_to(twist, dirs.shape), dirs))
        axes[1].plot(ang, acc_q, color="tab:purple", lw=1.6, label=f"reserve at {twist_text(twist)}")
    for name, box in boxes.items():
        axes[0].plot(ang, box_radius(np.asarray(box.max_velocity[:2]), ang), label=name, **BOX_STYLE[name])
        axes[1].plot(ang, box_radius(np.asarray(box.max_accel[:2]), ang), label=name, **BOX_STYLE[name])
    for ax, unit, title in (
        (axes[0], "m/s", "top speed by direction"),
        (axes[1], "m/s²", "top acceleration by direction (α = 0)"),
    ):
        top = ax.get_ylim()[1]
        for i in range(spec.n_wheels):
            a = wheel_angle(spec, i)
            ax.plot([a, a], [0, top], color="gray", lw=0.6, ls=(0, (1, 3)))
            ax.text(a, 0.92 * top, f"wheel {i}", fontsize=9, color="dimgray", ha="center", va="center")
        ax.set_title(f"{title} [{unit}]\n(angle: direction in the body frame, 0° = +x)", fontsize=11)
        ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.06))
    fig.suptitle(f"{spec.name}: reserve vs constant-limit boxes")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    save_figure(fig, path, dpi=100, bbox_inches="tight")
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
    names = dict(zip(("velocity", "accel", "slices", "polar", "stopping"), FIGURE_NAMES, strict=True))
    return [
        _plot_velocity_space(spec, out / names["velocity"]),
        _plot_accel_space(spec, q, out / names["accel"]),
        _plot_accel_slices(spec, t, out / names["slices"]),
        _plot_polar(spec, t, out / names["polar"]),
        plot_stopping(spec, out / names["stopping"]),
    ]
