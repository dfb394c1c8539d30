"""Matplotlib pieces the ``kiwi limits`` figures share: colours, boxes, surfaces, annotations.

matplotlib is imported inside the functions, so importing :mod:`kiwi_tools.limits`
(and ``kiwi limits --no-plots``) does not load it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kiwi_model.spec import RobotSpec
from shields.base import BINDING_NAMES
from shields.constant import LimitBox, datasheet_box, safe_box
from shields.reserve import acceleration_reserve

from .boundaries import wheel_angle

# Distinct colours per wheel within a family: blues/purple slip, reds tipover, greens torque.
_FAMILY_COLORS = {
    "slip": ("#1f77b4", "#17becf", "#9467bd", "#9ecae1", "#6baed6", "#2171b5"),
    "tipover": ("#d62728", "#ff7f0e", "#8c2d04", "#fdae6b", "#fb6a4a", "#a50f15"),
    "torque": ("#2ca02c", "#bcbd22", "#00441b", "#a1d99b", "#74c476", "#238b45"),
}
#: line style of each constant-limit box, by preset name.
BOX_STYLE = {
    "constant-safe": {"color": "black", "linestyle": "-", "linewidth": 1.4},
    "constant-datasheet": {"color": "#e7298a", "linestyle": "--", "linewidth": 1.6},
}
#: line style of the equal-load shape (the same robot with its CoG at ground level).
EQUAL_LOAD_STYLE = {"color": "dimgray", "linestyle": ":", "linewidth": 1.8}


def _binding_color(kind: str, wheel: int) -> tuple[float, float, float, float]:
    """The colour of one constraint family on one wheel."""
    from matplotlib.colors import to_rgba

    colors = _FAMILY_COLORS.get(kind, ("gray",))
    return to_rgba(colors[wheel % len(colors)])


def limit_boxes(spec: RobotSpec) -> dict[str, LimitBox]:
    """The two constant-limit boxes drawn beside the reserve sets, by preset name."""
    return {"constant-safe": safe_box(spec), "constant-datasheet": datasheet_box(spec)}


def box_accel_extent(box: LimitBox, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) per axis of the accelerations a box allows at twist q (speeding up vs slowing down)."""
    acc, dec = np.asarray(box.max_accel), np.asarray(box.max_decel)
    # Nav2: the accel limit applies while |v| grows, the decel limit while it shrinks (rest: accel both ways).
    upper = np.where(q < 0, dec, acc)
    lower = -np.where(q > 0, dec, acc)
    return lower, upper


def draw_cuboid(ax: Any, lo: np.ndarray, hi: np.ndarray, label: str, style: dict[str, Any]) -> None:
    """The 12 edges of the axis-aligned box [lo, hi] on a 3-D axes, labelled once."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    first = True
    for a in range(8):
        for b in range(a + 1, 8):
            if np.count_nonzero(corners[a] != corners[b]) == 1:
                seg = corners[[a, b]]
                ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], label=label if first else None, **style)
                first = False


def draw_rect(ax: Any, lo: np.ndarray, hi: np.ndarray, label: str, style: dict[str, Any]) -> None:
    """The outline of the axis-aligned rectangle [lo, hi] on a 2-D axes."""
    xs = [lo[0], hi[0], hi[0], lo[0], lo[0]]
    ys = [lo[1], lo[1], hi[1], hi[1], lo[1]]
    ax.plot(xs, ys, label=label, **style)


def draw_surface(ax: Any, points: np.ndarray, colors: np.ndarray, alpha: float = 0.75) -> None:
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


def set_limits_3d(ax: Any, points: np.ndarray) -> None:
    """Axis limits that hold every point (a 3-D collection does not autoscale)."""
    pts = points.reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.05 * (hi - lo)
    ax.set(xlim=(lo[0] - pad[0], hi[0] + pad[0]), ylim=(lo[1] - pad[1], hi[1] + pad[1]))
    ax.set_zlim(lo[2] - pad[2], hi[2] + pad[2])


def quad_centres(dirs: np.ndarray) -> np.ndarray:
    """Mean direction of each mesh quad, (n_polar − 1, n_azimuth − 1, 3)."""
    return 0.25 * (dirs[:-1, :-1] + dirs[1:, :-1] + dirs[1:, 1:] + dirs[:-1, 1:])


def legend_patches(items: dict[str, Any]) -> list[Any]:
    """Legend handles: one filled patch per label -> colour."""
    from matplotlib.patches import Patch

    return [Patch(facecolor=c, label=k) for k, c in items.items()]


def wheel_color(i: int) -> tuple[float, float, float, float]:
    """The colour of wheel i in the velocity-space figure."""
    import matplotlib

    # Set2 without its pink, which would read as the datasheet box.
    return matplotlib.colormaps["Set2"]((0, 1, 2, 4, 5, 6, 7)[i % 7])


def binding_labels(spec: RobotSpec, code: np.ndarray, wheel: np.ndarray) -> tuple[list[str], dict[str, Any]]:
    """A label per point ("slip w1") and the colour of each label present."""
    labels = [f"{BINDING_NAMES[int(c)]} w{int(w)}" for c, w in zip(code.ravel(), wheel.ravel(), strict=True)]
    palette = {}
    for c, w in sorted({(int(c), int(w)) for c, w in zip(code.ravel(), wheel.ravel(), strict=True)}):
        palette[f"{BINDING_NAMES[c]} w{w}"] = _binding_color(BINDING_NAMES[c], w)
    return labels, palette


def infeasible_text(code: np.ndarray, wheel: np.ndarray) -> str:
    """What a panel says instead of a boundary when the state is already infeasible."""
    what = f"{BINDING_NAMES[int(code.flat[0])]} w{int(wheel.flat[0])}"
    return f"state infeasible at this twist ({what} already violated):\nno acceleration is safe; the shield brakes"


def annotate_wheels(ax: Any, spec: RobotSpec, reach: float) -> None:
    """Dotted rays toward each wheel, labelled, out to a little beyond ``reach``."""
    for i in range(spec.n_wheels):
        a = wheel_angle(spec, i)
        end = 1.08 * reach * np.array([math.cos(a), math.sin(a)])
        ax.plot([0, end[0]], [0, end[1]], color="gray", lw=0.6, ls=(0, (1, 3)))
        ax.text(*(1.1 * end), f"wheel {i}", fontsize=8, color="dimgray", ha="center", va="center")


def annotate_front_rear(ax: Any, spec: RobotSpec, q: np.ndarray) -> None:
    """Arrows toward and away from wheel 0, labelled with σ along them (the paper's rear/front-driven cases)."""
    a = wheel_angle(spec, 0)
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


def box_radius(half: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Distance from the centre to a rectangle's edge in each direction."""
    c, s = np.abs(np.cos(ang)), np.abs(np.sin(ang))
    with np.errstate(divide="ignore"):
        return np.minimum(np.where(c > 0, half[0] / c, np.inf), np.where(s > 0, half[1] / s, np.inf))
