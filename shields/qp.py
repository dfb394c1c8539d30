"""A quadratic-programming safety filter over the same feasible set: the peer the reserve shield is timed against.

Where the reserve shield scales the command (by λ, then its acceleration by
σ), :class:`QPShield` projects it: the twist closest to the command that
satisfies every one of MODEL.md's linear constraints at the current state,

    minimise ‖q_next − q_c‖²
    subject to  |J q_next / r| <= Ω_max                      (wheel speeds)
                g0(q, ω) + G1 (q_next − q) / T <= 0          (slip, tipover, torque)

with g0 and the constant matrix G1 from :func:`shields.reserve.constraint_values`
(the rows ``[tipover, slip+, slip−, τ_hi, τ_lo] × n``, the physics written
once). This is the control-barrier-function style filter a robotics user would
write with a QP solver: here OSQP, with one persistent problem whose matrix
never changes (only the linear cost and the bounds do), warm-started from the
previous step's solution, polished, and solved to tight tolerances.

It keeps the command's magnitude where the reserve shield keeps its direction,
so its correction is the smallest possible (never more than the reserve
shield's). Where the current state already violates a limit there is no
feasible point (the QP is infeasible); there, and if the solver fails, it does
what the reserve shield does (brake as hard as the limits that still hold
allow).
"""

from __future__ import annotations

import math

import numpy as np
import osqp
import scipy.sparse as sparse

from kiwi_model.config import require
from kiwi_model.spec import RobotSpec
from shields.base import BINDING_NAMES, ShieldResult, finish, sanitize_state
from shields.reserve import Margins, ReserveShield, constraint_values, velocity_reserve

__all__ = ["QPShield"]

_WHEEL_SPEED = BINDING_NAMES.index("wheel_speed")
#: constraint_values' row blocks, in order, each n rows long.
_BLOCKS = ("tipover", "slip", "slip", "torque", "torque")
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


class QPShield:
    """Minimum-norm projection of the command onto MODEL.md's feasible set, solved with OSQP.

    Same protocol as every shield (:class:`shields.base.Shield`); a batch is
    solved robot by robot through the one persistent problem. The report's
    ``lam`` and ``sigma`` are those of the command (as every shield reports
    them), ``binding`` is the constraint that pushes hardest on the solution
    (largest ``|y_i| ‖A_i‖`` of the OSQP duals).

    Args:
        spec: the robot.
        margins: :class:`shields.reserve.Margins`; default the reserve shield's
            default, so both shields guard the same set.
        dt: the control period T [s] the constraint matrix is built for; default
            the first ``filter`` call's. Another ``dt`` later is allowed (one
            matrix update).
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
        self._kind = np.concatenate([[_WHEEL_SPEED] * n] + [[BINDING_NAMES.index(b)] * n for b in _BLOCKS])
        self._wheel = np.tile(np.arange(n), 1 + len(_BLOCKS))
        self._prob: osqp.OSQP | None = None
        self._prob_dt = math.nan
        self.stats = {"solves": 0, "fallbacks": 0, "passed": 0}

    def __repr__(self) -> str:
        return f"QPShield({self.spec.name or 'robot'}, {self.margins})"

    # ------------------------------------------------------------ the problem
    def _matrix(self, dt: float) -> np.ndarray:
        """A = [J / r; G1 / T] (dense), rows: n wheel speeds, then constraint_values' 5n rows."""
        return np.vstack([self._jr, self._g1 / dt])

    def _problem(self, dt: float) -> osqp.OSQP:
        """The persistent OSQP problem for period ``dt`` (built once; a new ``dt`` updates A's values)."""
        if self._prob is None:
            a = sparse.csc_matrix(self._matrix(self.dt or dt))
            self._a_pattern = a
            m = a.shape[0]
            self._prob = osqp.OSQP()
            self._prob.setup(
                sparse.triu(sparse.eye(3), format="csc"),
                np.zeros(3),
                a,
                np.full(m, -np.inf),
                np.full(m, np.inf),
                **_OSQP_SETTINGS,
            )
            self._prob_dt = self.dt or dt
        if dt != self._prob_dt:
            dense = self._matrix(dt)
            pat = self._a_pattern
            rows = pat.indices
            cols = np.repeat(np.arange(pat.shape[1]), np.diff(pat.indptr))
            self._prob.update(Ax=dense[rows, cols])
            self._prob_dt = dt
        return self._prob

    def _bounds(self, g0: np.ndarray, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(l, u) of A q_next at a state whose constraint offsets are g0."""
        w_max = self.spec.motor.max_speed
        n = self.spec.n_wheels
        upper = np.concatenate([np.full(n, w_max), -g0 + self._g1 @ q / dt])
        lower = np.concatenate([np.full(n, -w_max), np.full(len(g0), -np.inf)])
        return lower, upper

    # ------------------------------------------------------------ one robot
    def _one(self, q: np.ndarray, w: np.ndarray, qc: np.ndarray, dt: float) -> tuple:
        """(q_next, λ, σ, binding, wheel, infeasible) for one sanitized robot state."""
        # λ and σ of the command, as every shield reports them (σ of the λ-scaled command).
        lam = float(velocity_reserve(self.spec, qc))
        xi = (qc * min(1.0, lam) - q) / dt
        g0, g1 = constraint_values(self.spec, q, xi, self.margins, w)
        if not (np.all(g0 <= 0) and np.all(np.isfinite(g1))):
            return self._fallback(q, w, qc, dt, infeasible=True)
        rising = g1 > 0
        sigma = float(np.min(np.maximum(-g0[rising] / g1[rising], 0.0))) if np.any(rising) else math.inf
        if lam >= 1.0 and sigma >= 1.0:
            self.stats["passed"] += 1  # already feasible: its own projection
            return qc.copy(), lam, sigma, 0, -1, False
        prob = self._problem(dt)
        lower, upper = self._bounds(g0, q, dt)
        prob.update(q=-qc, l=lower, u=upper)
        res = prob.solve(raise_error=False)  # a failure falls back, below
        self.stats["solves"] += 1
        x = res.x
        if res.info.status_val not in _SOLVED or x is None or not np.all(np.isfinite(x)):
            return self._fallback(q, w, qc, dt, infeasible=False)
        x = self._clamp(q, np.asarray(x, dtype=float), g0, dt)
        k = int(np.argmax(np.abs(res.y) * self._row_norms(dt)))
        return x, lam, sigma, int(self._kind[k]), int(self._wheel[k]), False

    def _fallback(self, q: np.ndarray, w: np.ndarray, qc: np.ndarray, dt: float, infeasible: bool) -> tuple:
        """The reserve shield's step: it brakes where the state already violates a limit."""
        self.stats["fallbacks"] += 1
        rep = (ref := self.reserve.filter(q, w, qc, dt)).report
        return ref.twist, rep.lam, rep.sigma, rep.binding, rep.binding_wheel, infeasible or rep.state_infeasible

    def _row_norms(self, dt: float) -> np.ndarray:
        cache = self.__dict__.setdefault("_norms", {})
        if dt not in cache:
            cache[dt] = np.linalg.norm(self._matrix(dt), axis=1)
        return cache[dt]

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
        out = [self._one(qk, wk, qck, dt) for qk, wk, qck in zip(qs, ws, qcs, strict=True)]
        cols = list(zip(*out, strict=True))
        q_next = np.array(cols[0], dtype=float).reshape(qs.shape)
        lam, sigma = np.array(cols[1], dtype=float), np.array(cols[2], dtype=float)
        binding, wheel = np.array(cols[3], dtype=int), np.array(cols[4], dtype=int)
        infeasible = np.array(cols[5], dtype=bool)
        if not batch:
            q_next, lam, sigma, binding, wheel, infeasible = (
                a[0] for a in (q_next, lam, sigma, binding, wheel, infeasible)
            )
        return finish(self.spec, qc, q_next, bad, lam, sigma, binding, wheel, infeasible)
