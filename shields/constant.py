"""Constant per-axis limits (what Nav2, DWB and MPPI "Omni" users configure) and the raw base.

:class:`ConstantLimitShield` follows Nav2's velocity smoother: each body axis
has its own bounds ``min_velocity`` <= v <= ``max_velocity`` (a robot may be
allowed slower backwards), ``max_accel`` while its speed grows and
``max_decel`` while it shrinks or crosses zero, and is clipped on its own (or,
with ``scale_velocities``, all axes are scaled together so the direction is
kept); an axis slower than its ``deadband_velocity`` is sent as 0. Nav2's
params files are read and written by :mod:`shields.nav2`. Two presets are
derived from any spec:

* :func:`safe_box`: the largest box, one scale s on both the velocity shape
  (the per-axis top speeds) and the acceleration shape (the per-axis
  acceleration limits at rest), such that every twist and every acceleration
  inside it is feasible at every twist inside it. Method: velocity corners are
  checked exactly (the velocity set is a convex polytope, so its corners
  suffice); accelerations are checked at the 8 corners of the acceleration box
  (for a fixed twist the feasible accelerations are a convex polytope too) at
  every twist of a ``grid``³ lattice over the velocity box, corners included;
  s is found by bisection and then shrunk by ``margin`` for what lies between
  lattice points.
* :func:`datasheet_box`: top speed r Ω_max along the best axis for both linear
  axes, acceleration from the motors' peak torque alone (weight shared
  equally, no slip check, no load transfer). Fast, and on a tall robot it
  slips and tips.

Every shield ends with what the base's firmware does: each wheel setpoint is
clipped to ±Ω_max on its own.

The numpy steps here are the specification; one robot and batches run their
compiled kernels (:mod:`shields.constant_numba`, the same floats, the λ and σ
of the report included) when numba is there and ``KIWI_KERNELS`` does not ask
for the reference (:mod:`shields.numba_dispatch`). The kernels know mirrored
boxes only (:attr:`LimitBox.symmetric`, both presets): a one-sided box or a
deadband runs the numpy steps.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from numbers import Real
from typing import Any

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import require
from kiwi_model.spec import RobotSpec
from shields.base import BINDING_NAMES, ShieldResult, finish, sanitize_state
from shields.numba_dispatch import compiled_kernels
from shields.reserve import acceleration_reserve, constraint_values, velocity_reserve

__all__ = ["ConstantLimitShield", "LimitBox", "NoShield", "axis_maxima", "datasheet_box", "safe_box"]

_BOX, _WHEEL_SPEED = BINDING_NAMES.index("box"), BINDING_NAMES.index("wheel_speed")
_AXES = np.eye(3)


_Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class LimitBox:
    """Per-axis constant limits, as Nav2's velocity smoother takes them.

    Velocities are signed bounds, ``min_velocity[k] <= v_k <= max_velocity[k]``
    (Nav2's convention: ``min_velocity`` is at most 0, so a robot may be
    allowed slower backwards); the accelerations are magnitudes.
    ``max_decel`` may be given with either sign, every axis the same: Nav2
    writes it negative, a magnitude is positive; the box keeps the magnitude.

    Attributes:
        max_velocity: upper bounds (v_x, v_y, ω), each >= 0 [m/s, m/s, rad/s].
        max_accel: speeding up (v̇_x, v̇_y, α), each > 0 [m/s^2, m/s^2, rad/s^2].
        max_decel: slowing down (|v| shrinking, or crossing zero), same units, kept as magnitudes.
        min_velocity: lower bounds, each <= 0, same units as ``max_velocity``;
            None (the default) mirrors ``max_velocity``.
        deadband_velocity: an axis whose smoothed velocity is below this in
            magnitude is sent as 0 (Nav2's deadband), each >= 0; default none.
    """

    max_velocity: _Vec3
    max_accel: _Vec3
    max_decel: _Vec3
    min_velocity: _Vec3 | None = None
    deadband_velocity: _Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("max_velocity", "min_velocity", "max_accel", "max_decel", "deadband_velocity"):
            vals = getattr(self, name)
            if vals is not None:
                require(len(vals) == 3, name, f"needs 3 values [x, y, theta], got {len(vals)}")
                finite = all(isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v) for v in vals)
                require(finite, name, f"every value must be a finite number, got {list(vals)}")
        _signs("max_velocity", self.max_velocity, lambda v: v >= 0, ">= 0")
        _signs("max_accel", self.max_accel, lambda v: v > 0, "> 0")
        dec = self.max_decel
        if all(v < 0 for v in dec):  # Nav2's sign: keep the magnitude
            object.__setattr__(self, "max_decel", tuple(-v for v in dec))
        _signs("max_decel", self.max_decel, lambda v: v > 0, "negative (as Nav2 writes it) or every value > 0, none 0")
        if self.min_velocity is None:
            object.__setattr__(self, "min_velocity", tuple(-v for v in self.max_velocity))
        _signs("min_velocity", self.lower_velocity, lambda v: v <= 0, "<= 0 (a lower bound)")
        _signs("deadband_velocity", self.deadband_velocity, lambda v: v >= 0, ">= 0")

    @property
    def lower_velocity(self) -> _Vec3:
        """``min_velocity``, never None (the mirror of ``max_velocity`` unless given)."""
        if self.min_velocity is None:
            return (-self.max_velocity[0], -self.max_velocity[1], -self.max_velocity[2])
        return self.min_velocity

    @property
    def symmetric(self) -> bool:
        """Each lower bound is minus its upper bound, each upper bound > 0, no deadband: what the kernels run."""
        mirrored = all(lo == -hi and hi > 0 for lo, hi in zip(self.lower_velocity, self.max_velocity, strict=True))
        return mirrored and not any(self.deadband_velocity)

    def scaled(self, s: float) -> LimitBox:
        """The same box with every velocity and acceleration limit times ``s`` (the deadband kept)."""
        return LimitBox(
            tuple(s * v for v in self.max_velocity),  # type: ignore[arg-type]
            tuple(s * v for v in self.max_accel),  # type: ignore[arg-type]
            tuple(s * v for v in self.max_decel),  # type: ignore[arg-type]
            tuple(s * v for v in self.lower_velocity),  # type: ignore[arg-type]
            self.deadband_velocity,
        )


def _signs(name: str, vals: _Vec3, ok: Callable[[float], bool], rule: str) -> None:
    """Refuse ``vals`` unless ``ok`` holds for every value (``rule`` says it in words)."""
    require(all(ok(v) for v in vals), name, f"every value must be {rule}, got {list(vals)}")


def axis_maxima(spec: RobotSpec) -> np.ndarray:
    """Top speed along each body axis alone, λ(e_k) [m/s, m/s, rad/s]."""
    return np.asarray(velocity_reserve(spec, _AXES), dtype=float)


def _rest_accel_shape(spec: RobotSpec) -> np.ndarray:
    """Per-axis acceleration limit at rest, the weaker of the two signs."""
    zeros = np.zeros((6, 3))
    dirs = np.vstack([_AXES, -_AXES])
    sig = np.asarray(acceleration_reserve(spec, zeros, dirs), dtype=float)
    return np.minimum(sig[:3], sig[3:])


def _corners(box: np.ndarray) -> np.ndarray:
    return np.array(list(itertools.product(*[(-b, b) for b in box])), dtype=float)


def _worst_sigma(spec: RobotSpec, vbox: np.ndarray, abox: np.ndarray, grid: int) -> float:
    """min σ(q, ξ) over a grid of twists in ``vbox`` and the corners ξ of ``abox``."""
    axis = np.linspace(-1.0, 1.0, grid)
    q = np.array(list(itertools.product(axis, axis, axis))) * vbox
    xi = _corners(abox)
    qq = np.repeat(q, len(xi), axis=0)
    xx = np.tile(xi, (len(q), 1))
    return float(np.min(acceleration_reserve(spec, qq, xx)))


@functools.lru_cache(maxsize=64)
def safe_box(spec: RobotSpec, grid: int = 9, margin: float = 0.98) -> LimitBox:
    """The largest uniformly scaled box that never slips, tips or overloads (see module doc).

    Kept per robot (a spec hashes by its fields: every env loads its robot anew), grid and margin.
    """
    vshape, ashape = axis_maxima(spec), _rest_accel_shape(spec)
    s_hi = float(np.min(velocity_reserve(spec, _corners(vshape))))
    if _worst_sigma(spec, s_hi * vshape, s_hi * ashape, grid) >= 1.0:
        s = s_hi
    else:
        lo, hi = 0.0, s_hi
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if _worst_sigma(spec, mid * vshape, mid * ashape, grid) >= 1.0:
                lo = mid
            else:
                hi = mid
        s = lo
    s *= margin
    v, a = (float(x) for x in s * vshape), [float(x) for x in s * ashape]
    return LimitBox(tuple(v), tuple(a), tuple(a))  # type: ignore[arg-type]


def datasheet_box(spec: RobotSpec) -> LimitBox:
    """Data-sheet limits: best-axis top speed, peak-torque acceleration, equal loads, no slip check."""
    vmax = axis_maxima(spec)
    v_lin = float(max(vmax[0], vmax[1]))
    n = spec.n_wheels
    g0, g1 = constraint_values(spec, np.zeros((6, 3)), np.vstack([_AXES, -_AXES]))
    torque = slice(3 * n, 5 * n)  # only the torque rows: no slip, no tipover
    with np.errstate(divide="ignore"):
        ratio = np.where(g1[:, torque] > 0, -g0[:, torque] / np.where(g1[:, torque] > 0, g1[:, torque], 1), np.inf)
    acc = ratio.min(axis=1)
    acc = np.minimum(acc[:3], acc[3:])
    a_lin, a_yaw = float(max(acc[0], acc[1])), float(acc[2])
    return LimitBox((v_lin, v_lin, float(vmax[2])), (a_lin, a_lin, a_yaw), (a_lin, a_lin, a_yaw))


def _clip_wheels(spec: RobotSpec, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The base firmware: each wheel setpoint clipped to ±Ω_max; returns (twist, clipped?)."""
    w = mechanics.wheel_speeds(spec, q)
    lim = spec.motor.max_speed
    clipped = (np.abs(w) > lim).any(axis=-1)
    if not np.any(clipped):
        return q, clipped
    # Row-wise choice, so a batch matches the same robots taken one at a time.
    return np.where(clipped[..., None], mechanics.twist_from_wheel_speeds(spec, np.clip(w, -lim, lim)), q), clipped


_Step = Callable[[np.ndarray, np.ndarray | None, np.ndarray, float], ShieldResult]


def _report_reserves(spec: RobotSpec, q: np.ndarray, w: np.ndarray, qc: np.ndarray, dt: float) -> tuple:
    """λ and σ of the raw command, for the report only (these shields do not use them)."""
    lam = np.asarray(velocity_reserve(spec, qc))
    q_t = qc * np.minimum(1.0, lam)[..., None]
    sigma = np.asarray(acceleration_reserve(spec, q, (q_t - q) / dt, wheel_speeds=w))
    return lam, sigma


class ConstantLimitShield:
    """Nav2-style per-axis limits (see module doc).

    Args:
        spec: the robot (for wheel setpoints and the firmware's wheel clip).
        box: the limits.
        scale_velocities: scale all axes together (keeps the direction) instead
            of clipping each axis on its own.
        name: shown in reports.
    """

    def __init__(self, spec: RobotSpec, box: LimitBox, scale_velocities: bool = False, name: str = "constant") -> None:
        self.spec = spec
        self.box = box
        self.scale_velocities = scale_velocities
        self.name = name
        self._vmax = np.asarray(box.max_velocity)
        self._vmin = np.asarray(box.lower_velocity)
        self._vback = np.abs(self._vmin)  # |min|, not -min: a 0 bound must stay +0 (x / -0 is -inf)
        self._amax = np.asarray(box.max_accel)
        self._dmax = np.asarray(box.max_decel)
        self._deadband = np.asarray(box.deadband_velocity) if any(box.deadband_velocity) else None

    def __repr__(self) -> str:
        return f"ConstantLimitShield({self.name}, {self.box}, scale_velocities={self.scale_velocities})"

    def filter(
        self,
        twist: np.ndarray,
        wheel_speeds: np.ndarray | None,
        command: np.ndarray,
        dt: float,
    ) -> ShieldResult:
        """One smoother step; see :class:`shields.base.Shield`."""
        # The path choice inline, ndarray.ndim read directly: a call and np.ndim cost ~0.1 µs each here.
        nd_q = twist.ndim if type(twist) is np.ndarray else np.ndim(twist)
        nd_c = command.ndim if type(command) is np.ndarray else np.ndim(command)
        paths = self.__dict__.get("_paths") or self._choose_paths()
        return paths[0 if nd_q == 1 and nd_c == 1 else 1](twist, wheel_speeds, command, dt)

    def _kernel_tables(self) -> tuple[Any, np.ndarray] | None:
        """(packed robot, box parameters) the compiled steps take, or None where the numpy steps run.

        The kernels know mirrored bounds only: a one-sided box or a deadband runs the numpy steps.
        """
        if not (compiled_kernels() and self.box.symmetric):
            return None
        from shields import constant_numba, sigma_numba

        packed = sigma_numba.pack(self.spec)  # the report's λ and σ: the exact boundary
        return packed, constant_numba.box_params(self._vmax, self._amax, self._dmax, self.scale_velocities)

    def _choose_paths(self) -> tuple[_Step, _Step]:
        tables = self._kernel_tables()
        if tables is not None:
            from shields import constant_numba

            paths: tuple[_Step, _Step] = (
                partial(constant_numba.box_one, *tables),
                partial(constant_numba.box_batch, *tables),
            )
        else:
            paths = (self._filter_numpy, self._filter_numpy)
        self.__dict__["_paths"] = paths
        return paths

    def _target(self, qc: np.ndarray) -> np.ndarray:
        """The command inside the velocity bounds: clipped per axis, or scaled as a whole (``scale_velocities``)."""
        if not self.scale_velocities:
            return np.clip(qc, self._vmin, self._vmax)
        bound = np.where(qc >= 0, self._vmax, self._vback)
        with np.errstate(divide="ignore", invalid="ignore"):  # a zero bound: only 0 fits that way
            over = np.max(np.where(qc == 0, 0.0, np.abs(qc) / bound), axis=-1, keepdims=True)
        return qc / np.maximum(1.0, over)

    def _filter_numpy(
        self, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
    ) -> ShieldResult:
        """The reference step (batched numpy), for one robot or many."""
        spec = self.spec
        q, w, qc, bad = sanitize_state(spec, twist, wheel_speeds, command)
        lam, sigma = _report_reserves(spec, q, w, qc, dt)
        target = self._target(qc)
        dv = target - q
        speeding_up = (q * target >= 0) & (np.abs(target) >= np.abs(q))
        allowed = np.where(speeding_up, self._amax, self._dmax) * dt
        if self.scale_velocities:
            # allowed / |dv| is only taken where |dv| > allowed (np.where evaluates both sides: a subnormal
            # |dv| elsewhere overflows harmlessly)
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                eta = np.min(np.where(np.abs(dv) > allowed, allowed / np.abs(dv), 1.0), axis=-1, keepdims=True)
            dv = dv * eta
        else:
            dv = np.clip(dv, -allowed, allowed)
        smoothed = q + dv
        sent = smoothed if self._deadband is None else np.where(np.abs(smoothed) < self._deadband, 0.0, smoothed)
        q_next, clipped = _clip_wheels(spec, sent)
        boxed = np.any(np.abs(target - qc) > 1e-12, axis=-1) | np.any(np.abs(dv - (target - q)) > 1e-12, axis=-1)
        if self._deadband is not None:
            boxed = boxed | np.any(sent != smoothed, axis=-1)
        binding = np.where(clipped, _WHEEL_SPEED, np.where(boxed, _BOX, 0))
        wheel = np.where(clipped, np.argmax(np.abs(mechanics.wheel_speeds(spec, sent)), axis=-1), -1)
        infeasible = np.zeros(q.shape[:-1], dtype=bool)
        return finish(spec, qc, q_next, bad, lam, sigma, binding, wheel, infeasible)


class NoShield:
    """What a raw base does: the command goes to the wheels, each clipped at ±Ω_max."""

    name = "none"

    def __init__(self, spec: RobotSpec) -> None:
        self.spec = spec

    def __repr__(self) -> str:
        return f"NoShield({self.spec.name or 'robot'})"

    def filter(
        self,
        twist: np.ndarray,
        wheel_speeds: np.ndarray | None,
        command: np.ndarray,
        dt: float,
    ) -> ShieldResult:
        """Pass the command through the firmware's wheel clip; see :class:`shields.base.Shield`."""
        # The path choice inline, ndarray.ndim read directly: a call and np.ndim cost ~0.1 µs each here.
        nd_q = twist.ndim if type(twist) is np.ndarray else np.ndim(twist)
        nd_c = command.ndim if type(command) is np.ndarray else np.ndim(command)
        paths = self.__dict__.get("_paths") or self._choose_paths()
        return paths[0 if nd_q == 1 and nd_c == 1 else 1](twist, wheel_speeds, command, dt)

    def _kernel_tables(self) -> tuple[Any] | None:
        """(packed robot,) the compiled steps take, or None where the numpy steps run."""
        if not compiled_kernels():
            return None
        from shields import sigma_numba

        return (sigma_numba.pack(self.spec),)  # the report's λ and σ: the exact boundary

    def _choose_paths(self) -> tuple[_Step, _Step]:
        tables = self._kernel_tables()
        if tables is not None:
            from shields import constant_numba

            paths: tuple[_Step, _Step] = (
                partial(constant_numba.none_one, *tables),
                partial(constant_numba.none_batch, *tables),
            )
        else:
            paths = (self._filter_numpy, self._filter_numpy)
        self.__dict__["_paths"] = paths
        return paths

    def _filter_numpy(
        self, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
    ) -> ShieldResult:
        """The reference step (batched numpy), for one robot or many."""
        spec = self.spec
        q, w, qc, bad = sanitize_state(spec, twist, wheel_speeds, command)
        lam, sigma = _report_reserves(spec, q, w, qc, dt)
        q_next, clipped = _clip_wheels(spec, qc)
        wheel = np.where(clipped, np.argmax(np.abs(mechanics.wheel_speeds(spec, qc)), axis=-1), -1)
        binding = np.where(clipped, _WHEEL_SPEED, 0)
        infeasible = np.zeros(q.shape[:-1], dtype=bool)
        return finish(spec, qc, q_next, bad, lam, sigma, binding, wheel, infeasible)
