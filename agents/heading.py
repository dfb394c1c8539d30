"""Which heading the goto planner turns to: the body direction of travel that makes the move fastest.

A holonomic base can cross the floor in any body direction, but its limits
are not the same in every one: on a tall kiwi the top speed differs by 15 %
between directions and the braking reserve about 1.7-fold (braking toward a
wheel is the strong direction, so is accelerating away from one). The goal
only fixes the position, so the planner may turn the body on the way and
cross the floor in its best direction.

:class:`DirectionLimits` samples, on a grid of body directions, what the
shield the planner runs under allows along each: the top speed, the
acceleration and the deceleration at a grid of speeds. It is built by the
planner from the same limits it brakes with (λ and σ with the shield's
margins for the reserve shield, the box for a constant box), so every shield
gets the same turning rule from its own limits.

:func:`best_turn` estimates the rest-to-rest time of a straight move for each
candidate turn Δ: the body turns while it speeds up (so the acceleration is
the least over the directions swept from the start's to the final one), then
cruises and brakes in the final direction; a turn costs :data:`TURN_COST`
per radian for the wheel speed and the traction the estimate leaves out. The
fastest candidate wins; with no gain the heading is kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["MAX_TURN", "TURN_COST", "DirectionLimits", "best_turn", "direction_limits", "rest_to_rest_time"]

#: Body directions sampled around the robot (every 5°).
N_DIRECTIONS = 72
#: Speeds sampled along each direction, from rest to the fastest top speed.
N_SPEEDS = 24
#: The largest turn over a move [rad]; the candidates are the direction grid's steps up to it
#: (a kiwi repeats every 120°, so ±60° already reaches every direction).
MAX_TURN = math.pi / 2
#: Estimated cost of turning [s/rad]: the rotation takes wheel speed and traction the estimate
#: leaves out, so a turn must gain more than this to be made.
TURN_COST = 0.02
#: Reserve below which a direction counts as unable to speed up or brake [m/s^2].
_FLOOR = 1e-6
#: best_turn's answers a DirectionLimits keeps, the newest (a suite asks a few hundred moves).
_TURNS_KEPT = 4096


@dataclass(frozen=True)
class DirectionLimits:
    """The limits along body directions ``angles``, at speeds ``speeds``.

    Attributes:
        angles: body directions of travel, (K,) [rad], uniform from 0.
        speeds: speed grid shared by every direction, (S,) [m/s], from 0.
        top_speed: fastest speed along each direction, (K,) [m/s].
        accel: largest acceleration along each direction at each speed, (K, S) [m/s^2]
            (speeds past a direction's top speed read at its top speed).
        decel: largest deceleration against motion along it, (K, S) [m/s^2].
    """

    angles: np.ndarray
    speeds: np.ndarray
    top_speed: np.ndarray
    accel: np.ndarray
    decel: np.ndarray
    #: :func:`best_turn`'s answers by (start direction's index, distance): they depend on nothing else.
    turns: dict[tuple[int, float], float] = field(default_factory=dict, init=False, repr=False, compare=False)

    def index(self, angle: float) -> int:
        """The grid direction nearest ``angle`` [rad]."""
        k = round(angle / (2.0 * math.pi) * len(self.angles))
        return k % len(self.angles)


def direction_limits(
    top_speed: Callable[[np.ndarray], float],
    accel: Callable[[np.ndarray, np.ndarray], float],
    decel: Callable[[np.ndarray, np.ndarray], float],
) -> DirectionLimits:
    """Sample a shield's limits around the robot.

    Args:
        top_speed: fastest speed along a unit body direction u (ω = 0) [m/s].
        accel: ``accel(q, u)``, the largest acceleration along u at twist q [m/s^2].
        decel: ``decel(q, u)``, the largest deceleration against motion along u at q [m/s^2].
    """
    angles = np.arange(N_DIRECTIONS) * (2.0 * math.pi / N_DIRECTIONS)
    dirs = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(N_DIRECTIONS)])
    tops = np.array([top_speed(u) for u in dirs])
    speeds = np.linspace(0.0, float(np.max(tops)), N_SPEEDS)
    up = np.empty((N_DIRECTIONS, N_SPEEDS))
    down = np.empty((N_DIRECTIONS, N_SPEEDS))
    for k, u in enumerate(dirs):
        for j, v in enumerate(np.minimum(speeds, tops[k])):
            up[k, j] = accel(v * u, u)
            down[k, j] = decel(v * u, u)
    return DirectionLimits(angles, speeds, tops, up, down)


def rest_to_rest_time(speeds: np.ndarray, accel: np.ndarray, decel: np.ndarray, top: float, dist: float) -> float:
    """Time of a straight rest-to-rest move of ``dist`` metres: speed up, cruise at ``top``, brake.

    ``accel`` and ``decel`` sample the reserve at ``speeds``; each speed step
    is taken at the reserve of its faster end (the reserve falls with speed,
    so the estimate errs slow) and at its mean speed.
    """
    v = np.append(speeds[speeds < top], top)
    inv_a = 1.0 / np.maximum(np.interp(v[1:], speeds, accel), _FLOOR)
    inv_b = 1.0 / np.maximum(np.interp(v[1:], speeds, decel), _FLOOR)
    dv = np.diff(v)
    t = np.concatenate([[0.0], np.cumsum(dv * (inv_a + inv_b))])  # up to v and back down
    mid = 0.5 * (v[1:] + v[:-1])  # a step's mean speed: exact for a constant reserve
    s = np.concatenate([[0.0], np.cumsum(mid * dv * (inv_a + inv_b))])
    if s[-1] <= dist:
        return float(t[-1] + (dist - s[-1]) / max(top, _FLOOR))
    return float(np.interp(dist, s, t))


def best_turn(limits: DirectionLimits, direction: float, dist: float) -> float:
    """The turn Δ [rad], a multiple of the grid step up to :data:`MAX_TURN`, that makes the move fastest.

    Args:
        limits: the shield's limits around the robot.
        direction: the goal's direction in the body frame at the start [rad].
        dist: distance to the goal [m].

    Turning the body by Δ moves the goal's body direction by −Δ.
    """
    start = limits.index(direction)
    kept = limits.turns.get((start, dist))
    if kept is None:
        if len(limits.turns) >= _TURNS_KEPT:
            limits.turns.pop(next(iter(limits.turns)))  # the oldest
        kept = limits.turns[start, dist] = _best_turn(limits, start, dist)
    return kept


def _best_turn(limits: DirectionLimits, start: int, dist: float) -> float:
    """:func:`best_turn` from the start direction's grid index."""
    n = len(limits.angles)
    step = 2.0 * math.pi / n
    reach = math.floor(MAX_TURN / step + 1e-9)
    best, best_cost = 0.0, math.inf
    for j in range(-reach, reach + 1):
        turn = j * step
        end = start - j
        swept = np.arange(min(start, end), max(start, end) + 1) % n
        accel = np.min(limits.accel[swept], axis=0)
        k = end % n
        cost = rest_to_rest_time(limits.speeds, accel, limits.decel[k], float(limits.top_speed[k]), dist)
        cost += TURN_COST * abs(turn)
        if cost < best_cost - 1e-9 or (abs(cost - best_cost) <= 1e-9 and abs(turn) < abs(best)):
            best, best_cost = float(turn), cost
    return best
