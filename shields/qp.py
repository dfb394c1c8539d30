"""A quadratic-programming safety filter over the reserve shield's set: the peer the reserve shield is timed against.

Where the reserve shield scales the command (by λ, then its acceleration by
σ, then the end-of-period check), :class:`QPShield` projects it: the twist
closest to the command that keeps every row the reserve shield keeps, with
the same margins (:func:`shields.shield_margins` by default),

    minimise ‖q_next − q_c‖²   with ξ = (q_next − q) / T, subject to
        |J q_next / r| <= Ω_max                          (wheel speeds)
        g0(q) + G1 ξ <= 0                                (at the start of the period)
        g0(q_next) + G1 ξ <= 0  and  g0(q_next) <= 0     (at its end: ξ applied, and held with none)

with the rows ``[tipover, slip+, slip−, τ_hi, τ_lo] × n`` of
:func:`shields.reserve.constraint_values` (the physics written once) and the
constant matrix G1. The first two rows are linear in q_next. The end rows
are not: g0 holds the velocity terms (ω × v, ω² c, quadratic in the twist)
and the torque–speed line at the new wheel speeds (piecewise linear). They
are solved by sequential linearisation over a working set: the first QP
holds the start rows only; each end row its solution breaks joins the QP,
with g0(q_next) replaced by its first-order expansion at the last solution
(central differences, exact for the quadratic terms; a kink of the torque
envelope is averaged) and tightened by a hair, and the QP is solved again,
at most :data:`LINEARISATIONS` times in all, until the exact end rows hold
at its solution. (Every end row in every QP costs OSQP's ADMM several
times the iterations for no better answer: an end row and its start row are
nearly parallel.)

Whatever the iterations reach, the result is then checked against the exact
rows, as the reserve shield checks its own step: the solver's last ~1e-9
is removed from the start rows and the wheel speeds by σ and λ scaling (to
rounding, as in the reserve shield), and the end rows are evaluated
exactly. Where an end row still fails (a linearisation that has not
converged), the step is shrunk toward q, q + s (q_next − q), by the reserve
shield's bisection: s = 0 (stay at q) holds every row at a feasible state,
and the start rows and the speed limits hold for every s in [0, 1], so the
result always keeps all of them. The step is then no longer the exact
projection, only a feasible point on the segment toward it.

It keeps as much of the command as the rows allow where the reserve
shield keeps its direction. Its correction is not guaranteed to be at most
the reserve shield's (a linearised row is no outer bound of the exact one),
only measured so on the tests' random states. The metric is the plain sum
of squares of (v_x, v_y, ω) in SI units, so a corner command keeps most of
its yaw rate and gives up linear speed. Where the current state already
violates a limit at zero acceleration, or lies outside the wheel-speed
polytope, or the first solve fails, it takes the reserve shield's step
itself (its coasting recovery, its pull back into the polytope, its
scaling).

OSQP solves each QP, polished and to tight tolerances; one call's QPs
share one problem (set up per call, so the answer depends on the call's
inputs alone), each warm-started from the last.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sparse

from kiwi_model import mechanics
from kiwi_model.config import require
from kiwi_model.spec import RobotSpec
from shields.base import BINDING_NAMES, ShieldResult, finish, sanitize_state
from shields.constraints import _END_BISECTIONS, _OUTSIDE
from shields.reserve import Margins, ReserveShield, constraint_values, velocity_reserve

__all__ = ["LINEARISATIONS", "QPShield"]

#: Most QP solves per call: the first holds the start rows; each next one adds the end rows the last broke.
LINEARISATIONS = 4

_WHEEL_SPEED = BINDING_NAMES.index("wheel_speed")
#: constraint_values' row blocks, in order, each n rows long.
_BLOCKS = ("tipover", "slip", "slip", "torque", "torque")
#: The end rows are tightened by this fraction of (1 + |row|), so a converged iterate meets the exact rows.
_TIGHTEN = 1e-7
#: Central-difference step of the end rows' expansion, relative to (1 + |twist component|).
_STEP = 1e-6
_SOLVED = (int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE))
_OSQP_SETTINGS = {
    "verbose": False,
    "eps_abs": 1e-9,
    "eps_rel": 1e-9,
    "eps_prim_inf": 1e-9,
    "eps_dual_inf": 1e-9,
    "max_iter": 20_000,
    "polishing": True,
    "polish_refine_iter": 5,
    "warm_starting": True,
}


class _Plan(NamedTuple):
    """One robot's answer before :func:`shields.base.finish`."""

    twist: np.ndarray
    lam: float
    sigma: float
    binding: int
    wheel: int
    infeasible: bool


class _EndRows(NamedTuple):
    """What one QP of a call is built from: the rows at the start, and which end rows it holds where."""

    g0q: np.ndarray  # (5n,) g0 at the current twist (its measured wheel speeds)
    x_lin: np.ndarray  # (3,) the twist the end rows are linearised at
    working: np.ndarray  # (10n,) bool: the end rows in the QP (with ξ, then held), in the stacked order


class _Solution(NamedTuple):
    """A QP's solution, the row (index into the stacked rows) that pushes hardest on it, and its problem."""

    twist: np.ndarray
    row: int
    problem: osqp.OSQP


class QPShield:
    """Projection of the command onto the reserve shield's feasible set at both ends of the period (OSQP).

    Same protocol as every shield (:class:`shields.base.Shield`); a batch is
    solved robot by robot, each robot exactly as alone. The report's
    ``lam`` and ``sigma`` are those of the command (as every shield reports
    them), ``binding`` is the constraint that pushes hardest on the solution
    (largest ``|y_i| ‖A_i‖`` of the OSQP duals), or the end row that failed
    where the step had to be shrunk. The module docstring says what is solved
    exactly and what is linearised.

    Args:
        spec: the robot.
        margins: :class:`shields.reserve.Margins`; default the reserve shield's
            default (:func:`shields.shield_margins`), so both shields guard the
            same set.
        dt: accepted for compatibility (the control period is each ``filter``
            call's); must be a period > 0 s if given.

    Attributes:
        stats: calls answered by the QP (``solves``), passed through unchanged
            (``passed``), or by the reserve shield's step (``fallbacks``).
        qp_stats: OSQP solves in all (``osqp``), and QP answers whose step
            the end-of-period check had to shrink (``shrunk``).
    """

    name = "qp"

    def __init__(self, spec: RobotSpec, margins: Margins | None = None, dt: float | None = None) -> None:
        if dt is not None:
            require(math.isfinite(dt) and dt > 0, "dt", f"must be a control period > 0 s, got {dt}")
        self.spec = spec
        self.reserve = ReserveShield(spec, margins)
        self.margins = self.reserve.margins
        self.dt = dt
        n = spec.n_wheels
        # G1: the constant ξ-part of every row, read off constraint_values column by column.
        self._g1 = np.asarray(constraint_values(spec, np.zeros((3, 3)), np.eye(3), self.margins)[1]).T.copy()
        self._jr = spec.jacobian / spec.wheel_radius
        kinds = [BINDING_NAMES.index(b) for b in _BLOCKS]
        # Stacked rows: n wheel speeds, then the 5n rows at the start, with ξ at the end, held at the end.
        self._kind = np.array([_WHEEL_SPEED] * n + [k for _ in range(3) for k in kinds for _ in range(n)])
        self._wheel = np.tile(np.arange(n), 1 + 3 * len(_BLOCKS))
        self._cost = sparse.triu(sparse.eye(3), format="csc")  # ½‖x‖² (the −q_c·x part is set per call)
        self._algebra = osqp.default_algebra()
        self.stats = {"solves": 0, "fallbacks": 0, "passed": 0}
        self.qp_stats = {"osqp": 0, "shrunk": 0}

    def __repr__(self) -> str:
        return f"QPShield({self.spec.name or 'robot'}, {self.margins})"

    # ------------------------------------------------------------ the rows
    def _end_values(self, q: np.ndarray, x: np.ndarray, dt: float) -> np.ndarray:
        """Every row at the end twist x, with ξ = (x − q)/T applied then held with none: (10n,), stacked order."""
        g0, g1 = constraint_values(self.spec, x, (x - q) / dt, self.margins, mechanics.wheel_speeds(self.spec, x))
        return np.concatenate([g0 + g1, g0])

    def _end_holds(self, q: np.ndarray, x: np.ndarray, dt: float) -> bool:
        """The reserve shield's end-of-period test of the step q -> x: every row at x, with ξ and with none, <= 0.

        The start rows and the wheel speeds need no test here: :meth:`_clamp`
        enforces them in closed form (σ and λ scaling, to rounding, as the
        reserve shield does), and they hold on the whole segment from q to x.
        """
        return not (self._end_values(q, x, dt) > 0).any()

    def _expansion(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """g0 at the twist x (envelope at its own wheel speeds) and its Jacobian D = ∂g0/∂x, (5n,) and (5n, 3)."""
        h = _STEP * (1.0 + np.abs(x))
        pts = np.concatenate([x[None], x + np.diag(h), x - np.diag(h)])
        g0, _ = constraint_values(
            self.spec, pts, np.zeros_like(pts), self.margins, mechanics.wheel_speeds(self.spec, pts)
        )
        return g0[0], ((g0[1:4] - g0[4:7]) / (2.0 * h[:, None])).T

    # ------------------------------------------------------------ the problem
    def _problem(self, a: np.ndarray) -> osqp.OSQP:
        """A new OSQP problem with constraint matrix ``a`` (dense pattern) for one call's solves.

        Each call sets up its own (≈ 0.1 ms, a small part of a solve), so its
        answer depends on its inputs alone: a batch gives each robot exactly
        what it gets alone, and a repeated call the same bits. Within the call
        each linearisation only updates the matrix's values, and each solve is
        warm-started from the last.
        """
        m = a.shape[0]
        pattern = sparse.csc_matrix((a.flatten(order="F"), np.tile(np.arange(m), 3), np.arange(4) * m), shape=a.shape)
        prob = osqp.OSQP(algebra=self._algebra)  # named: the default is looked up by trying imports, every time
        prob.setup(self._cost, np.zeros(3), pattern, np.full(m, -np.inf), np.full(m, np.inf), **_OSQP_SETTINGS)
        return prob

    def _solve(
        self, prob: osqp.OSQP | None, q: np.ndarray, qc: np.ndarray, rows: _EndRows, dt: float
    ) -> _Solution | None:
        """One QP, its working end rows linearised at ``rows.x_lin`` (on ``prob``, or a new one); None if OSQP fails."""
        n, w_max = self.spec.n_wheels, self.spec.motor.max_speed
        g1 = self._g1 / dt
        x_lin = rows.x_lin
        e0, d = self._expansion(x_lin)
        slack = _TIGHTEN * (1.0 + np.abs(e0))
        # Row by row, A x <= u: g0(q) + G1 (x − q)/T; e0 + D (x − x_lin) + G1 (x − q)/T; e0 + D (x − x_lin).
        a = np.vstack([self._jr, g1, d + g1, d])
        end = np.concatenate([-e0 + d @ x_lin + g1 @ q - slack, -e0 + d @ x_lin - slack])
        upper = np.concatenate([np.full(n, w_max), -rows.g0q + g1 @ q, np.where(rows.working, end, np.inf)])
        lower = np.concatenate([np.full(n, -w_max), np.full(len(upper) - n, -np.inf)])
        if prob is None:
            prob = self._problem(a)
        else:
            prob.update(Ax=a.flatten(order="F"))
        prob.update(q=-qc, l=lower, u=upper)
        res = prob.solve(raise_error=False)  # a failure falls back, in _one
        self.qp_stats["osqp"] += 1
        x = res.x
        if res.info.status_val not in _SOLVED or x is None or not np.all(np.isfinite(x)):
            return None
        k = int(np.argmax(np.abs(res.y) * np.linalg.norm(a, axis=1)))
        return _Solution(np.asarray(x, dtype=float), k, prob)

    # ------------------------------------------------------------ one robot
    def _one(self, q: np.ndarray, w: np.ndarray, qc: np.ndarray, dt: float) -> _Plan:
        """The plan for one sanitized robot state."""
        # λ and σ of the command, as every shield reports them (σ of the λ-scaled command).
        lam = float(velocity_reserve(self.spec, qc))
        xi = (qc * min(1.0, lam) - q) / dt
        g0, g1 = constraint_values(self.spec, q, xi, self.margins, w)
        if not (np.all(g0 <= 0) and np.all(np.isfinite(g1))):
            return self._fallback(q, w, qc, dt, infeasible=True)
        if float(velocity_reserve(self.spec, q)) < _OUTSIDE:
            return self._fallback(q, w, qc, dt, infeasible=False)  # past the speed limit: its pull back in
        rising = g1 > 0
        sigma = float(np.min(np.maximum(-g0[rising] / g1[rising], 0.0))) if np.any(rising) else math.inf
        if lam >= 1.0 and sigma >= 1.0 and self._end_holds(q, qc, dt):
            self.stats["passed"] += 1  # already feasible at both ends: its own projection
            return _Plan(qc.copy(), lam, sigma, 0, -1, False)
        sol = self._iterate(q, g0, qc, dt)
        if sol is None:
            return self._fallback(q, w, qc, dt, infeasible=False)
        self.stats["solves"] += 1
        x, row = self._clamp(q, sol.twist, g0, dt), sol.row
        if not self._end_holds(q, x, dt):
            x, row = self._shrink(q, x, dt)
        return _Plan(x, lam, sigma, int(self._kind[row]), int(self._wheel[row]), False)

    def _iterate(self, q: np.ndarray, g0q: np.ndarray, qc: np.ndarray, dt: float) -> _Solution | None:
        """Up to :data:`LINEARISATIONS` QPs; the end rows that failed join the working set, all linearised anew."""
        sol, rows = None, _EndRows(g0q, q, np.zeros(2 * g0q.size, dtype=bool))
        for _ in range(LINEARISATIONS):
            new = self._solve(sol and sol.problem, q, qc, rows, dt)
            if new is None:
                return sol  # the last solution, if any: the exact check and the shrink still apply
            sol = new
            failed = self._end_values(q, self._clamp(q, sol.twist, g0q, dt), dt) > 0
            if not failed.any():
                break
            rows = _EndRows(g0q, sol.twist, rows.working | failed)
        return sol

    def _shrink(self, q: np.ndarray, x: np.ndarray, dt: float) -> tuple[np.ndarray, int]:
        """The reserve shield's end-of-period bisection on q + s (x − q); returns the step and the worst end row."""
        self.qp_stats["shrunk"] += 1
        # The worst end row, in the stacked order (after the n wheel speeds and the 5n start rows).
        row = 6 * self.spec.n_wheels + int(np.argmax(self._end_values(q, x, dt)))
        lo, hi = 0.0, 1.0  # s = 0 (stay at q) holds at a feasible state; lo only ever moves to an s that holds
        for _ in range(_END_BISECTIONS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self._end_holds(q, q + mid * (x - q), dt) else (lo, mid)
        return q + lo * (x - q), row

    def _fallback(self, q: np.ndarray, w: np.ndarray, qc: np.ndarray, dt: float, infeasible: bool) -> _Plan:
        """The reserve shield's step: recovery where the state violates a limit, the pull back into the polytope."""
        self.stats["fallbacks"] += 1
        rep = (ref := self.reserve.filter(q, w, qc, dt)).report  # one robot: the report holds scalars
        return _Plan(
            ref.twist,
            float(rep.lam),
            float(rep.sigma),
            int(rep.binding),
            int(rep.binding_wheel),
            infeasible or bool(rep.state_infeasible),
        )

    def _clamp(self, q: np.ndarray, x: np.ndarray, g0: np.ndarray, dt: float) -> np.ndarray:
        """Remove the solver's last ~1e-9 of violation: scale ξ by its σ (< 1 only by a hair), then λ."""
        g1 = self._g1 @ ((x - q) / dt)
        rising = g1 > 0
        if np.any(rising):
            t = float(np.min(np.maximum(-g0[rising] / g1[rising], 0.0)))
            if t < 1.0:
                x = q + t * (x - q)
        peak = float(np.max(np.abs(self._jr @ x)))
        if peak > self.spec.motor.max_speed:
            x = x * (self.spec.motor.max_speed / peak)
        return x

    # ------------------------------------------------------------ protocol
    def filter(
        self,
        twist: np.ndarray,
        wheel_speeds: np.ndarray | None,
        command: np.ndarray,
        dt: float,
    ) -> ShieldResult:
        """One projection step; see :class:`shields.base.Shield`."""
        q, w, qc, bad = sanitize_state(self.spec, twist, wheel_speeds, command)
        batch = q.ndim == 2
        qs, ws, qcs = (q, w, qc) if batch else (q[None], w[None], qc[None])
        # A non-finite state was sanitized to rest; finish() then commands the stop.
        plans = [self._one(qk, wk, qck, dt) for qk, wk, qck in zip(qs, ws, qcs, strict=True)]
        q_next = np.array([p.twist for p in plans], dtype=float).reshape(qs.shape)
        lam = np.array([p.lam for p in plans], dtype=float)
        sigma = np.array([p.sigma for p in plans], dtype=float)
        binding = np.array([p.binding for p in plans], dtype=int)
        wheel = np.array([p.wheel for p in plans], dtype=int)
        infeasible = np.array([p.infeasible for p in plans], dtype=bool)
        if not batch:
            q_next, lam, sigma, binding, wheel, infeasible = (
                a[0] for a in (q_next, lam, sigma, binding, wheel, infeasible)
            )
        return finish(self.spec, qc, q_next, bad, lam, sigma, binding, wheel, infeasible)
