"""The braking envelope: stopping distance by direction of travel, reserve against one constant deceleration."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.jsonio import save_figure
from kiwi_model.spec import RobotSpec
from shields.reserve import shield_margins, velocity_reserve
from shields.stop_guard import weakest_brake
from shields.stopping import constant_decel_distance, stopping_distance

from .boundaries import circle_directions, wheel_angle

#: Travel speeds of the figure's curves [m/s]; each is capped at 90 % of the top speed in its direction.
SPEEDS: tuple[float, ...] = (0.5, 0.75, 1.0)


def plot_stopping(spec: RobotSpec, path: Path) -> Path:
    """Polar plot of the distance to rest from each direction and speed (ω = 0), with the shield's margins."""
    import matplotlib.pyplot as plt

    ang, dirs = circle_directions(361)
    margins = shield_margins(spec)
    top = np.asarray(velocity_reserve(spec, dirs), dtype=float)
    decel = weakest_brake(spec, margins)
    fig, ax = plt.subplots(figsize=(8.5, 8.8), subplot_kw={"projection": "polar"})
    cmap = plt.get_cmap("viridis")
    for k, v in enumerate(SPEEDS):
        speed = np.minimum(v, 0.9 * top)
        colour = cmap(k / max(len(SPEEDS) - 1, 1) * 0.85)
        d = np.asarray(stopping_distance(spec, dirs * speed[:, None], margins).distance)
        capped = " (capped at 90 % of top speed)" if np.any(speed < v) else ""
        ax.plot(ang, d, color=colour, lw=2.2, label=f"reserve braking from {v:g} m/s{capped}")
        const = constant_decel_distance(speed, decel)
        ax.plot(ang, const, color=colour, lw=1.3, ls="--", label=f"one deceleration {decel:.2f} m/s² from {v:g} m/s")
    rmax = ax.get_ylim()[1]
    for i in range(spec.n_wheels):
        a = wheel_angle(spec, i)
        ax.plot([a, a], [0, rmax], color="gray", lw=0.6, ls=(0, (1, 3)))
        ax.text(a, 0.93 * rmax, f"wheel {i}", fontsize=9, color="dimgray", ha="center", va="center")
    ax.set_title(
        f"{spec.name}: distance to rest [m] by direction of travel (body frame, 0° = +x; ω = 0)\n"
        "solid: braking at the acceleration reserve (shield margins); dashed: Nav2's one deceleration\n"
        "(the weakest braking direction at rest): where dashed lies inside solid, the constant model brakes too late",
        fontsize=10,
    )
    ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.05), ncol=2)
    fig.tight_layout()
    save_figure(fig, path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path
