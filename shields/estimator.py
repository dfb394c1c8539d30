"""The state the shield plans from: a predictor–corrector on the wheel speeds.

A shield's setpoint does not meet the state the encoders report now: it takes
effect ``command_delay`` control periods later, when the drives have already
worked through the setpoints sent before it. Planning from the raw reading
(Nav2's ``CLOSED_LOOP``) turns encoder noise into unplanned acceleration
(0.3 rad/s on a 5 cm wheel is ≈ 0.75 m/s² at 50 Hz) and a delay into a plan made from
a stale state; planning from the last command (``OPEN_LOOP``) ignores what
really happened (a slide, a bump, a weak motor).

:class:`StateEstimator` does both: it predicts that each drive is where its
newest setpoint puts it, plus a tracking error ê (actual − setpoint), and it
corrects ê with every reading against the setpoint that reading reflects::

    residual r_k = z_k − u_{k−1−d}          (z: encoder speeds, u: setpoints sent, d: delay)
    ê_k = ê_{k−1} + K (r_k − ê_{k−1})
    prediction ω̂_k = u_{k−1} + D(ê_k)       (the speeds when u_k takes effect)

D is a deadband: errors within it are the drives' lag and the encoders' noise,
and the plan then starts exactly where the drives' next setpoint ramp starts
(the previous setpoint), so the acceleration the shield checks is the one the
drives are asked for.

K is the steady-state Kalman gain of a random-walk tracking error with
per-step spread ``tracking_noise`` seen through encoder noise ``encoder_noise``:
K = 1 with clean encoders (the prediction is then the reading plus the
setpoints still in flight, a Smith predictor), K → 0 as the noise grows
(open loop). Everything is in wheel-speed space, where the drives and the
encoders live; the twist is their least-squares image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import require
from kiwi_model.spec import RobotSpec
from shields.numba_dispatch import compiled_kernels

__all__ = ["FEEDBACK_MODES", "EstimatorConfig", "StateEstimator", "kalman_gain"]

_F8 = np.dtype(np.float64)

#: ``closed_loop``: plan from the reading (Nav2's CLOSED_LOOP); ``open_loop``: from
#: the last setpoint (Nav2's OPEN_LOOP); ``estimator``: the predictor–corrector.
FEEDBACK_MODES: tuple[str, ...] = ("estimator", "open_loop", "closed_loop")


@dataclass(frozen=True)
class EstimatorConfig:
    """How the shield estimates the state its setpoint will meet.

    Attributes:
        feedback: one of :data:`FEEDBACK_MODES`.
        command_delay: control periods between the shield's setpoint and the drives
            that the shield assumes (an integer >= 0).
        encoder_noise: standard deviation of the encoder speed noise the shield
            assumes [rad/s] (>= 0); sets the correction gain.
        tracking_noise: per-period spread of the drives' tracking error [rad/s]
            (> 0); how fast the estimator believes reality can leave the plan.
        deadband: tracking errors up to this size are the drives' lag and the
            encoders' noise [rad/s] (>= 0): the plan starts from the setpoint, and
            only the part of the estimated error beyond it moves the plan (a slide,
            a bump, a motor that cannot follow). ``estimator`` mode only.
    """

    feedback: str = "open_loop"
    command_delay: int = 0
    encoder_noise: float = 0.0
    tracking_noise: float = 0.1
    deadband: float = 0.5

    def __post_init__(self) -> None:
        require(
            self.feedback in FEEDBACK_MODES,
            "feedback",
            f"unknown feedback mode {self.feedback!r}; choose one of: {', '.join(FEEDBACK_MODES)}",
        )
        require(
            isinstance(self.command_delay, int) and not isinstance(self.command_delay, bool),
            "command_delay",
            f"must be a whole number of control periods, got {self.command_delay!r}",
        )
        require(0 <= self.command_delay <= 50, "command_delay", f"must be 0..50 periods, got {self.command_delay}")
        require(
            math.isfinite(self.encoder_noise) and self.encoder_noise >= 0,
            "encoder_noise",
            f"must be a finite number >= 0 rad/s, got {self.encoder_noise}",
        )
        require(
            math.isfinite(self.deadband) and self.deadband >= 0,
            "deadband",
            f"must be a finite number >= 0 rad/s, got {self.deadband}",
        )
        require(
            math.isfinite(self.tracking_noise) and self.tracking_noise > 0,
            "tracking_noise",
            f"must be a finite number > 0 rad/s, got {self.tracking_noise}",
        )

    @property
    def gain(self) -> float:
        """The correction gain K in [0, 1] this configuration implies."""
        if self.feedback == "closed_loop":
            return 1.0
        if self.feedback == "open_loop":
            return 0.0
        return kalman_gain(self.tracking_noise, self.encoder_noise)


def kalman_gain(process_std: float, measurement_std: float) -> float:
    """Steady-state Kalman gain of a random walk (spread ``process_std`` a step) measured with ``measurement_std``."""
    q, r = process_std**2, measurement_std**2
    if r == 0.0:
        return 1.0
    # The prior variance P of the steady state solves P = P r / (P + r) + q, i.e. P² = q P + q r.
    p = 0.5 * (q + math.sqrt(q * q + 4.0 * q * r))
    return p / (p + r)


class StateEstimator:
    """Predicts the wheel speeds (and twist) at which the next setpoint takes effect.

    Call :meth:`predict` with each reading before the shield plans, then
    :meth:`commit` with the setpoints the shield sent; :meth:`reset` at the
    start of an episode. Works for one robot (arrays ``(n,)``) or a batch
    (``(N, n)``), whatever the first reading's shape is.

    One robot's float64 readings and setpoints run through compiled kernels
    (:mod:`shields.estimator_numba`) when :func:`shields.numba_dispatch.compiled_kernels`
    allows them (read at the first :meth:`predict`); everything else, and
    ``KIWI_KERNELS=reference``, runs the numpy code here, which is the
    specification. Both keep the same state and give the same floats.

    Args:
        spec: the robot (the least-squares twist of the wheel speeds).
        config: :class:`EstimatorConfig`.
    """

    def __init__(self, spec: RobotSpec, config: EstimatorConfig | None = None) -> None:
        self.spec = spec
        self.config = config or EstimatorConfig()
        self._gain = self.config.gain
        self._band = self.config.deadband if self.config.feedback == "estimator" else 0.0
        self._one = (spec.n_wheels,)  # the shape the kernels take
        # What the kernels read besides the state: K, the deadband, r and J⁺ (3, n) row by row.
        pinv = np.asarray(spec.jacobian_pinv, dtype=float).ravel()
        self._params = np.concatenate([[self._gain, self._band, spec.wheel_radius], pinv])
        self._kernels: Any = None  # shields.estimator_numba, False for the reference (None: not chosen yet)
        self._state: np.ndarray | None = None  # see _start
        self._head = 0
        self._one_state = False  # whether the state is one robot's, what the kernels take
        self.reset()

    @property
    def gain(self) -> float:
        """The correction gain K in [0, 1] (:attr:`EstimatorConfig.gain`)."""
        return self._gain

    def reset(self, wheel_setpoints: np.ndarray | None = None) -> None:
        """Forget everything and start over.

        Args:
            wheel_setpoints: what the drives hold now, if known (a base at rest:
                zeros) [rad/s]. Without it the first reading stands in for them,
                and its noise becomes part of the first plan.
        """
        u, kernels, one = wheel_setpoints, self._kernels, self._one
        # One robot's state kept and one robot's float64 setpoints: the kernel rewrites the state in place.
        if (
            kernels
            and self._one_state
            and type(u) is np.ndarray
            and u.shape == one
            and u.dtype is _F8
            and kernels.start_one(u, self._state)
        ):
            self._head = 0
            return
        self._state = None
        self._head = 0
        self._one_state = False
        if wheel_setpoints is not None:
            u = np.asarray(wheel_setpoints, dtype=float)
            if u.shape[-1:] != one or not np.isfinite(u).all():
                raise ValueError(f"wheel_setpoints must be finite with shape (..., {self.spec.n_wheels}); got {u!r}")
            self._start(u)

    def _start(self, u: np.ndarray) -> np.ndarray:
        """The drives hold ``u``, and every setpoint in flight is ``u``: the new state.

        The state is one array (2 + d + 1, ..., n), d the command delay: row 0
        the newest setpoints sent, row 1 the tracking error ê, then the ring of
        setpoints in flight, the oldest in its row ``_head``: the one the next
        reading reflects.
        """
        state = np.empty((3 + self.config.command_delay, *u.shape))
        state[0], state[1], state[2:] = u, 0.0, u
        self._state, self._head, self._one_state = state, 0, u.shape == self._one
        return state

    def predict(self, wheel_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(twist, wheel speeds) the shield should plan from, given this period's encoder reading.

        A non-finite reading is passed through untouched (the shields stop on it)
        and leaves the estimate as it was.
        """
        kernels = self._kernels
        if kernels is None:
            kernels = self._choose_kernels()
        z, one = wheel_speeds, self._one
        # One robot's float64 reading on one robot's state: the kernel (it turns down a non-finite reading).
        if kernels and self._takes_one(z):
            w, q = np.empty(one), np.empty(3)
            if kernels.predict_one(z, self._state, self._head, self._params, w, q):
                return q, w
        return self._predict_reference(wheel_speeds)

    def _predict_reference(self, wheel_speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` in numpy, for any leading axes: the specification of the compiled kernel."""
        z = np.asarray(wheel_speeds, dtype=float)
        if not np.isfinite(z).all():
            return mechanics.twist_from_wheel_speeds(self.spec, z), z
        state = self._state
        if state is None or state.shape[1:] != z.shape:
            # No setpoint sent yet: the drives hold the reading (the setpoints in flight are it).
            state = self._start(z)
        last, err, ring = state[0], state[1], state[2:]
        if self._gain == 0.0:  # open loop: the plan starts where the drives' next ramp starts, whatever z says
            w = last + 0.0  # a copy (and the +0.0 the corrector's sum would give)
            return mechanics.twist_from_wheel_speeds(self.spec, w), w
        reflected = ring[self._head]  # the setpoint the drives were working on when z was read
        err[...] = err + self._gain * ((z - reflected) - err)
        band = self._band
        shift = err if band == 0.0 else np.sign(err) * np.maximum(np.abs(err) - band, 0.0)
        w = last + shift
        return mechanics.twist_from_wheel_speeds(self.spec, w), w

    def commit(self, wheel_setpoints: np.ndarray) -> None:
        """Record the setpoints the shield sent this period."""
        u, kernels = wheel_setpoints, self._kernels
        if kernels and self._takes_one(u):
            if kernels.commit_one(u, self._state, self._head):
                self._advance_head()
            return
        self._commit_reference(wheel_setpoints)

    def _commit_reference(self, wheel_setpoints: np.ndarray) -> None:
        """:meth:`commit` in numpy, for any leading axes: the specification of the compiled kernel."""
        u = np.asarray(wheel_setpoints, dtype=float)
        state = self._state
        if state is None or not np.isfinite(u).all():
            return
        if state.shape[1:] != u.shape:  # setpoints for another batch than the state's: the drives hold them
            self._start(u)
            return
        state[0] = u
        state[2 + self._head] = u  # the newest takes the oldest's row: the next reading reflects the one after it
        self._advance_head()

    def _takes_one(self, x: object) -> bool:
        """Whether ``x`` is one robot's float64 vector and the state one robot's: what the one-robot kernels take."""
        return self._one_state and type(x) is np.ndarray and x.shape == self._one and x.dtype is _F8

    def _advance_head(self) -> None:
        """After a commit: the ring's next row holds the setpoint the next reading reflects."""
        self._head = (self._head + 1) % (self.config.command_delay + 1)

    def _choose_kernels(self) -> Any:
        """The compiled kernels' module, or False for the reference (``KIWI_KERNELS=reference``, no numba)."""
        if compiled_kernels():
            from shields import estimator_numba

            self._kernels = estimator_numba
        else:
            self._kernels = False
        return self._kernels
