"""A shield with its state estimator in front: what the env and a real robot run.

:class:`EstimatedShield` wraps any shield core (reserve, the constant boxes,
qp, none): each period it turns the encoder reading into the predicted state
(:class:`shields.estimator.StateEstimator`), lets the core plan from it, and
records the setpoints the core sent. It holds state, so it has ``reset()``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import ConfigError
from kiwi_model.spec import RobotSpec
from shields.base import Shield, ShieldResult, result_for_one
from shields.constant import ConstantLimitShield, NoShield
from shields.estimator import EstimatorConfig, StateEstimator
from shields.numba_dispatch import compiled_kernels
from shields.reserve import ReserveShield, reserve_functions, velocity_reserve

__all__ = ["EstimatedShield"]

_F8 = np.dtype(np.float64)


def _is_vec3(x: object) -> bool:
    """Whether ``x`` is one robot's float64 twist, what the kernels take."""
    return type(x) is np.ndarray and x.shape == (3,) and x.dtype is _F8


class EstimatedShield:
    """``core`` planning from the estimator's prediction instead of the raw reading.

    Args:
        core: any :class:`shields.base.Shield`.
        config: :class:`EstimatorConfig` (feedback mode, assumed delay and noise).
    """

    def __init__(self, core: Shield, config: EstimatorConfig | None = None, max_jerk: float | None = None) -> None:
        if max_jerk is not None and not (math.isfinite(max_jerk) and max_jerk > 0):
            raise ConfigError("shield", "max_jerk", f"must be a finite number > 0 m/s^3 (or none), got {max_jerk!r}")
        self.core = core
        self.estimator = StateEstimator(core.spec, config)
        self.name: str = core.name
        self.spec: RobotSpec = core.spec
        self.max_jerk = max_jerk
        # α's limit: the same rim jerk at the mean wheel distance.
        reach = float(np.mean(np.hypot(*core.spec.positions.T)))
        self._jerk = None if max_jerk is None else np.array([max_jerk, max_jerk, max_jerk / reach])
        self._accel = np.zeros(3)
        # Clean encoders, no delay, no jerk limit: the prediction is the reading itself (skip the float round trip).
        cfg = self.estimator.config
        self._passthrough = self.estimator.gain == 1.0 and cfg.command_delay == 0 and max_jerk is None
        # The jerk limit's compiled kernels and λ for one robot (chosen at the first limited step; None: not yet).
        self._kernels: Any = None
        self._lam: Callable[[np.ndarray], float] | None = None
        # The one-call step (shields.pipeline_numba) and its core's tables; None: not chosen yet, False: none.
        self._fused: Any = None

    def __repr__(self) -> str:
        return f"EstimatedShield({self.core!r}, {self.estimator.config})"

    def __getattr__(self, name: str) -> object:
        # The core's own settings (margins, box, ...) read through the wrapper.
        if name == "core":
            raise AttributeError(name)
        return getattr(self.core, name)

    def reset(self, wheel_setpoints: np.ndarray | None = None) -> None:
        """Forget the estimate (and the core's memory, if it has any): call at every episode start.

        Args:
            wheel_setpoints: what the drives hold now, if known (zeros for a base at rest).
        """
        self.estimator.reset(wheel_setpoints)
        self._accel = np.zeros(3)
        reset = getattr(self.core, "reset", None)
        if reset is not None:
            reset()

    def filter(
        self, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
    ) -> ShieldResult:
        """One shield step from the predicted state; see :class:`shields.base.Shield`."""
        if self._passthrough:
            return self.core.filter(twist, wheel_speeds, command, dt)
        fused = self._fused
        if fused is None:
            fused = self._choose_fused()
        # A core whose filter was replaced on the instance (a recorder, a test's spy) is called as it is.
        if fused and wheel_speeds is not None and "filter" not in self.core.__dict__:
            result = self._fused_step(fused, wheel_speeds, command, dt)
            if result is not None:
                return result
        z = mechanics.wheel_speeds(self.spec, np.asarray(twist, dtype=float)) if wheel_speeds is None else wheel_speeds
        q, w = self.estimator.predict(z)
        if self._jerk is not None:
            command = self._limit_jerk(q, command, dt)
        result = self.core.filter(q, w, command, dt)
        self.estimator.commit(result.wheel_setpoints)
        if self._jerk is not None:
            self._remember_accel(result.twist, q, dt)
        return result

    def _choose_fused(self) -> Any:
        """The one-call step for a plain core with the compiled kernels, else False.

        For a reserve core (its line saturation), a constant box whose bounds
        the kernels know (mirrored, no deadband) and no shield. Not for a jerk
        limit (it moves the command between the prediction and the core), the
        reserve shield's axis saturation (it moves the command in Python) or a
        subclass of a core (it may filter otherwise).
        """
        core = self.core
        fused: Any = False
        if self._jerk is None and compiled_kernels():
            from shields import pipeline_numba, sigma_numba

            exact = type(core) in (ReserveShield, ConstantLimitShield, NoShield)  # a subclass may filter otherwise
            if exact and isinstance(core, ReserveShield) and core.saturation == "line":
                packed = sigma_numba.pack(core.spec, core.margins)
                before: tuple = (packed.tab, packed.model)
                fused = (pipeline_numba.reserve_step, before, (core.end_hold, core.recovery == "brake"))
            elif exact and isinstance(core, ConstantLimitShield | NoShield):
                tables = core._kernel_tables()  # what the core's own compiled step takes, if it has one
                if tables is not None:
                    packed, box = tables[0], tables[1:]
                    kernel = pipeline_numba.box_step if box else pipeline_numba.none_step
                    fused = (kernel, (packed.tab, packed.model, *box), ())
            if fused:
                fused += (np.empty(packed.n), np.empty(3))  # the predicted wheel speeds and twist: scratch
        self._fused = fused
        return fused

    def _fused_step(self, fused: tuple, wheel_speeds: Any, command: Any, dt: float) -> ShieldResult | None:
        """The period in one compiled call (the same floats as the three), or None where it does not apply.

        It applies to one robot's float64 reading on one robot's estimator state and
        a command of shape (3,); None leaves everything as it was, for the usual path.
        """
        est, z = self.estimator, wheel_speeds
        if not est._takes_one(z):
            return None
        qc = np.asarray(command, dtype=float)
        if qc.shape != (3,):
            return None
        kernel, before, after, w, q = fused  # the core's arguments around the command; w, q: the kernel's scratch
        out = np.empty(3 + z.shape[0])  # the result's twist and setpoints are views of it: a new one each period
        ok, committed, lam, sigma, corr, binding, wheel, infeasible, intervened = kernel(
            z, est._state, est._head, est._params, *before, qc, float(dt), *after, w, q, out
        )
        if not ok:
            return None
        if committed:
            est._advance_head()
        return result_for_one(out[:3], out[3:], lam, sigma, intervened, corr, binding, wheel, infeasible)

    def _limit_jerk(self, q: np.ndarray, command: np.ndarray, dt: float) -> np.ndarray:
        """:meth:`_jerk_limited` where ``q`` is finite, else the command as it is (one robot's twists compiled)."""
        kernels = self._kernels
        if kernels is None:
            kernels = self._choose_kernels()
        c = command
        if kernels and _is_vec3(q) and _is_vec3(c) and self._accel.shape == (3,) and self._lam is not None:
            out = np.empty(3)
            return out if kernels.jerk_one(q, c, self._lam(c), self._accel, self._jerk, dt, out) else c
        if np.isfinite(q).all():
            return self._jerk_limited(q, np.asarray(command, dtype=float), dt)
        return command

    def _remember_accel(self, twist: np.ndarray, q: np.ndarray, dt: float) -> None:
        """The acceleration applied this period, (q_next − q) / T, which bounds the next one's change."""
        if self._kernels and _is_vec3(twist) and _is_vec3(q) and self._accel.shape == (3,):
            self._kernels.accel_one(twist, q, dt, self._accel)  # in place: _accel is this object's own
        else:
            self._accel = (twist - q) / dt

    def _choose_kernels(self) -> Any:
        """shields.estimator_numba and the compiled λ, or False for the reference (``KIWI_KERNELS``, no numba)."""
        if compiled_kernels():
            from shields import estimator_numba

            self._kernels, self._lam = estimator_numba, reserve_functions(self.spec)[0]
        else:
            self._kernels = False
        return self._kernels

    def _jerk_limited(self, q: np.ndarray, command: np.ndarray, dt: float) -> np.ndarray:
        """The command moved so its acceleration differs from the last one by at most ``max_jerk`` T per axis."""
        if not np.isfinite(command).all() or self._jerk is None:
            return command  # the core stops on a non-finite command
        lam = np.asarray(velocity_reserve(self.spec, command))
        target = command * np.minimum(1.0, lam)[..., None]
        step = np.clip((target - q) / dt - self._accel, -self._jerk * dt, self._jerk * dt)
        return q + dt * (self._accel + step)
