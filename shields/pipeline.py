"""A shield with its state estimator in front: what the env and a real robot run.

:class:`EstimatedShield` wraps any shield core (reserve, the constant boxes,
qp, none): each period it turns the encoder reading into the predicted state
(:class:`shields.estimator.StateEstimator`), lets the core plan from it, and
records the setpoints the core sent. It holds state, so it has ``reset()``.
"""

from __future__ import annotations

import numpy as np

from kiwi_env import mechanics
from kiwi_env.spec import RobotSpec
from shields.base import Shield, ShieldResult
from shields.estimator import EstimatorConfig, StateEstimator

__all__ = ["EstimatedShield"]


class EstimatedShield:
    """``core`` planning from the estimator's prediction instead of the raw reading.

    Args:
        core: any :class:`shields.base.Shield`.
        config: :class:`EstimatorConfig` (feedback mode, assumed delay and noise).
    """

    def __init__(self, core: Shield, config: EstimatorConfig | None = None) -> None:
        self.core = core
        self.estimator = StateEstimator(core.spec, config)
        self.name: str = core.name
        self.spec: RobotSpec = core.spec
        # Clean encoders and no delay: the prediction is the reading itself (skip the float round trip).
        cfg = self.estimator.config
        self._passthrough = self.estimator.gain == 1.0 and cfg.command_delay == 0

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
        reset = getattr(self.core, "reset", None)
        if reset is not None:
            reset()

    def filter(
        self, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
    ) -> ShieldResult:
        """One shield step from the predicted state; see :class:`shields.base.Shield`."""
        if self._passthrough:
            return self.core.filter(twist, wheel_speeds, command, dt)
        z = mechanics.wheel_speeds(self.spec, np.asarray(twist, dtype=float)) if wheel_speeds is None else wheel_speeds
        q, w = self.estimator.predict(z)
        result = self.core.filter(q, w, command, dt)
        self.estimator.commit(result.wheel_setpoints)
        return result
