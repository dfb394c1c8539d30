"""The straight-line reference: fixed heading, speed profile by forward–backward integration over distance."""

from __future__ import annotations

import math

import numpy as np

from agents.optimal.trajectory import DEFAULT_DS, GoalXY, Trajectory, goal_direction
from kiwi_model.spec import RobotSpec
from shields.reserve import Margins, acceleration_reserve, velocity_reserve

__all__ = ["straight_line_optimal"]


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
    ds: float = DEFAULT_DS,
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
    dist, u_world, u_body = goal_direction(goal_world_xy, heading)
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
