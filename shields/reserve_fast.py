"""The reserve shield's step for one robot in plain floats: the one-robot reference beside the batched one.

With the reference implementations selected (``KIWI_KERNELS=reference``, or
no numba), :class:`shields.reserve.ReserveShield` runs the batched numpy step
(the readable specification) for a batch and this one for a single robot;
every sum runs in the same order, so the two agree bit for bit (a property
test checks it), and anything unusual (a non-finite or huge input, an
infeasible state) goes to the batched path itself. The compiled one-robot
kernel (:mod:`shields.reserve_numba`) is tied to this path bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from kiwi_model.spec import RobotSpec
from shields.base import ShieldResult, result_for_one
from shields.constraints import _END_BISECTIONS, _OUTSIDE, _WHEEL_SPEED, Margins, _overflow_size, _table

__all__: list[str] = []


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
                float(tab.g0_q[k, 0]),
                float(tab.g0_q[k, 1]),
                float(tab.g0_q[k, 2]),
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
        self.p_max = float(np.max(np.abs(tab.g0_q)))
        # Below this (sum of |inputs|, and of |a0| + |ξ|) no row can overflow, so every
        # row is finite and the loop needs no per-row isfinite checks.
        self.big = _overflow_size(tab)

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
        for k, ((r0, r1, rc, d0, d1, d2, tie, p0, p1, p2), e) in enumerate(
            zip(self.rows, self._envelope(w), strict=True)
        ):
            a = a0x * r0 + a0y * r1 + rc + (q0 * p0 + q1 * p1 + q2 * p2) + e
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
        wn = self._speeds(n0, n1, n2)
        peak = max(map(abs, wn))
        if peak > 0 and self.w_max / peak < 1.0:
            peak_q = max(map(abs, self._speeds(q0, q1, q2)))
            if peak_q > 0 and self.w_max / peak_q < _OUTSIDE:
                # The state itself is past the velocity limit (an odometry reading): the batched
                # path pulls it back in, its acceleration checked like any other.
                return self.slow(twist, wheel_speeds, command, dt)
            ln = self.w_max / peak  # past it by rounding only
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
            r0, r1, rc, d0, d1, d2, _, p0, p1, p2 = rows[k]
            base = a0x * r0 + a0y * r1 + rc + (e0 * p0 + e1 * p1 + e2 * p2) + env[k]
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
            r0, r1, rc, d0, d1, d2, _, p0, p1, p2 = rows[k]
            if k < split:
                base = a0x * r0 + a0y * r1 + rc + (e0 * p0 + e1 * p1 + e2 * p2)
            else:
                if env is None:
                    env = self._envelope(self._speeds(e0, e1, e2))
                base = a0x * r0 + a0y * r1 + rc + (e0 * p0 + e1 * p1 + e2 * p2) + env[k]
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
        exactly c0 + c1 s + c2 s² (the roller drag's term, linear in the twist,
        adds to c0 and c1); a torque row adds its envelope term, which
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
            + self.p_max * (m0 + m1 + m2)
        )
        slack = 1e-7 * size + 1e-12
        live = []
        for k, ((r0, r1, rc, d0, d1, d2, _, p0, p1, p2), e) in enumerate(zip(self.rows, bound, strict=True)):
            c0 = r0 * ax0 + r1 * ay0 + rc + (p0 * q0 + p1 * q1 + p2 * q2) + e
            c1_hold = r0 * ax1 + r1 * ay1 + (p0 * u0 + p1 * u1 + p2 * u2)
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
