"""The velocity and acceleration reserve multipliers λ and σ, and the reserve shield.

λ(q) = min_i Ω_max / |ω_i| says how far a twist can be scaled before a wheel
hits its speed limit; σ(q, ξ) says how far an acceleration can be scaled
before a wheel slips (with load transfer), a motor leaves its torque envelope
or a wheel lifts (tipover). Both are closed forms over the linear pieces in
:mod:`kiwi_model.mechanics`; both take a single state or a batch.

The constraint rows and the margins are in :mod:`shields.constraints`; the
batched :class:`ReserveShield` step here is the specification, and
:mod:`shields.reserve_fast` is its one-robot plain-float twin (bit-identical).
The shield runs the compiled kernels of both (:mod:`shields.reserve_numba`,
the same floats) when numba is there and ``KIWI_KERNELS`` does not ask for
these references (:mod:`shields.numba_dispatch`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import require
from kiwi_model.spec import RobotSpec
from shields.base import ShieldResult, finish, sanitize_state
from shields.constraints import (
    _END_BISECTIONS,
    _NOMINAL,
    _OUTSIDE,
    _WHEEL_SPEED,
    RECOVERY_MODES,
    Margins,
    _ratios,
    _table,
    constraint_labels,
    constraint_values,
    shield_margins,
    tight_scales,
)
from shields.numba_dispatch import compiled_kernels
from shields.reserve_fast import _ScalarReserve
from shields.saturation import SATURATION_MODES, axis_caps, axis_saturated_command

__all__ = [
    "RECOVERY_MODES",
    "Margins",
    "ReserveShield",
    "acceleration_reserve",
    "acceleration_reserve_detail",
    "coasting_accel",
    "constraint_labels",
    "constraint_values",
    "reserve_functions",
    "shield_margins",
    "tight_scales",
    "velocity_reserve",
]


def acceleration_reserve_detail(
    spec: RobotSpec,
    q: np.ndarray,
    xi: np.ndarray,
    margins: Margins | None = None,
    wheel_speeds: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """σ together with what binds.

    Returns:
        (sigma, binding, wheel, infeasible): σ (..., ); the binding code (an
        index into :data:`shields.base.BINDING_NAMES`, 0 when nothing binds);
        the wheel (-1 when none); whether the state already violates a limit.
    """
    g0, g1 = constraint_values(spec, q, xi, margins, wheel_speeds)
    tab = _table(spec, margins or _NOMINAL)
    finite = np.isfinite(g0).all(axis=-1) & np.isfinite(g1).all(axis=-1)
    infeasible = (g0 > 0).any(axis=-1) | ~finite
    r = _ratios(g0, g1)
    sigma = np.min(r, axis=-1)
    k = np.argmin(r * tab.tie_break, axis=-1)
    # Already infeasible: report the worst-violated row, and σ = 0.
    k = np.where(infeasible, np.argmax(np.nan_to_num(g0, nan=np.inf), axis=-1), k)
    sigma = np.where(infeasible, 0.0, sigma)
    binds = infeasible | np.isfinite(sigma)
    binding = np.where(binds, tab.kind[k], 0)
    wheel = np.where(binds, tab.wheel[k], -1)
    return sigma, binding, wheel, infeasible


def acceleration_reserve(
    spec: RobotSpec,
    q: np.ndarray,
    xi: np.ndarray,
    margins: Margins | None = None,
    wheel_speeds: np.ndarray | None = None,
) -> np.ndarray | float:
    """The acceleration reserve multiplier σ(q, ξ).

    σ >= 1: ξ is feasible at q with reserve; σ < 1: only σ ξ is. +inf when no
    constraint binds (ξ = 0 at a feasible state), 0 when the state is already
    infeasible at zero acceleration, or any input is not finite.

    Args:
        spec: the robot.
        q: current twist, (3,) or (N, 3).
        xi: requested body acceleration, same shape.
        margins: optional :class:`Margins` (default: exact boundary).
        wheel_speeds: measured wheel speeds for the torque envelope (default: from q).
    """
    sigma = acceleration_reserve_detail(spec, q, xi, margins, wheel_speeds)[0]
    return sigma.item() if sigma.ndim == 0 else sigma


def velocity_reserve(spec: RobotSpec, q: np.ndarray) -> np.ndarray | float:
    """The velocity reserve multiplier λ(q) = min_i Ω_max / |ω_i| (+inf at q = 0, 0 if not finite)."""
    w = np.abs(mechanics.wheel_speeds(spec, q))
    peak = np.max(w, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # a subnormal peak: λ = inf, rightly
        lam = np.where(peak > 0, spec.motor.max_speed / np.where(peak > 0, peak, 1.0), np.inf)
    lam = np.where(np.isfinite(peak), lam, 0.0)
    return lam.item() if lam.ndim == 0 else lam


def reserve_functions(
    spec: RobotSpec, margins: Margins | None = None
) -> tuple[Callable[[np.ndarray], float], Callable[[np.ndarray, np.ndarray], float]]:
    """λ(q) and σ(q, ξ) of one robot as functions bound to ``spec`` and ``margins``, for callers in a loop.

    The compiled kernels when numba is there (:mod:`shields.numba_dispatch`),
    else :func:`velocity_reserve` and :func:`acceleration_reserve` themselves:
    the same floats either way, a few µs a call instead of tens. σ takes the
    wheel speeds of q.
    """
    if compiled_kernels():
        from shields import sigma_numba

        packed = sigma_numba.pack(spec, margins)
        return partial(sigma_numba.lam_one, packed), partial(sigma_numba.sigma_one, packed)

    def lam(q: np.ndarray) -> float:
        return float(velocity_reserve(spec, q))

    def sigma(q: np.ndarray, xi: np.ndarray) -> float:
        return float(acceleration_reserve(spec, q, xi, margins))

    return lam, sigma


def coasting_accel(spec: RobotSpec, q: np.ndarray, roller_damping: float = 0.0) -> np.ndarray:
    """The body acceleration that needs no traction at twist q, shape (..., 3).

    With rollers that roll freely (``roller_damping`` 0, MODEL.md) the CoG keeps
    its world velocity and ω its value: a = a0(q) + S ξ = 0 and α = 0, so
    ξ = (ω v_y + ω² c_x, −ω v_x + ω² c_y, 0). Every wheel then carries F_i = 0
    and its static load, so the slip and tipover rows hold whatever the twist
    (the motors only turn their wheels' inertia). With roller drag c [N s/m]
    the chassis also slows under the drag alone (:func:`kiwi_model.mechanics.roller_drag_accel`):
    F_i stays 0, and the loads shift by that small deceleration's load transfer.
    """
    q = np.asarray(q, dtype=float)
    a0 = mechanics.velocity_accel(spec, q)
    coast = np.concatenate([-a0, np.zeros_like(a0[..., :1])], axis=-1)
    return coast + mechanics.matvec(mechanics.roller_drag_accel(spec, roller_damping), q)


class ReserveShield:
    """MODEL.md's shield step: scale the command by λ, then the acceleration by σ.

    1. q_t = min(1, λ(q_c)) q_c; 2. ξ = (q_t − q)/T; 3. ξ' = min(1, σ(q, ξ)) ξ;
    4. q_next = q + T ξ', ω_set = J q_next / r.

    Two additions make the step hold over a whole control period (docs/model.md,
    "The shield step over a period"):

    * **End of the period**: the limits must also hold at q_next, both with ξ'
      applied and with no acceleration at all (so every acceleration between 0
      and ξ', and so the drives' lagging transient from one plan to the next,
      stays feasible, and the robot never enters a twist it cannot hold). Where
      that fails the scale is bisected.
    * **Recovery**: where the state already violates a limit at ξ = 0 (σ = 0),
      the shield starts from the *coasting* acceleration (the one that needs no
      traction: the CoG keeps its world velocity) and brakes toward rest from
      there as hard as every limit that holds at coasting allows. The violated
      rows are relieved at once instead of being ignored.

    A non-finite state commands a stop. One robot and batches run compiled
    kernels when numba is there (the same floats; ``KIWI_KERNELS=reference``
    runs the numpy step and its one-robot plain-float twin instead).

    Args:
        spec: the robot.
        margins: optional :class:`Margins` (k_mu, k_n, k_tau, roller_damping); default
            :func:`shield_margins` (derived from the spec). ``Margins()`` is the
            exact model boundary.
        end_hold: also hold q_next with no acceleration (default; ``False`` checks
            the end of the period with ξ' only, for ablation studies).
        recovery: ``coast`` (default) or ``brake`` (toward rest along −q, ignoring
            the violated rows: the earlier behaviour, for ablation studies).
        saturation: ``line`` (default: MODEL.md's step, along the line to the
            target) or ``axis`` (a request σ cannot meet is first clipped per axis,
            :mod:`shields.saturation`).
    """

    name = "reserve"

    def __init__(
        self,
        spec: RobotSpec,
        margins: Margins | None = None,
        end_hold: bool = True,
        recovery: str = "coast",
        saturation: str = "line",
    ) -> None:
        require(isinstance(end_hold, bool), "end_hold", f"expected true or false, got {end_hold!r}")
        require(
            recovery in RECOVERY_MODES,
            "recovery",
            f"unknown recovery {recovery!r}; choose one of: {', '.join(RECOVERY_MODES)}",
        )
        require(
            saturation in SATURATION_MODES,
            "saturation",
            f"unknown saturation {saturation!r}; choose one of: {', '.join(SATURATION_MODES)}",
        )
        self.spec = spec
        self.margins = shield_margins(spec) if margins is None else margins
        self.end_hold = end_hold
        self.recovery = recovery
        self.saturation = saturation
        self._caps = axis_caps(spec, self.margins) if saturation == "axis" else None

    def __repr__(self) -> str:
        extra = (
            ("" if self.end_hold else ", end_hold=False")
            + ("" if self.recovery == "coast" else ", recovery='brake'")
            + ("" if self.saturation == "line" else f", saturation={self.saturation!r}")
        )
        return f"ReserveShield({self.spec.name or 'robot'}, {self.margins}{extra})"

    def filter(
        self,
        twist: np.ndarray,
        wheel_speeds: np.ndarray | None,
        command: np.ndarray,
        dt: float,
    ) -> ShieldResult:
        """One shield step; see :class:`shields.base.Shield`."""
        # ndarray.ndim directly: np.ndim's dispatch costs ~0.1 µs a call on the 1-robot path.
        nd_q = twist.ndim if type(twist) is np.ndarray else np.ndim(twist)
        nd_c = command.ndim if type(command) is np.ndarray else np.ndim(command)
        paths = self.__dict__.get("_paths") or self._choose_paths()
        if self._caps is not None:
            command = axis_saturated_command(self.spec, self.margins, self._caps, twist, command, dt)
        return paths[0 if nd_q == 1 and nd_c == 1 else 1](twist, wheel_speeds, command, dt)

    def _choose_paths(self) -> tuple[Callable[..., ShieldResult], Callable[..., ShieldResult]]:
        """(one robot, batch): the compiled kernels, or the references (``KIWI_KERNELS=reference``, no numba)."""
        if compiled_kernels():
            from shields import reserve_numba, sigma_numba

            packed = sigma_numba.pack(self.spec, self.margins)
            brake = self.recovery == "brake"
            paths: tuple[Callable[..., ShieldResult], Callable[..., ShieldResult]] = (
                partial(reserve_numba.reserve_one, packed, self.end_hold, brake),
                partial(reserve_numba.reserve_batch, packed, self.end_hold, brake),
            )
        else:
            paths = (self._scalar.filter, self._filter_batch)
        self.__dict__["_paths"] = paths
        return paths

    @property
    def _scalar(self) -> _ScalarReserve:
        fast = self.__dict__.get("_fast")
        if fast is None:
            fast = self.__dict__["_fast"] = _ScalarReserve(self.spec, self.margins, self._filter_batch, self.end_hold)
        return fast

    def _filter_batch(
        self,
        twist: np.ndarray,
        wheel_speeds: np.ndarray | None,
        command: np.ndarray,
        dt: float,
    ) -> ShieldResult:
        spec = self.spec
        q, w, qc, bad = sanitize_state(spec, twist, wheel_speeds, command)
        lam = np.asarray(velocity_reserve(spec, qc))
        q_t = qc * np.minimum(1.0, lam)[..., None]
        sigma, binding, wheel, infeasible = acceleration_reserve_detail(spec, q, (q_t - q) / dt, self.margins, w)
        scale = np.minimum(1.0, sigma)
        scale, end_row = self._end_scale(q, q_t, scale, (q_t - q) / dt, infeasible)
        q_next = q + scale[..., None] * (q_t - q)
        if np.any(end_row >= 0):
            tab = _table(spec, self.margins)
            bound = end_row >= 0
            binding = np.where(bound, tab.kind[np.maximum(end_row, 0)], binding)
            wheel = np.where(bound, tab.wheel[np.maximum(end_row, 0)], wheel)
        if np.any(infeasible):
            q_next = np.where(infeasible[..., None], self._brake(q, w, dt), q_next)
        q_next = self._pull_in(q, w, q_next, infeasible, dt)
        speed_bound = (sigma >= 1.0) & (lam < 1.0)
        if np.any(speed_bound):
            top = np.argmax(np.abs(mechanics.wheel_speeds(spec, qc)), axis=-1)
            binding = np.where(speed_bound, _WHEEL_SPEED, binding)
            wheel = np.where(speed_bound, top, wheel)
        return finish(spec, qc, q_next, bad, lam, sigma, binding, wheel, infeasible)

    def _pull_in(
        self, q: np.ndarray, w: np.ndarray, q_next: np.ndarray, infeasible: np.ndarray, dt: float
    ) -> np.ndarray:
        """The velocity limit: a twist outside the polytope is pulled back in, as fast as the other limits allow.

        Only a state already outside the wheel-speed polytope (an odometry
        reading past it) needs more than a rounding fix. The pull back onto the
        polytope is an acceleration like any other: it is scaled by its own σ
        and end-of-period check, so it never slips a wheel to obey the speed
        limit; what remains is pulled in on the next steps. From a state that
        violates a limit at zero acceleration nothing is feasible, so the pull
        is applied whole, as before.
        """
        lam_next = np.asarray(velocity_reserve(self.spec, q_next))
        q_in = q_next * np.minimum(1.0, lam_next)[..., None]
        # From inside the polytope (or on it, to rounding) q_next is past it by rounding at most:
        # the clamp alone fixes that.
        over = (lam_next < 1.0) & ~infeasible
        if not np.any(over):
            return q_in
        over &= np.asarray(velocity_reserve(self.spec, q)) < _OUTSIDE
        if not np.any(over):
            return q_in
        xi = (q_in - q) / dt
        sigma, _, _, _ = acceleration_reserve_detail(self.spec, q, xi, self.margins, w)
        scale, _ = self._end_scale(q, q_in, np.minimum(1.0, sigma), xi, infeasible)
        partial = over & (scale < 1.0)
        return np.where(partial[..., None], q + scale[..., None] * (q_in - q), q_in)

    def _end_violation(self, q: np.ndarray, q_t: np.ndarray, s: np.ndarray, xi: np.ndarray) -> np.ndarray:
        """Each row at the end of the period, q_e = q + s (q_t − q): the larger of g with s ξ applied and with none."""
        q_e = q + s[..., None] * (q_t - q)
        g0, g1 = constraint_values(self.spec, q_e, xi, self.margins, mechanics.wheel_speeds(self.spec, q_e))
        applied = g0 + s[..., None] * g1
        return np.maximum(g0, applied) if self.end_hold else applied

    def _end_scale(
        self, q: np.ndarray, q_t: np.ndarray, s: np.ndarray, xi: np.ndarray, infeasible: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Shrink the scale until the limits also hold at the end of the control period.

        σ is MODEL.md's instantaneous reserve at the current twist; over the
        period the twist moves to q_next and the velocity terms (ω × v, ω² c)
        and the torque–speed line move with it. Spinning fast, that alone can
        make a wheel slip by the period's end, so the end state is checked too
        and, where it fails, the scale is bisected (:data:`_END_BISECTIONS`
        halvings). Returns (scale, row that bound at the end or -1).
        """
        g_end = self._end_violation(q, q_t, s, xi)
        todo = (g_end > 0).any(axis=-1) & ~infeasible & (s > 0)
        end_row = np.where(todo, np.argmax(g_end, axis=-1), -1)
        if not np.any(todo):
            return s, end_row
        lo, hi = np.zeros_like(s), s
        for _ in range(_END_BISECTIONS):
            mid = 0.5 * (lo + hi)
            ok = ~(self._end_violation(q, q_t, mid, xi) > 0).any(axis=-1)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        return np.where(todo, lo, s), end_row

    def _brake(self, q: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
        """Recovery: from the coasting acceleration toward rest, as far as every limit that holds at coasting allows."""
        if self.recovery == "brake":
            g0, g1 = constraint_values(self.spec, q, -q / dt, self.margins, w)
            r = np.where(g0 <= 0, _ratios(g0, g1), np.inf)
            return q * (1.0 - np.minimum(1.0, np.min(r, axis=-1)))[..., None]
        coast = coasting_accel(self.spec, q, self.margins.roller_damping)
        g0, g1 = constraint_values(self.spec, q, coast, self.margins, w)
        base = g0 + g1  # each row at the coasting acceleration
        _, toward_rest = constraint_values(self.spec, q, -q / dt - coast, self.margins, w)
        r = np.where(base <= 0, _ratios(base, toward_rest), np.inf)
        t = np.minimum(1.0, np.min(r, axis=-1))
        return q + dt * (coast + t[..., None] * (-q / dt - coast))
