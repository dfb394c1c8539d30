"""What the references return (:class:`Trajectory`), the goal's direction, and the default resolutions."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["DEFAULT_DS", "DEFAULT_INTERVALS", "GoalDirection", "GoalXY", "Trajectory", "goal_direction"]

#: collocation intervals of :func:`agents.optimal.time_optimal` and the cache's default.
DEFAULT_INTERVALS = 40
#: [m] the straight line's integration step.
DEFAULT_DS = 1e-3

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


class GoalDirection(NamedTuple):
    """Where the goal lies from the start.

    Attributes:
        distance: straight-line distance to the goal [m].
        u_world: unit direction in the world frame, (2,).
        u_body: the same direction in the body frame at the heading, (2,).
    """

    distance: float
    u_world: np.ndarray
    u_body: np.ndarray


def goal_direction(goal_world_xy: GoalXY, heading: float) -> GoalDirection:
    """Distance, world unit direction and body unit direction of the goal.

    Raises:
        ValueError: the goal is not two finite numbers, or is the start itself.
    """
    goal = np.asarray(goal_world_xy, dtype=float)
    if goal.shape != (2,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal_world_xy must be two finite numbers [m], got {goal_world_xy!r}")
    dist = float(np.hypot(*goal))
    if dist <= 0:
        raise ValueError("goal_world_xy must differ from the start (the origin)")
    u_world = goal / dist
    c, s = math.cos(heading), math.sin(heading)
    u_body = np.array([c * u_world[0] + s * u_world[1], -s * u_world[0] + c * u_world[1]])
    return GoalDirection(dist, u_world, u_body)
