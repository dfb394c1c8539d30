"""The shield protocol: what every shield takes and returns.

A shield sees only what a real robot's controller knows: its spec, the twist
its odometry reports and its wheel encoders' speeds. It never reads the
simulator. Every shield accepts a single robot (arrays of shape ``(3,)`` and
``(n,)``) or a batch (``(N, 3)`` and ``(N, n)``) and answers in kind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec

__all__ = [
    "BINDING_NAMES",
    "Shield",
    "ShieldReport",
    "ShieldResult",
    "finish",
    "one_robot_arrays",
    "result_for_one",
    "sanitize_state",
]

#: What can bind, by code: the report's ``binding`` holds the index (``stop``: the stop guard).
BINDING_NAMES: tuple[str, ...] = ("none", "wheel_speed", "slip", "tipover", "torque", "box", "stop")


@dataclass(frozen=True)
class ShieldReport:
    """What a shield did on one control step (arrays for a batch).

    Attributes:
        lam: velocity reserve λ of the command (+inf for a zero command).
        sigma: acceleration reserve σ of the requested acceleration (+inf when none asked).
        intervened: the applied twist differs from the command.
        correction: ‖q_c − q_next‖ [mixed units, as the twist].
        binding: index into :data:`BINDING_NAMES` of what limited the command.
        binding_wheel: wheel index of the binding constraint, -1 when none or box.
        state_infeasible: the current state violated a limit even at zero acceleration.
    """

    lam: np.ndarray | float
    sigma: np.ndarray | float
    intervened: np.ndarray | bool
    correction: np.ndarray | float
    binding: np.ndarray | int
    binding_wheel: np.ndarray | int
    state_infeasible: np.ndarray | bool

    @property
    def binding_name(self) -> str | list[str]:
        """The binding constraint's name(s)."""
        b = np.asarray(self.binding)
        if b.ndim == 0:
            return BINDING_NAMES[int(b)]
        return [BINDING_NAMES[int(k)] for k in b]


@dataclass(frozen=True)
class ShieldResult:
    """A shield's answer.

    Attributes:
        twist: the twist to apply q_next, (3,) or (N, 3).
        wheel_setpoints: ω_set = J q_next / r [rad/s], (n,) or (N, n).
        report: what was limited and by how much.
    """

    twist: np.ndarray
    wheel_setpoints: np.ndarray
    report: ShieldReport


@runtime_checkable
class Shield(Protocol):
    """Anything with this ``filter`` and a ``name`` can sit between a policy and the wheels."""

    name: str
    spec: RobotSpec

    def filter(
        self,
        twist: np.ndarray,
        wheel_speeds: np.ndarray | None,
        command: np.ndarray,
        dt: float,
    ) -> ShieldResult:
        """Return the twist to apply and the wheel setpoints for one control period.

        Args:
            twist: the robot's current twist from odometry, (3,) or (N, 3).
            wheel_speeds: encoder wheel speeds [rad/s], (n,) or (N, n); ``None``
                derives them from ``twist``.
            command: the commanded twist q_c, same shape as ``twist``.
            dt: the control period T [s].
        """
        ...


def sanitize_state(
    spec: RobotSpec, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Make inputs safe to compute with.

    A non-finite command becomes a zero command (stop). A non-finite twist or
    wheel speed is an unknown state: it is computed as rest and flagged in the
    returned mask, and the shields then command a stop (the zero twist, which
    lies in every robot's feasible velocity set) for that robot.

    Returns:
        (q, w, q_c, bad_state) with shapes (..., 3), (..., n), (..., 3), (...).
    """
    q = np.array(twist, dtype=float)
    qc = np.array(command, dtype=float)
    if q.shape != qc.shape or q.shape[-1:] != (3,):
        raise ValueError(f"twist and command must both have shape (3,) or (N, 3); got {q.shape} and {qc.shape}")
    if wheel_speeds is None:
        w = mechanics.wheel_speeds(spec, np.nan_to_num(q, nan=0.0, posinf=0.0, neginf=0.0))
    else:
        w = np.array(wheel_speeds, dtype=float)
        if w.shape != (*q.shape[:-1], spec.n_wheels):
            raise ValueError(f"wheel_speeds must have shape {(*q.shape[:-1], spec.n_wheels)}; got {w.shape}")
    bad = ~(np.isfinite(q).all(axis=-1) & np.isfinite(w).all(axis=-1))
    if np.any(bad):
        q = np.where(bad[..., None], 0.0, q)
        w = np.where(bad[..., None], 0.0, w)
    badc = ~np.isfinite(qc).all(axis=-1)
    if np.any(badc):
        qc = np.where(badc[..., None], 0.0, qc)
    return q, w, qc, bad


def finish(
    spec: RobotSpec,
    command: np.ndarray,
    q_next: np.ndarray,
    bad_state: np.ndarray,
    lam: np.ndarray,
    sigma: np.ndarray,
    binding: np.ndarray,
    binding_wheel: np.ndarray,
    infeasible: np.ndarray,
) -> ShieldResult:
    """Common tail of every shield: stop unknown states, compute setpoints and the report."""
    if np.any(bad_state):
        q_next = np.where(bad_state[..., None], 0.0, q_next)
        infeasible = infeasible | bad_state
    correction = np.linalg.norm(command - q_next, axis=-1)
    intervened = correction > 1e-12
    report = ShieldReport(
        lam=_unbox(lam),
        sigma=_unbox(sigma),
        intervened=_unbox(intervened),
        correction=_unbox(correction),
        binding=_unbox(np.where(intervened | infeasible, binding, 0)),
        binding_wheel=_unbox(np.where(intervened | infeasible, binding_wheel, -1)),
        state_infeasible=_unbox(infeasible),
    )
    return ShieldResult(q_next, mechanics.wheel_speeds(spec, q_next), report)


_new = object.__new__


_NO_WHEELS = np.empty(0)


def one_robot_arrays(
    n_wheels: int, twist: Any, wheel_speeds: Any, command: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(twist, wheel speeds, command) of one robot as float arrays for a compiled step; no speeds: an empty array.

    Raises:
        ValueError: a twist or command not of shape (3,), or wheel speeds not of shape (n_wheels,).
    """
    q, qc = np.asarray(twist, dtype=float), np.asarray(command, dtype=float)
    if q.shape != (3,) or qc.shape != (3,):
        raise ValueError(f"twist and command must both have shape (3,) or (N, 3); got {q.shape} and {qc.shape}")
    if wheel_speeds is None:
        return q, _NO_WHEELS, qc
    w = np.asarray(wheel_speeds, dtype=float)
    if w.shape != (n_wheels,):
        raise ValueError(f"wheel_speeds must have shape ({n_wheels},); got {w.shape}")
    return q, w, qc


def result_for_one(
    twist: np.ndarray,
    wheel_setpoints: np.ndarray,
    lam: float,
    sigma: float,
    intervened: bool,
    correction: float,
    binding: int,
    binding_wheel: int,
    state_infeasible: bool,
) -> ShieldResult:
    """A single robot's :class:`ShieldResult` from plain values, for the shields' scalar fast paths.

    Builds the frozen dataclasses without their generated ``__init__`` (which
    sets each field through ``object.__setattr__``: ~1.5 µs of a ~7 µs shield
    step). The objects are the same as ``ShieldResult(...)`` would build and
    stay frozen.
    """
    report = _new(ShieldReport)
    report.__dict__.update(
        lam=lam,
        sigma=sigma,
        intervened=intervened,
        correction=correction,
        binding=binding,
        binding_wheel=binding_wheel,
        state_infeasible=state_infeasible,
    )
    result = _new(ShieldResult)
    result.__dict__.update(twist=twist, wheel_setpoints=wheel_setpoints, report=report)
    return result


def _unbox(x: np.ndarray) -> Any:
    """Scalars for a single robot, arrays for a batch (typed Any: which one depends on the input's shape)."""
    a = np.asarray(x)
    return a.item() if a.ndim == 0 else a
