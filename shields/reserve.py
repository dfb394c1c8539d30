"""The velocity and acceleration reserve multipliers λ and σ, and the reserve shield.

λ(q) = min_i Ω_max / |ω_i| says how far a twist can be scaled before a wheel
hits its speed limit; σ(q, ξ) says how far an acceleration can be scaled
before a wheel slips (with load transfer), a motor leaves its torque envelope
or a wheel lifts (tipover). Both are closed forms over the linear pieces in
:mod:`kiwi_model.mechanics`; both take a single state or a batch.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import require
from kiwi_model.spec import RobotSpec
from shields.base import BINDING_NAMES, ShieldResult, finish, result_for_one, sanitize_state

__all__ = [
    "Margins",
    "ReserveShield",
    "acceleration_reserve",
    "acceleration_reserve_detail",
    "coasting_accel",
    "constraint_labels",
    "constraint_values",
    "shield_margins",
    "tight_scales",
    "velocity_reserve",
]

_SLIP, _TIP, _TORQUE, _WHEEL_SPEED = (BINDING_NAMES.index(k) for k in ("slip", "tipover", "torque", "wheel_speed"))


@dataclass(frozen=True)
class Margins:
    """Safety margins of the reserve shield; 1 is the exact model boundary.

    Attributes:
        k_mu: use μ_s · k_mu as the grip (0 < k_mu <= 1).
        k_n: require N_i >= (1 − k_n) N_i,static instead of N_i >= 0 (0 <= k_n <= 1): a floor
            at a fraction of each wheel's static load (m g / n each for a centred CoG).
        k_tau: scale the motor envelope by k_tau (0 < k_tau <= 1).
    """

    k_mu: float = 1.0
    k_n: float = 1.0
    k_tau: float = 1.0

    def __post_init__(self) -> None:
        require(0 < self.k_mu <= 1, "k_mu", f"must be in (0, 1], got {self.k_mu}")
        require(0 <= self.k_n <= 1, "k_n", f"must be in [0, 1], got {self.k_n}")
        require(0 < self.k_tau <= 1, "k_tau", f"must be in (0, 1], got {self.k_tau}")


_NOMINAL = Margins()

#: Grip planned below the kinetic friction, as a fraction of μ_k/μ_s (see :func:`shield_margins`).
GRIP_RECOVERY = 0.98
#: The most of μ_s ever planned with, however close μ_k is to μ_s (see :func:`shield_margins`).
GRIP_CAP = 0.8
#: The planned floor on each wheel's normal load, as a fraction of its static load.
LOAD_FLOOR = 0.3
#: Torque headroom left to the speed controllers' tracking error.
TORQUE_HEADROOM = 0.05


def shield_margins(spec: RobotSpec) -> Margins:
    """The reserve shield's default margins, derived from the spec (docs/model.md, "Shield margins").

    * k_mu = min(0.8, 0.98 μ_k/μ_s): a wheel that begins to slide has only
      μ_k N; a plan at or below it lets the wheel grip again instead of sliding
      on (with μ_k < μ_s the exact slip boundary is unstable: once sliding, a
      wheel planned at 0.9 μ_s N keeps sliding). Where μ_k ≈ μ_s the plan
      still keeps 20 % below μ_s: commands that jump every period drive the
      contact forces past the plan in the first substeps (measured with
      ``kiwi stress``; the figures are in docs/model.md).
    * k_n = 1 − 0.3: every planned normal load stays above 30 % of its static
      load, so the drives' transients and load-transfer lag never lift a wheel.
    * k_tau = 0.95: 5 % of the motor envelope is left to the speed controller,
      which needs torque beyond the plan to correct its tracking error.

    MODEL.md's λ and σ keep the exact boundary (``Margins()``); these are the shield's.
    """
    ratio = spec.ground.mu_kinetic / spec.ground.mu_static
    return Margins(k_mu=min(GRIP_CAP, GRIP_RECOVERY * ratio), k_n=1.0 - LOAD_FLOOR, k_tau=1.0 - TORQUE_HEADROOM)


#: How the shield leaves a state that violates a limit at zero acceleration (see ReserveShield).
RECOVERY_MODES: tuple[str, ...] = ("coast", "brake")

#: Bisection steps of the end-of-period check (scale resolution 2^-12).
_END_BISECTIONS = 12


@dataclass(frozen=True)
class _Table:
    """Constraint rows g = g0 + t g1 <= 0, stacked [tipover, slip+, slip−, τ_hi, τ_lo] × n."""

    g0_a0: np.ndarray  # (5n, 2): dependence of g0 on the velocity acceleration a0
    g0_const: np.ndarray  # (5n,)
    g1_xi: np.ndarray  # (5n, 3)
    kind: np.ndarray  # (5n,) binding code
    wheel: np.ndarray  # (5n,) wheel index
    tie_break: np.ndarray  # (5n,) ordering of near-equal rows


def _table(spec: RobotSpec, margins: Margins) -> _Table:
    cache = spec.__dict__.setdefault("_reserve_tables", {})
    table = cache.get(margins)
    if table is not None:
        return table
    mp = mechanics.linear_maps(spec)
    n = spec.n_wheels
    mu = spec.ground.mu_static * margins.k_mu
    n_min = (1.0 - margins.k_n) * mp.load_const  # a fraction of each wheel's static load
    g0_a0 = np.vstack(
        [
            -mp.load_a0,  # N_min − N <= 0 (first: a lifting wheel also ties with its slip rows)
            mp.force_a0 - mu * mp.load_a0,  # F − μN <= 0
            -mp.force_a0 - mu * mp.load_a0,  # −F − μN <= 0
            mp.torque_a0,  # τ − τ_hi <= 0 (τ_hi added per state)
            -mp.torque_a0,  # τ_lo − τ <= 0
        ]
    )
    g0_const = np.concatenate(
        [n_min - mp.load_const, -mu * mp.load_const, -mu * mp.load_const, np.zeros(n), np.zeros(n)]
    )
    g1_xi = np.vstack(
        [
            -mp.load_xi,
            mp.force_xi - mu * mp.load_xi,
            -mp.force_xi - mu * mp.load_xi,
            mp.torque_xi,
            -mp.torque_xi,
        ]
    )
    kind = np.repeat([_TIP, _SLIP, _SLIP, _TORQUE, _TORQUE], n)
    wheel = np.tile(np.arange(n), 5)
    # Ties (a lifting wheel is also at its slip limit, μ·0) name the more severe
    # constraint: a relative nudge that only orders near-equal rows.
    tie_break = 1.0 + 1e-9 * np.repeat([0.0, 1.0, 1.0, 2.0, 2.0], n)
    table = _Table(g0_a0, g0_const, g1_xi, kind, wheel, tie_break)
    cache[margins] = table
    return table


def constraint_values(
    spec: RobotSpec,
    q: np.ndarray,
    xi: np.ndarray,
    margins: Margins | None = None,
    wheel_speeds: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Every limit as g0 + t g1 <= 0 for a scale t on ξ, each of shape (..., 5n).

    Rows are [tipover, slip+, slip−, τ_hi, τ_lo] for wheels 0..n−1 in turn.
    The torque envelope is taken at ``wheel_speeds`` (default: those of ``q``).
    """
    tab = _table(spec, margins or _NOMINAL)
    q = np.asarray(q, dtype=float)
    w = mechanics.wheel_speeds(spec, q) if wheel_speeds is None else np.asarray(wheel_speeds, dtype=float)
    lo, hi = mechanics.torque_bounds(spec, w, (margins or _NOMINAL).k_tau)
    zeros = np.zeros_like(hi)
    g0 = mechanics.matvec(tab.g0_a0, mechanics.velocity_accel(spec, q)) + tab.g0_const
    g0 = g0 + np.concatenate([zeros, zeros, zeros, -hi, lo], axis=-1)
    g1 = mechanics.matvec(tab.g1_xi, xi)
    return g0, g1


def constraint_labels(spec: RobotSpec) -> tuple[tuple[str, ...], np.ndarray]:
    """(constraint name, wheel) of each row of :func:`constraint_values`, each of length 5n."""
    tab = _table(spec, _NOMINAL)
    return tuple(BINDING_NAMES[int(k)] for k in tab.kind), tab.wheel.copy()


def tight_scales(g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """For each row g0 + t g1 <= 0, the scale t >= 0 at which it becomes tight (+inf if never)."""
    return _ratios(g0, g1)


def _ratios(g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """−g0/g1 where g1 > 0 (the scale at which each row becomes tight), else +inf."""
    rising = g1 > 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = np.where(rising, -g0 / np.where(rising, g1, 1.0), np.inf)
    return np.maximum(r, 0.0)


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
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(peak > 0, spec.motor.max_speed / np.where(peak > 0, peak, 1.0), np.inf)
    lam = np.where(np.isfinite(peak), lam, 0.0)
    return lam.item() if lam.ndim == 0 else lam


def coasting_accel(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """The body acceleration that needs no traction at twist q: the CoG keeps its world velocity, ω its value.

    With a = a0(q) + S ξ = 0 and α = 0: ξ = (ω v_y + ω² c_x, −ω v_x + ω² c_y, 0), shape (..., 3).
    Every wheel then carries F_i = 0 and its static load, so the slip and tipover
    rows hold whatever the twist (the motors only turn their wheels' inertia).
    """
    q = np.asarray(q, dtype=float)
    a0 = mechanics.velocity_accel(spec, q)
    return np.concatenate([-a0, np.zeros_like(a0[..., :1])], axis=-1)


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

    A non-finite state commands a stop.

    Args:
        spec: the robot.
        margins: optional :class:`Margins` (k_mu, k_n, k_tau); default
            :func:`shield_margins` (derived from the spec). ``Margins()`` is the
            exact model boundary.
        end_hold: also hold q_next with no acceleration (default; ``False`` checks
            the end of the period with ξ' only, for ablation studies).
        recovery: ``coast`` (default) or ``brake`` (toward rest along −q, ignoring
            the violated rows: the earlier behaviour, for ablation studies).
    """

    name = "reserve"

    def __init__(
        self, spec: RobotSpec, margins: Margins | None = None, end_hold: bool = True, recovery: str = "coast"
    ) -> None:
        if recovery not in RECOVERY_MODES:
            raise ValueError(f"unknown recovery {recovery!r}; choose one of: {', '.join(RECOVERY_MODES)}")
        self.spec = spec
        self.margins = shield_margins(spec) if margins is None else margins
        self.end_hold = bool(end_hold)
        self.recovery = recovery

    def __repr__(self) -> str:
        extra = ("" if self.end_hold else ", end_hold=False") + (
            "" if self.recovery == "coast" else ", recovery='brake'"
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
        if nd_q == 1 and nd_c == 1:
            fast = self.__dict__.get("_fast") or self._scalar
            return fast.filter(twist, wheel_speeds, command, dt)
        return self._filter_batch(twist, wheel_speeds, command, dt)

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
        # The velocity limit is hard: an odometry twist outside the polytope is pulled back in.
        lam_next = np.asarray(velocity_reserve(spec, q_next))
        q_next = q_next * np.minimum(1.0, lam_next)[..., None]
        speed_bound = (sigma >= 1.0) & (lam < 1.0)
        if np.any(speed_bound):
            top = np.argmax(np.abs(mechanics.wheel_speeds(spec, qc)), axis=-1)
            binding = np.where(speed_bound, _WHEEL_SPEED, binding)
            wheel = np.where(speed_bound, top, wheel)
        return finish(spec, qc, q_next, bad, lam, sigma, binding, wheel, infeasible)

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
        coast = coasting_accel(self.spec, q)
        g0, g1 = constraint_values(self.spec, q, coast, self.margins, w)
        base = g0 + g1  # each row at the coasting acceleration
        _, toward_rest = constraint_values(self.spec, q, -q / dt - coast, self.margins, w)
        r = np.where(base <= 0, _ratios(base, toward_rest), np.inf)
        t = np.minimum(1.0, np.min(r, axis=-1))
        return q + dt * (coast + t[..., None] * (-q / dt - coast))


class _ScalarReserve:
    """The same shield step for one robot in plain floats (numpy costs ~1 µs an op on 3-vectors).

    Every sum runs in the order :func:`kiwi_model.mechanics.matvec` uses, so the
    result is bit-identical to the batched path (a property test checks it).
    Inputs that are not finite, or so large that a row could overflow, take
    the batched path itself (``slow``): exact by construction and rare.
    """

    def __init__(
        self, spec: RobotSpec, margins: Margins, slow: Callable[..., ShieldResult], end_hold: bool = True
    ) -> None:
        tab = _table(spec, margins)
        self.hold = end_hold
        self.slow = slow
        self.jac = tuple(tuple(map(float, row)) for row in spec.jacobian)
        self.r = spec.wheel_radius
        self.w_max = spec.motor.max_speed
        self.tau_p, self.tau_s, self.w0 = spec.motor.peak_torque, spec.motor.stall_torque, spec.motor.no_load_speed
        self.k_tau = margins.k_tau
        self.cx, self.cy = spec.cog
        n = spec.n_wheels
        self.n = n
        self.rows = tuple(
            (
                float(tab.g0_a0[k, 0]),
                float(tab.g0_a0[k, 1]),
                float(tab.g0_const[k]),
                float(tab.g1_xi[k, 0]),
                float(tab.g1_xi[k, 1]),
                float(tab.g1_xi[k, 2]),
                float(tab.tie_break[k]),
            )
            for k in range(5 * n)
        )
        self.kind = tuple(int(v) for v in tab.kind)
        self.wheel = tuple(int(v) for v in tab.wheel)
        self.no_torque = [0.0] * (3 * n)  # the slip and tipover rows have no envelope term
        # Largest |coefficients|, for _live_rows' rounding slack.
        self.r0_max = float(np.max(np.abs(tab.g0_a0[:, 0])))
        self.r1_max = float(np.max(np.abs(tab.g0_a0[:, 1])))
        self.rc_max = float(np.max(np.abs(tab.g0_const)))
        self.d_max = float(np.max(np.abs(tab.g1_xi)))
        # Below this (sum of |inputs|, and of |a0| + |ξ|) no row can overflow, so every
        # row is finite and the loop needs no per-row isfinite checks.
        coef = max(1.0, float(np.max(np.abs(tab.g0_a0))), float(np.max(np.abs(tab.g1_xi))))
        self.big = 1e100 / coef

    def _speeds(self, q0: float, q1: float, q2: float) -> list[float]:
        r = self.r
        return [(q0 * j0 + q1 * j1 + q2 * j2) / r for j0, j1, j2 in self.jac]

    def _envelope(self, w: list[float]) -> list[float]:
        """The torque rows' g0 terms, −τ_hi then τ_lo per wheel, after the 3n zeros."""
        tau_p, tau_s, w0, kt = self.tau_p, self.tau_s, self.w0, self.k_tau
        neg_hi, lo = [], []
        for wi in w:
            line = tau_s * (1.0 - abs(wi) / w0)
            if tau_p < line:
                line = tau_p
            if wi >= 0:
                neg_hi.append(-(line * kt))
                lo.append(-tau_p * kt)
            else:
                neg_hi.append(-(tau_p * kt))
                lo.append(-line * kt)
        return self.no_torque + neg_hi + lo

    def filter(
        self, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
    ) -> ShieldResult:
        """One shield step for a single robot."""
        qa, qca = np.asarray(twist, dtype=float), np.asarray(command, dtype=float)
        if qa.shape != (3,) or qca.shape != (3,):
            raise ValueError(f"twist and command must both have shape (3,) or (N, 3); got {qa.shape} and {qca.shape}")
        q0, q1, q2 = qa.tolist()
        c0, c1, c2 = qca.tolist()
        if wheel_speeds is None:
            w = self._speeds(q0, q1, q2)
        else:
            wa = np.asarray(wheel_speeds, dtype=float)
            if wa.shape != (self.n,):
                raise ValueError(f"wheel_speeds must have shape ({self.n},); got {wa.shape}")
            w = wa.tolist()
        wc = self._speeds(c0, c1, c2)
        peak = max(map(abs, wc))
        lam = self.w_max / peak if peak > 0 else math.inf
        s = lam if lam < 1.0 else 1.0
        t0, t1, t2 = c0 * s, c1 * s, c2 * s
        x0, x1, x2 = (t0 - q0) / dt, (t1 - q1) / dt, (t2 - q2) / dt
        a0x, a0y = -q2 * q1 - q2 * q2 * self.cx, q2 * q0 - q2 * q2 * self.cy
        # Float arithmetic never raises (but on dt = 0), so one check after the fact suffices:
        # NaN fails the comparison too, and every non-finite or huge input takes the batched path.
        size = abs(q0) + abs(q1) + abs(q2) + abs(c0) + abs(c1) + abs(c2) + sum(map(abs, w))
        if not size + abs(a0x) + abs(a0y) + abs(x0) + abs(x1) + abs(x2) < self.big:
            return self.slow(twist, wheel_speeds, command, dt)
        # σ and its binding row in one pass over the rows g0 + t g1 <= 0.
        sigma = best = math.inf
        worst = -math.inf
        k_best = 0
        for k, ((r0, r1, rc, d0, d1, d2, tie), e) in enumerate(zip(self.rows, self._envelope(w), strict=True)):
            a = a0x * r0 + a0y * r1 + rc + e
            if a > worst:
                worst = a
            b = x0 * d0 + x1 * d1 + x2 * d2
            if b > 0:
                rk = -a / b
                if rk < 0.0:
                    rk = 0.0
                if rk < sigma:
                    sigma = rk
                if rk * tie < best:
                    k_best, best = k, rk * tie
        infeasible = worst > 0
        end_row = -1
        if infeasible:
            # Recovery (rare, and never on a path that stays feasible): the batched path's own code.
            return self.slow(twist, wheel_speeds, command, dt)
        else:
            sc = sigma if sigma < 1.0 else 1.0
            # Rows that cannot be positive anywhere on [0, sc] are left out of the end check and
            # the bisection; a positive maximum is then always a live row's (see _live_rows).
            live = self._live_rows(q0, q1, q2, t0, t1, t2, sc, x0, x1, x2) if sc > 0 else []
            if live:
                worst_end, k_end = self._end_worst(q0, q1, q2, t0, t1, t2, sc, x0, x1, x2, live)
                if worst_end > 0:
                    end_row = k_end
                    lo, hi = 0.0, sc
                    order = [k_end, *(j for j in live if j != k_end)]
                    for _ in range(_END_BISECTIONS):
                        mid = 0.5 * (lo + hi)
                        k = self._end_violated(q0, q1, q2, t0, t1, t2, mid, x0, x1, x2, order)
                        if k < 0:
                            lo = mid
                        else:
                            hi = mid
                            if k != order[0]:  # try the row that failed last first next time
                                order = [k, *(j for j in order if j != k)]
                    sc = lo
            n0, n1, n2 = q0 + sc * (t0 - q0), q1 + sc * (t1 - q1), q2 + sc * (t2 - q2)
        if end_row >= 0:
            binding, wheel = self.kind[end_row], self.wheel[end_row]
        elif sigma < math.inf:
            binding, wheel = self.kind[k_best], self.wheel[k_best]
        else:
            binding, wheel = 0, -1
        # The velocity limit is hard: an odometry twist outside the polytope is pulled back in.
        wn = self._speeds(n0, n1, n2)
        peak = max(map(abs, wn))
        if peak > 0 and self.w_max / peak < 1.0:
            ln = self.w_max / peak
            n0, n1, n2 = n0 * ln, n1 * ln, n2 * ln
            wn = self._speeds(n0, n1, n2)
        if sigma >= 1.0 and lam < 1.0:
            binding = _WHEEL_SPEED
            wheel = max(range(self.n), key=lambda i: (abs(wc[i]), -i))
        d0, d1, d2 = c0 - n0, c1 - n1, c2 - n2
        correction = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        intervened = correction > 1e-12
        if not intervened:
            binding, wheel = 0, -1
        return result_for_one(
            np.array((n0, n1, n2)), np.array(wn), lam, sigma, intervened, correction, binding, wheel, False
        )

    def _end_worst(
        self,
        q0: float,
        q1: float,
        q2: float,
        t0: float,
        t1: float,
        t2: float,
        s: float,
        x0: float,
        x1: float,
        x2: float,
        rows_to_check: list[int],
    ) -> tuple[float, int]:
        """(max row value, its index) over ``rows_to_check`` (ascending) at the period's end.

        The same floats as ReserveShield._end_violation's rows; with every row
        that can be positive checked, a positive maximum and its (first) index
        are the batched path's.
        """
        e0, e1, e2 = q0 + s * (t0 - q0), q1 + s * (t1 - q1), q2 + s * (t2 - q2)
        a0x, a0y = -e2 * e1 - e2 * e2 * self.cx, e2 * e0 - e2 * e2 * self.cy
        env = self._envelope(self._speeds(e0, e1, e2))
        rows = self.rows
        worst, k_worst = -math.inf, 0
        for k in rows_to_check:
            r0, r1, rc, d0, d1, d2, _ = rows[k]
            base = a0x * r0 + a0y * r1 + rc + env[k]
            v = base + s * (x0 * d0 + x1 * d1 + x2 * d2)
            if self.hold and base > v:  # the twist must also be held with no acceleration
                v = base
            if v > worst:
                worst, k_worst = v, k
        return worst, k_worst

    def _end_violated(
        self,
        q0: float,
        q1: float,
        q2: float,
        t0: float,
        t1: float,
        t2: float,
        s: float,
        x0: float,
        x1: float,
        x2: float,
        order: list[int],
    ) -> int:
        """A row of ``order`` violated at the period's end (−1 if none): the bisection's test.

        The bisection only needs ``max > 0`` over the rows, so this stops at
        the first row above 0 and computes the torque envelope only if it
        reaches a torque row. Each row value is the same float as in
        :meth:`_end_worst` (the slip and tipover rows skip its ``+ 0.0``, which
        can only turn −0.0 into +0.0, never change the sign test), so with
        every row that can be positive in ``order`` each decision, hence the
        result, is bit-identical to the batched bisection.
        """
        e0, e1, e2 = q0 + s * (t0 - q0), q1 + s * (t1 - q1), q2 + s * (t2 - q2)
        a0x, a0y = -e2 * e1 - e2 * e2 * self.cx, e2 * e0 - e2 * e2 * self.cy
        rows, split = self.rows, 3 * self.n
        env: list[float] | None = None
        for k in order:
            r0, r1, rc, d0, d1, d2, _ = rows[k]
            if k < split:
                base = a0x * r0 + a0y * r1 + rc
            else:
                if env is None:
                    env = self._envelope(self._speeds(e0, e1, e2))
                base = a0x * r0 + a0y * r1 + rc + env[k]
            if (self.hold and base > 0) or base + s * (x0 * d0 + x1 * d1 + x2 * d2) > 0:
                return k
        return -1

    def _live_rows(
        self,
        q0: float,
        q1: float,
        q2: float,
        t0: float,
        t1: float,
        t2: float,
        s_hi: float,
        x0: float,
        x1: float,
        x2: float,
    ) -> list[int]:
        """Rows that may exceed 0 at the period's end for some scale s in [0, s_hi]; the rest provably do not.

        Along the bisection q_e(s) = q + s u is linear in s, so the velocity
        terms a0(q_e) are quadratics in s and each slip or tipover row is
        exactly c0 + c1 s + c2 s²; a torque row adds its envelope term, which
        is at most −k_τ min(τ_p, τ_s (1 − M/Ω_0)) with M the wheel's largest
        |ω| over the interval (at an end: ω is linear in s). A row whose bound
        stays below −1e-7 × (the size of every term and product in it), eight
        orders above float rounding, is negative at every scale the end check
        and the bisection can try, so leaving it out changes no decision.
        """
        u0, u1, u2 = t0 - q0, t1 - q1, t2 - q2
        cx, cy = self.cx, self.cy
        # a0x(s) = −(q2 + s u2)(q1 + s u1) − cx (q2 + s u2)², a0y(s) = (q2 + s u2)(q0 + s u0) − cy (q2 + s u2)².
        ax0, ax1, ax2 = -q2 * q1 - cx * q2 * q2, -(q2 * u1 + u2 * q1) - 2 * cx * q2 * u2, -u2 * u1 - cx * u2 * u2
        ay0, ay1, ay2 = q2 * q0 - cy * q2 * q2, (q2 * u0 + u2 * q0) - 2 * cy * q2 * u2, u2 * u0 - cy * u2 * u2
        m0, m1, m2 = abs(q0) + s_hi * abs(u0), abs(q1) + s_hi * abs(u1), abs(q2) + s_hi * abs(u2)
        tau_p, tau_s, w0, kt = self.tau_p, self.tau_s, self.w0, self.k_tau
        r = self.r
        env = []
        w_top = 0.0
        for j0, j1, j2 in self.jac:
            # ω_i is linear in s: its largest |ω_i| on [0, s_hi] is at an end.
            wa, wb = (
                abs((q0 * j0 + q1 * j1 + q2 * j2) / r),
                abs(((q0 + s_hi * u0) * j0 + (q1 + s_hi * u1) * j1 + (q2 + s_hi * u2) * j2) / r),
            )
            m = wa if wa > wb else wb
            w_top = m if m > w_top else w_top
            line = tau_s * (1.0 - m / w0)
            env.append(-kt * (line if line < tau_p else tau_p))
        bound = self.no_torque + env + env
        # One slack for all rows, from the largest coefficients: larger only keeps more rows live.
        size = (
            self.r0_max * (m2 * m1 + abs(cx) * m2 * m2)
            + self.r1_max * (m2 * m0 + abs(cy) * m2 * m2)
            + self.rc_max
            + kt * (tau_p + tau_s * (1.0 + w_top / w0))
            + s_hi * self.d_max * (abs(x0) + abs(x1) + abs(x2))
        )
        slack = 1e-7 * size + 1e-12
        live = []
        for k, ((r0, r1, rc, d0, d1, d2, _), e) in enumerate(zip(self.rows, bound, strict=True)):
            c0 = r0 * ax0 + r1 * ay0 + rc + e
            c1_hold = r0 * ax1 + r1 * ay1
            c2 = r0 * ax2 + r1 * ay2
            # The row with s ξ applied, and held with none: both must stay below 0.
            for c1 in (
                (c1_hold + (x0 * d0 + x1 * d1 + x2 * d2), c1_hold)
                if self.hold
                else (c1_hold + (x0 * d0 + x1 * d1 + x2 * d2),)
            ):
                if _quadratic_top(c0, c1, c2, s_hi) + slack >= 0:
                    live.append(k)
                    break
        return live


def _quadratic_top(c0: float, c1: float, c2: float, s_hi: float) -> float:
    """The largest value of c0 + c1 s + c2 s² over s in [0, s_hi]."""
    top = c0 + s_hi * (c1 + s_hi * c2)
    if c0 > top:
        top = c0
    if c2 < 0 and 0 < -c1 < -2 * c2 * s_hi:  # the vertex lies inside (0, s_hi)
        sv = -c1 / (2 * c2)
        vertex = c0 + sv * (c1 + sv * c2)
        if vertex > top:
            top = vertex
    return top
