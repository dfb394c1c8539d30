"""The stop guard: slow the command so the robot can always stop before what its range sensor sees.

Every period the guard takes a ring of range readings (body frame, from the
body origin) and the command q_c. Along the command's path it finds the free
distance F: the distance the robot's disk (radius plus
``clearance``, widened by half the gap between two rays at that range, so an
obstacle between rays still counts) can go before it touches a reading.
Readings beside the path do not count, so sliding along a wall stays free.
A turning command's path is a circle (a twist scaled down keeps its path:
it turns by the same angle per metre), so F is measured along it. The guard
scales q_c by the largest β in [0, 1] with

    stopping distance(β q_c) <= F

where the stopping distance is β |v| t_r plus the braking distance:

* ``model="reserve"``: braking at the acceleration reserve along −q
  (:mod:`shields.stopping`), the robot's real braking in that direction with
  the shield's margins: weaker toward the side where load transfer unloads
  the braking wheels, stronger elsewhere;
* ``model="constant"``: Nav2's model, one deceleration ``max_decel`` for
  every direction (v² / 2a); its default is the weakest braking direction at
  rest, the largest constant that is safe everywhere.

t_r is the reaction time: the command delay the estimator assumes, the period
the command takes to apply and one more for the sampled check, unless given.
The guarded command then goes through the inner shield (reserve, a box, ...),
which keeps every acceleration feasible; when the robot is faster than the
guard allows, the inner shield brakes as hard as the reserve allows.

Bad readings fail safe: a NaN, infinite or negative range is taken as an
obstacle touching the robot in that ray's direction, so the robot does not
move toward it (it can still move away). A filter call before any reading
raises ``RuntimeError``; the env senses every period.

With numba the whole decision of a period (the current motion's check, the
command's scale, their braking profiles and free distances) is one compiled
call, :func:`shields.stop_guard_numba.guard_kernel`, with the same floats as
:meth:`StopGuard._guarded_reference`, which stays the specification
(``KIWI_KERNELS=reference`` runs it).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from kiwi_model.config import ConfigError
from kiwi_model.spec import RobotSpec
from shields.base import BINDING_NAMES, Shield, ShieldResult
from shields.constraints import Margins
from shields.hypot2 import hypot2
from shields.numba_dispatch import compiled_kernels
from shields.reserve import acceleration_reserve, reserve_functions
from shields.stopping import _GRID_U, braking_profile

__all__ = ["GUARD_MODELS", "StopGuard", "weakest_brake"]

#: Braking models of the guard.
GUARD_MODELS: tuple[str, ...] = ("reserve", "constant")

_STOP = BINDING_NAMES.index("stop")
#: The current motion counts as too fast below this fraction of it (rounding and the period's own motion).
_STILL_SAFE = 0.999
#: Below this speed [m/s] the current motion is not checked: it stops within a millimetre, and a robot
#: resting against a wall (odometry jitter toward it) must still be free to drive away.
_CREEP = 0.02
#: Sampling of a curved path for contacts [m], and at most this many samples.
_ARC_STEP, _ARC_SAMPLES = 0.01, 600


class StopGuard:
    """``inner`` behind a direction-aware stopping-distance limit on the command.

    Args:
        inner: the shield (or pipeline) the guarded command goes through.
        model: ``reserve`` (braking at σ by direction) or ``constant`` (one deceleration).
        clearance: distance to keep from every reading [m].
        n_rays: readings in the ring, evenly spaced from the body's +x axis.
        radius: the robot's footprint radius [m]; default the farthest wheel
            contact plus 3 cm (the simulator's chassis rule). The env sets its own.
        max_decel: the constant model's deceleration [m/s^2] (Nav2's
            ``max_decel``; its sign is ignored); default the weakest braking
            direction at rest.
        reaction_time: [s]; default (2 + command delay) control periods.
    """

    def __init__(
        self,
        inner: Shield,
        model: str = "reserve",
        clearance: float = 0.05,
        n_rays: int = 24,
        radius: float | None = None,
        max_decel: float | None = None,
        reaction_time: float | None = None,
    ) -> None:
        src = f"shield {inner.name}+stop"
        if model not in GUARD_MODELS:
            raise ConfigError(src, "stop_model", f"unknown model {model!r}; choose one of: {', '.join(GUARD_MODELS)}")
        _positive(src, "stop_clearance", clearance, allow_zero=True)
        if isinstance(n_rays, bool) or not isinstance(n_rays, int) or n_rays < 3:
            raise ConfigError(src, "stop_rays", f"expected a whole number >= 3, got {n_rays!r}")
        if radius is not None:
            _positive(src, "stop_radius", radius)
        if max_decel is not None:
            if model != "constant":
                raise ConfigError(src, "stop_decel", "only the constant model takes a deceleration")
            _positive(src, "stop_decel", abs(max_decel) if isinstance(max_decel, int | float) else max_decel)
        if reaction_time is not None:
            _positive(src, "stop_reaction", reaction_time, allow_zero=True)
        self.inner = inner
        self.spec: RobotSpec = inner.spec
        self.model = model
        self.name: str = inner.name + ("+stop" if model == "reserve" else "+stop-const")
        self.clearance = float(clearance)
        self.ray_angles = np.linspace(0.0, 2.0 * math.pi, n_rays, endpoint=False)
        self.ray_angles.flags.writeable = False  # the unit vectors below are made from them once
        self._unit = np.stack([np.cos(self.ray_angles), np.sin(self.ray_angles)], axis=-1)
        self._half_gap = math.sin(math.pi / n_rays)
        reach = float(np.max(np.hypot(*self.spec.positions.T)))
        self.radius = reach + 0.03 if radius is None else float(radius)
        self.margins = getattr(inner, "margins", None)
        self.max_decel = weakest_brake(self.spec, self.margins) if max_decel is None else abs(float(max_decel))
        self.reaction_time = None if reaction_time is None else float(reaction_time)
        self._ranges: np.ndarray | None = None
        self.last_scale = 1.0

    def __repr__(self) -> str:
        return f"StopGuard({self.inner!r}, model={self.model!r}, clearance={self.clearance})"

    def __getattr__(self, name: str) -> object:
        # The inner shield's settings (margins, box, estimator, ...) read through the guard.
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self, wheel_setpoints: np.ndarray | None = None) -> None:
        """Forget the readings and reset the inner shield: call at every episode start."""
        self._ranges = None
        self.last_scale = 1.0
        inner_reset = getattr(self.inner, "reset", None)
        if inner_reset is not None:
            inner_reset(wheel_setpoints)

    def sense(self, ranges: np.ndarray) -> None:
        """Take this period's range readings [m], one per :attr:`ray_angles` (bad ones fail safe)."""
        r = np.asarray(ranges, dtype=float)
        if r.shape != self.ray_angles.shape:
            raise ValueError(f"ranges must have shape {self.ray_angles.shape} (one per ray), got {r.shape}")
        # NaN, inf or negative: an obstacle at the robot in that direction (a new array either way).
        kernels = self._compiled()
        self._ranges = kernels.sanitized(r) if kernels else np.where(np.isfinite(r) & (r >= 0), r, 0.0)

    def _compiled(self) -> Any:
        """:mod:`shields.stop_guard_numba`, or False for the references (``KIWI_KERNELS``, no numba); chosen once."""
        kernels = self.__dict__.get("_kernels")
        if kernels is None:
            kernels = self.__dict__["_kernels"] = _kernel_module()
        return kernels

    def free_distance(self, direction: np.ndarray, curvature: float = 0.0, reach: float = math.inf) -> float:
        """Path length the body origin can go before the disk meets a reading [m] (inf: nothing within ``reach``).

        The path starts along the unit body-frame ``direction`` and bends at
        ``curvature`` ω/|v| [1/m] (a scaled twist keeps its path: it turns at the
        same rate per metre). A reading already inside the disk blocks only a
        path that heads toward it.
        """
        if self._ranges is None:
            raise RuntimeError(f"{self.name} has no range readings: call sense(ranges) every period before filter")
        kernels = self._compiled()
        if kernels:
            return float(kernels.free_distance_kernel(*self._kernel_inputs(self._ranges, direction, curvature, reach)))
        return self._free_distance_numpy(self._ranges, direction, curvature, reach)

    def _kernel_inputs(self, ranges: np.ndarray, direction: np.ndarray, curvature: float, reach: float) -> tuple:
        """The arguments of :func:`shields.stop_guard_numba.free_distance_kernel` for these readings and this path."""
        d0, d1, k, s = float(direction[0]), float(direction[1]), float(curvature), float(reach)
        return (ranges, self._unit, self.radius + self.clearance, self._half_gap, d0, d1, k, s, _ARC_STEP, _ARC_SAMPLES)

    def _free_distance_numpy(self, ranges: np.ndarray, direction: np.ndarray, curvature: float, reach: float) -> float:
        """:meth:`free_distance` in numpy: the specification of :mod:`shields.stop_guard_numba`."""
        r = np.maximum(ranges, 1e-9)  # a zero reading still has a direction
        px, py = r * self._unit[:, 0], r * self._unit[:, 1]
        width = self.radius + self.clearance + r * self._half_gap
        # In front by direction, not by rounding: a zero reading beside the path does not block it.
        toward = self._unit[:, 0] * direction[0] + self._unit[:, 1] * direction[1] > 1e-12
        if abs(curvature) * min(reach, 2.0 * float(np.max(r))) < 1e-3:
            ahead = px * direction[0] + py * direction[1]
            side = np.abs(px * direction[1] - py * direction[0])
            blocked = toward & (side < width)
            if not np.any(blocked):
                return math.inf
            room = ahead[blocked] - np.sqrt(width[blocked] ** 2 - side[blocked] ** 2)
            return max(0.0, float(np.min(room)))
        return self._free_along_arc(px, py, width, toward, direction, curvature, reach)

    def _free_along_arc(
        self,
        px: np.ndarray,
        py: np.ndarray,
        width: np.ndarray,
        toward: np.ndarray,
        direction: np.ndarray,
        curvature: float,
        reach: float,
    ) -> float:
        """First contact along a circular path, from the disk's clearance sampled every :data:`_ARC_STEP` metres."""
        horizon = min(reach, 2.0 * math.pi / abs(curvature), float(np.max(np.hypot(px, py))) + 1.0)
        s = np.linspace(0.0, horizon, max(2, min(_ARC_SAMPLES, math.ceil(horizon / _ARC_STEP) + 1)))
        th = curvature * s
        along, left = np.sin(th) / curvature, (1.0 - np.cos(th)) / curvature
        x = along * direction[0] - left * direction[1]
        y = along * direction[1] + left * direction[0]
        gap = np.hypot(x[:, None] - px[None, :], y[:, None] - py[None, :]) - width[None, :]  # (samples, readings)
        inside = gap[0] < 0
        if np.any(inside & toward):
            return 0.0
        gap = gap[:, ~inside]
        hit = gap < 0
        if not np.any(hit):
            return math.inf
        rows = np.argmax(hit, axis=0)  # first contact sample per reading (0 where none)
        cols = np.flatnonzero(hit.any(axis=0))
        j = rows[cols]
        g0, g1 = gap[j - 1, cols], gap[j, cols]
        first = s[j - 1] + (s[j] - s[j - 1]) * g0 / (g0 - g1)
        return max(0.0, float(np.min(first)))

    def scale(self, command: np.ndarray, dt: float) -> float:
        """The largest β in [0, 1] such that β q_c can stop within the free distance along its path.

        The factor includes the wheel-speed limit's λ (when q_c is past it).
        """
        c = np.asarray(command, dtype=float)
        lam = min(1.0, self._lam(c))
        return self._fit(c * lam, dt) * lam

    def _fit(self, c: np.ndarray, dt: float) -> float:
        """:meth:`scale` for a twist within the wheel-speed limit."""
        v = hypot2(float(c[0]), float(c[1]))  # the kernel's |v| on every interpreter (shields.hypot2)
        if not v > 0:
            return 1.0
        t_r = self._reaction(dt)
        if self.model == "constant":
            a = self.max_decel
            room = self.free_distance(c[:2] / v, c[2] / v, v * t_r + v * v / (2.0 * a))
            # β v t_r + (β v)² / 2a = room, solved for β v.
            reach = -t_r * a + math.sqrt((t_r * a) ** 2 + 2.0 * a * room) if math.isfinite(room) else math.inf
            return min(1.0, reach / v)
        prof = braking_profile(self.spec, c, self.margins)
        need = prof.u * v * t_r + prof.distance  # stopping distance from u c, on the grid
        room = self.free_distance(c[:2] / v, c[2] / v, float(need[-1]))
        return _largest_within(prof.u, need, room)

    def filter(
        self, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
    ) -> ShieldResult:
        """Guard the command, then the inner shield; see :class:`shields.base.Shield` (one robot).

        The current motion is checked too: when the robot already moves too fast
        to stop before what lies on *its* path (the command has turned away, but
        the robot is still heading in), the command is replaced by the current
        twist slowed to its safe speed, so the inner shield brakes along the
        motion as hard as the reserve allows.
        """
        c = np.asarray(command, dtype=float)
        if c.shape != (3,):
            raise ValueError(f"the stop guard runs one robot: command must have shape (3,), got {c.shape}")
        c0, c1, c2 = c.tolist()
        if not (math.isfinite(c0) and math.isfinite(c1) and math.isfinite(c2)):
            c = np.zeros(3)  # as every shield does: an unknown command is a stop
        guarded = self._guarded(np.asarray(twist, dtype=float), c, dt)
        if guarded is None:
            self.last_scale = 1.0
            return self.inner.filter(twist, wheel_speeds, c, dt)
        res = self.inner.filter(twist, wheel_speeds, guarded, dt)
        rep = res.report
        miss = c - res.twist
        correction = math.sqrt(miss.dot(miss))  # np.linalg.norm's floats for a vector (its sqrt of the dot)
        if int(rep.binding) == 0 or float(rep.sigma) >= 1.0:
            rep = replace(rep, binding=_STOP, binding_wheel=-1, intervened=True, correction=correction)
        else:
            rep = replace(rep, intervened=True, correction=correction)
        return ShieldResult(res.twist, res.wheel_setpoints, rep)

    def _guarded(self, q: np.ndarray, c: np.ndarray, dt: float) -> np.ndarray | None:
        """The command the inner shield gets, or None when the guard lets ``c`` pass unchanged (``c`` finite, (3,)).

        One call of :func:`shields.stop_guard_numba.guard_kernel` when numba is
        there: the floats of :meth:`_guarded_reference`, the specification.
        """
        kernels = self._compiled()
        if not kernels or self._ranges is None:  # no readings yet: the reference says so where it needs them
            return self._guarded_reference(q, c, dt)
        q0, q1, q2 = q.tolist() if q.shape == (3,) else (math.nan, math.nan, math.nan)  # NaN: not checked
        c0, c1, c2 = c.tolist()
        out = np.empty(3)
        tab, model, par = self._kernel_tables(dt)
        scale = kernels.guard_kernel(self._ranges, self._unit, tab, model, _GRID_U, par, q0, q1, q2, c0, c1, c2, out)
        if scale == math.inf:
            return None
        self.last_scale = scale
        return out

    def _kernel_tables(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The decision kernel's robot tables and its parameters (:data:`shields.stop_guard_numba.PARAMS`) at ``dt``."""
        key = (dt, self.radius, self.clearance, self.max_decel, self.reaction_time, self.inner)  # what they depend on
        cached = self.__dict__.get("_tables")
        if cached is not None and cached[0] == key:
            return cached[1]
        from shields import sigma_numba  # the kernels run, so numba is there

        t_r, a = self._reaction(dt), self.max_decel
        values = {
            "base_width": self.radius + self.clearance,
            "half_gap": self._half_gap,
            "arc_step": _ARC_STEP,
            "arc_samples": _ARC_SAMPLES,
            "creep": _CREEP,
            "still_safe": _STILL_SAFE,
            "constant": 1.0 if self.model == "constant" else 0.0,
            "decel": a,
            "reaction": t_r,
            "reaction_decel_sq": (t_r * a) ** 2,
        }
        packed = sigma_numba.pack(self.spec, self.margins)
        par = np.array([values[name] for name in self._compiled().PARAMS], dtype=float)
        tables = (packed.tab, packed.model, par)
        self.__dict__["_tables"] = (key, tables)
        return tables

    def _guarded_reference(self, q: np.ndarray, c: np.ndarray, dt: float) -> np.ndarray | None:
        """:meth:`_guarded` in Python: the specification of the decision kernel."""
        if q.shape == (3,) and np.isfinite(q).all() and hypot2(float(q[0]), float(q[1])) > _CREEP:
            q = q * min(1.0, self._lam(q))
            now = self._fit(q, dt)
            if now < _STILL_SAFE:
                self.last_scale = 0.0
                return q * now
        lam = min(1.0, self._lam(c))
        beta = self._fit(c * lam, dt)
        if beta >= 1.0:
            return None
        self.last_scale = beta
        return c * (lam * beta)

    def _lam(self, q: np.ndarray) -> float:
        """λ(q) of one twist: the compiled kernel when numba is there (the same floats as velocity_reserve)."""
        lam = self.__dict__.get("_lam_one")
        if lam is None:
            lam = self.__dict__["_lam_one"] = reserve_functions(self.spec)[0]
        return float(lam(q))

    def _reaction(self, dt: float) -> float:
        if self.reaction_time is not None:
            return self.reaction_time
        estimator = getattr(self.inner, "estimator", None)
        delay = estimator.config.command_delay if estimator is not None else 0
        return (2 + delay) * dt


def _kernel_module() -> Any:
    """:mod:`shields.stop_guard_numba`, or False for the references (``KIWI_KERNELS``, no numba)."""
    if not compiled_kernels():
        return False
    from shields import stop_guard_numba

    return stop_guard_numba


def _largest_within(u: np.ndarray, need: np.ndarray, room: float) -> float:
    """Largest β on [0, 1] with the piecewise-linear ``need(β)`` (increasing, grid ``u``) at most ``room``."""
    if need[-1] <= room:
        return 1.0
    k = int(np.argmax(need > room))  # first grid point past room; need[0] = 0 <= room
    lo, hi = need[k - 1], need[k]
    if not math.isfinite(hi):
        return float(u[k - 1])
    return float(u[k - 1] + (room - lo) / (hi - lo) * (u[k] - u[k - 1]))


def weakest_brake(spec: RobotSpec, margins: Margins | None = None) -> float:
    """The smallest translational deceleration the robot can brake with at rest, over 72 directions [m/s^2].

    The constant model's default: the largest one deceleration that holds in
    every direction at rest (not at speed, where σ is smaller).
    """
    a = np.linspace(0.0, 2.0 * math.pi, 72, endpoint=False)
    dirs = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=-1)
    sigma = np.asarray(acceleration_reserve(spec, np.zeros_like(dirs), dirs, margins), dtype=float)
    return float(np.min(sigma))


def _positive(src: str, field: str, value: object, allow_zero: bool = False) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)  # type: ignore[operator]
    if not ok:
        raise ConfigError(src, field, f"expected a finite number {'>= 0' if allow_zero else '> 0'}, got {value!r}")
