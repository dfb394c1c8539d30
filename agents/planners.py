"""Scripted planners: policies over the env's action space that use the shield's own limits.

* :class:`GotoPlanner` drives straight at the goal and brakes in time. Its
  limits come from the shield it runs under: with the reserve shield it asks
  the velocity and acceleration reserves λ and σ with the shield's margins
  (:func:`shields.reserve.reserve_functions`: the compiled kernels of
  :func:`shields.velocity_reserve` and :func:`shields.acceleration_reserve`,
  the same floats) for the top speed and the deceleration available in the
  current direction at the current speed (direction-aware); with a constant
  box it uses the box's ``max_velocity`` and ``max_decel`` along that
  direction (and λ as the wheel-speed cap); with no shield, the data-sheet
  box. At the start of a move it turns the body to the heading from which
  the move is fastest under those same limits (:mod:`agents.heading`), and
  holds it. One rule for every shield, each from its own limits: the
  benchmark's rows stay comparable (docs/optimal.md, "Where the benchmark's
  time goes").
* :class:`PathPlanner` is its obstacle-aware variant for
  ``KiwiDriveObstacles-v0``: grid A* over the same inflated occupancy grid
  the env uses to guarantee a path exists (:mod:`kiwi_env.layout`), then pure
  pursuit along it, with the speed limited by the braking distance to the
  path's end and by the path's turns. A* + pure pursuit is simple, honest and
  well understood; the obstacles are static and known, so a global plan is
  the right tool and the shield handles dynamics.

Both read only the observation (goal in the body frame, heading, odometry
twist) plus what the robot knows about itself (spec, shield, limits).
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any

import numpy as np

from agents.heading import DirectionLimits, best_turn, direction_limits
from kiwi_env.layout import Obstacle, OccupancyGrid
from kiwi_model.generate import spec_to_mapping
from kiwi_model.spec import RobotSpec
from shields import ConstantLimitShield, LimitBox, ReserveShield, datasheet_box
from shields.constant import axis_maxima
from shields.reserve import reserve_functions

__all__ = ["GotoPlanner", "PathPlanner", "make_planner"]


#: DirectionLimits by (planner class, robot, margins, box), oldest first; at most _DIRECTIONS_KEPT of them.
_DIRECTIONS: dict[tuple[str, str, Any, Any], DirectionLimits] = {}
_DIRECTIONS_KEPT = 64


def _box_along(limits: tuple[float, float, float], u: tuple[float, float, float]) -> float:
    """The largest magnitude a such that a·u stays inside the per-axis box ``limits``."""
    return min(lim / abs(x) if abs(x) > 1e-12 else math.inf for lim, x in zip(limits, u, strict=True))


class GotoPlanner:
    """Straight at the goal in the fastest body direction, fastest feasible cruise, brake in time (module doc).

    Args:
        spec: the robot.
        shield: the shield the env runs (decides where braking limits come from).
        diag: the env's observation scale for the goal (arena diagonal) [m].
        dt: control period [s].
        n_wheels: observation layout (wheel count).
        brake_margin: fraction of the available deceleration planned with.
        final_gain: proportional gain on the last centimetres [1/s].
        heading_gain: proportional gain of the heading hold [1/s].
        turn: turn the body on the way so the move crosses the floor in its
            fastest body direction (:mod:`agents.heading`); ``False`` holds the
            start heading.
    """

    def __init__(
        self,
        spec: RobotSpec,
        shield: Any,
        diag: float,
        dt: float,
        brake_margin: float = 0.85,
        final_gain: float = 6.0,
        heading_gain: float = 3.0,
        turn: bool = True,
    ) -> None:
        self.spec = spec
        self.shield = shield
        self.diag = diag
        self.dt = dt
        self.brake_margin = brake_margin
        self.final_gain = final_gain
        self.heading_gain = heading_gain
        self.turn = turn
        self.axis_max = axis_maxima(spec)
        self._axis_max_f = tuple(self.axis_max.tolist())
        self.box: LimitBox | None = None
        shield = getattr(shield, "core", shield)  # the shield core behind its state estimator
        if isinstance(shield, ConstantLimitShield):
            self.box = shield.box
        elif not isinstance(shield, ReserveShield):
            # A raw base (or an unknown shield): plan with what a data sheet says.
            self.box = datasheet_box(spec)
        self._heading0: float | None = None  # the heading to hold [rad]
        self._directions: DirectionLimits | None = None
        # λ and σ of one robot, with the margins the shield enforces: asked every step.
        self._lam, self._sigma = reserve_functions(spec, getattr(self.shield, "margins", None))

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> GotoPlanner:
        """Build for a (possibly wrapped) ``KiwiDrive`` env."""
        e = env.unwrapped
        return cls(e.robot, e.shield, math.hypot(*e.cfg.arena_size), e.cfg.control_dt, **kwargs)

    def reset(self) -> None:
        """Forget the episode (the heading to hold is chosen at the next observation)."""
        self._heading0 = None

    # --------------------------------------------------------------- limits
    def top_speed(self, u: np.ndarray) -> float:
        """Fastest speed along body direction ``u`` (unit, ω = 0) under this shield [m/s]."""
        u0, u1 = float(u[0]), float(u[1])
        lam = self._lam(np.array([u0, u1, 0.0]))
        if self.box is not None:
            lam = min(lam, _box_along(self.box.max_velocity, (u0, u1, 0.0)))
        return lam

    def accel(self, q: np.ndarray, u: np.ndarray) -> float:
        """Acceleration available along ``u`` at twist ``q`` [m/s^2]."""
        u0, u1 = float(u[0]), float(u[1])
        if self.box is not None:
            return _box_along(self.box.max_accel, (u0, u1, 0.0))
        return self._sigma(q, np.array([u0, u1, 0.0]))

    def direction_limits(self) -> DirectionLimits:
        """:meth:`top_speed`, :meth:`accel` and :meth:`decel` sampled around the robot.

        Built once per robot, margins and box in a process (a few thousand λ/σ
        calls; the benchmark builds a planner per episode): they are all the
        samples depend on.
        """
        if self._directions is None:
            key = (
                type(self).__qualname__,
                json.dumps(spec_to_mapping(self.spec), sort_keys=True),
                getattr(self.shield, "margins", None),
                self.box,
            )
            cached = _DIRECTIONS.get(key)
            if cached is None:
                cached = direction_limits(self.top_speed, self.accel, self.decel)
                if len(_DIRECTIONS) >= _DIRECTIONS_KEPT:
                    _DIRECTIONS.pop(next(iter(_DIRECTIONS)))
                _DIRECTIONS[key] = cached
            self._directions = cached
        return self._directions

    def decel(self, q: np.ndarray, u: np.ndarray) -> float:
        """Deceleration available against motion along ``u`` at twist ``q`` [m/s^2]."""
        u0, u1 = float(u[0]), float(u[1])
        if self.box is not None:
            return _box_along(self.box.max_decel, (u0, u1, 0.0))
        brake = np.array([-u0, -u1, -0.0])
        sigma = self._sigma(q, brake)
        # An infeasible state (σ = 0) would stall the plan: fall back to rest's reserve.
        return sigma if sigma > 0 else self._sigma(np.zeros(3), brake)

    # --------------------------------------------------------------- policy
    def _decode(self, obs: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        goal = np.asarray(obs[0:2], dtype=float) * self.diag
        heading = math.atan2(float(obs[3]), float(obs[2]))
        twist = np.asarray(obs[4:7], dtype=float) * self.axis_max
        return goal, heading, twist

    def _speed_toward(self, twist: np.ndarray, u: np.ndarray, remaining: float) -> float:
        a = self.brake_margin * self.decel(twist, u)
        v = min(self.top_speed(u), math.sqrt(2.0 * a * max(remaining, 0.0)), self.final_gain * remaining)
        return max(v, 0.0)

    def _start(self, goal: np.ndarray, heading: float) -> None:
        """Choose the heading to hold for this move: the start's, turned to the fastest body direction."""
        d = float(np.hypot(*goal))
        turn = best_turn(self.direction_limits(), math.atan2(goal[1], goal[0]), d) if self.turn and d > 0 else 0.0
        self._heading0 = heading + turn

    def _action(self, v_body: np.ndarray, heading: float) -> np.ndarray:
        if self._heading0 is None:
            self._heading0 = heading
        err = math.atan2(math.sin(heading - self._heading0), math.cos(heading - self._heading0))
        m0, m1, m2 = self._axis_max_f
        cmd = (float(v_body[0]) / m0, float(v_body[1]) / m1, -self.heading_gain * err / m2)
        return np.array([min(max(c, -1.0), 1.0) for c in cmd], dtype=np.float32)  # np.clip's floats, NaN kept

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action for this observation."""
        goal, heading, twist = self._decode(obs)
        if self._heading0 is None:
            self._start(goal, heading)
        d = float(np.hypot(*goal))
        if d < 1e-9:
            return self._action(np.zeros(2), heading)
        u = goal / d
        return self._action(self._speed_toward(twist, u, d) * u, heading)

    act = __call__


@functools.lru_cache(maxsize=256)
def _grid_path(
    arena_size: tuple[float, float],
    obstacles: tuple[Obstacle, ...],
    radius: float,
    margin: float,
    start: tuple[float, float],
    goal: tuple[float, float],
) -> tuple[tuple[float, float], ...]:
    """A* on the arena's grid inflated by ``radius + margin``: the waypoints from start to goal, both included.

    Kept per layout and move (a suite drives one layout under many shields); the same inputs give the same path.
    """
    pts = OccupancyGrid(arena_size, obstacles, radius + margin).astar(start, goal)
    if pts is None:  # the env guarantees a path for the bare chassis; try tighter
        pts = OccupancyGrid(arena_size, obstacles, radius + 0.01).astar(start, goal)
    return (start, *(pts or [])[1:-1], goal)


class PathPlanner(GotoPlanner):
    """A* over the inflated occupancy grid, then pure pursuit (see module doc).

    Args:
        env: the (possibly wrapped) obstacles env, for its layout and arena.
        lookahead: pure-pursuit lookahead distance [m].
        inflate_margin: clearance beyond the chassis radius kept from surfaces [m].
        **kwargs: as :class:`GotoPlanner`.
    """

    def __init__(self, env: Any, lookahead: float = 0.35, inflate_margin: float = 0.08, **kwargs: Any) -> None:
        e = env.unwrapped
        # The path turns on its own: hold the start heading along it.
        kwargs.setdefault("turn", False)
        super().__init__(e.robot, e.shield, math.hypot(*e.cfg.arena_size), e.cfg.control_dt, **kwargs)
        self.env = e
        self.lookahead = lookahead
        self.inflate_margin = inflate_margin
        self.path: np.ndarray | None = None
        self._segments: _PathSegments | None = None  # of self.path, built at its first use

    @classmethod
    def from_env(cls, env: Any, **kwargs: Any) -> PathPlanner:
        """Build for a (possibly wrapped) ``KiwiDriveObstacles`` env."""
        return cls(env, **kwargs)

    def reset(self) -> None:
        """Plan the path for the env's current layout, start and goal."""
        super().reset()
        e = self.env
        start = (float(e.sim.pose[0]), float(e.sim.pose[1]))
        goal = (float(e.goal[0]), float(e.goal[1]))
        radius = e.sim.chassis_radius
        pts = _grid_path(tuple(e.cfg.arena_size), tuple(e.obstacles), radius, self.inflate_margin, start, goal)
        self.path = np.asarray(pts, dtype=float)
        self._segments = None  # of the last path: built anew at this one's first use

    def _remaining(self, pos: np.ndarray) -> tuple[float, np.ndarray, float]:
        """(distance left along the path, lookahead point, sharpest turn ahead [rad])."""
        path, segs = self.path, self._segments
        if path is None:
            raise RuntimeError("PathPlanner has no path: call its reset() after env.reset()")
        if segs is None or segs.path is not path:
            segs = self._segments = _PathSegments(path)
        seg, lens = segs.seg, segs.lens
        rel = pos - path[:-1]
        t = np.clip(np.einsum("ij,ij->i", rel, seg) / segs.lens_sq, 0.0, 1.0)
        proj = path[:-1] + t[:, None] * seg
        k = int(np.argmin(np.hypot(*(proj - pos).T)))
        left = float(lens[k] * (1 - t[k]) + segs.beyond[k])
        # Walk forward `lookahead` metres from the projection; past the first step each
        # step is a whole segment, whose length is lens[j] (the same subtraction and hypot).
        s, point, j = self.lookahead, path[-1], k
        cur = proj[k]
        step = float(np.hypot(*(path[j + 1] - cur)))
        while True:
            if step >= s:
                point = cur + (path[j + 1] - cur) * (s / max(step, 1e-12))
                break
            s -= step
            j += 1
            if j >= len(seg):
                break
            cur, step = path[j], segs.lens_f[j]
        turn = max((0.0, *segs.turns[k : min(k + 8, len(seg) - 1)]))
        return left, point, turn

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The action for this observation."""
        _, heading, twist = self._decode(obs)
        pos = np.asarray(self.env.sim.pose[:2], dtype=float)  # the env's true pose, as the goal in obs
        left, point, turn = self._remaining(pos)
        to = point - pos
        dist = float(np.hypot(*to))
        if dist < 1e-9:
            return self._action(np.zeros(2), heading)
        c, s = math.cos(heading), math.sin(heading)
        u_body = np.array([c * to[0] + s * to[1], -s * to[0] + c * to[1]]) / dist
        v = self._speed_toward(twist, u_body, left)
        v = min(v, max(0.3, self.top_speed(u_body) * (1.0 - min(turn, 1.5) / 1.5)))
        if left < self.lookahead:  # final approach straight at the goal
            v = self._speed_toward(twist, u_body, dist)
        return self._action(v * u_body, heading)

    act = __call__


class _PathSegments:
    """What :meth:`PathPlanner._remaining` needs of a path that does not change within an episode.

    Each value is the same float the step would compute (the same numpy
    expression on the same rows): segments, lengths, the length left beyond
    each segment, and the turn between consecutive segments.
    """

    def __init__(self, path: np.ndarray) -> None:
        self.path = path
        self.seg = path[1:] - path[:-1]
        self.lens = np.hypot(self.seg[:, 0], self.seg[:, 1])
        self.lens_f = self.lens.tolist()
        self.lens_sq = np.maximum(self.lens**2, 1e-12)
        self.beyond = [float(self.lens[k + 1 :].sum()) for k in range(len(self.seg))]
        self.turns = [
            abs(math.atan2(a[0] * b[1] - a[1] * b[0], a @ b)) for a, b in zip(self.seg[:-1], self.seg[1:], strict=True)
        ]


def make_planner(name: str, env: Any) -> GotoPlanner:
    """A scripted planner by name (``goto`` or ``path``) for ``env``.

    Raises:
        ValueError: unknown name (the message lists the valid ones).
    """
    if name == "goto":
        return GotoPlanner.from_env(env)
    if name == "path":
        return PathPlanner.from_env(env)
    raise ValueError(f"unknown planner {name!r}; choose one of: goto, path")
