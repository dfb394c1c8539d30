"""Compiled kernels (numba) of the reserve shield step, for one robot and for a batch.

The readable implementations stay the specification: the batched numpy
step :meth:`shields.reserve.ReserveShield._filter_batch` and its one-robot
twin in :mod:`shields.reserve_fast`. The kernels here run the same
floating-point operations in the same order, robot by robot (numpy's rules
and the shared pieces are in :mod:`shields.sigma_numba`), so the result is
the same bit for bit, report included; ``tests/shields/test_shield_kernels.py``
checks it on the presets, on generated robots and on the unusual branches
(infeasible states and the recovery, the pull back inside the speed limit,
NaN and huge inputs).

One difference in the work, not in the result: the end-of-period
bisection tries only the rows that can exceed zero over the bisected
interval (:func:`_live_rows`, the screening of :mod:`shields.reserve_fast`,
float for float) and stops at the first violated row. Its test is whether
any row is above zero, which neither the order of the rows nor rows that
stay below zero can change. When a single row is live (nearly every
bisection), :func:`_bisect_row` halves with that row alone, two halvings
at a time (the same midpoints and row floats, three independent
evaluations instead of a chain of two).

The helpers compile without numba's reference counting
(:data:`shields.sigma_numba.helper`), the batch loop included
(:func:`_reserve_rows`): only the kernels that allocate their work
buffers count references, once a call.
"""

from __future__ import annotations

import numpy as np

from shields.base import BINDING_NAMES, ShieldResult, one_robot_arrays, result_for_one
from shields.constraints import _END_BISECTIONS, _OUTSIDE
from shields.sigma_numba import (
    _BIG,
    _CX,
    _CY,
    _D_MAX,
    _DRIFT,
    _G0C,
    _G0QX,
    _G0QY,
    _G0QZ,
    _G0X,
    _G0Y,
    _INF,
    _JAC,
    _KIND,
    _KTAU,
    _N,
    _Q_MAX,
    _R,
    _R0_MAX,
    _R1_MAX,
    _RC_MAX,
    _TAU_P,
    _TAU_S,
    _W0,
    _WHEEL,
    Packed,
    _argmax,
    _batch_inputs,
    _batch_result,
    _detail,
    _detail_once,
    _drag,
    _envelope,
    _finish_once,
    _g0,
    _g0_once,
    _g1,
    _lam_of,
    _np_max,
    _np_min,
    _np_min_acc,
    _ratio,
    _report_arrays,
    _sanitize_once,
    _speeds,
    _work,
    check_helpers,
    helper,
    inlined,
    jit,
)

__all__ = ["reserve_batch", "reserve_one"]

#: SHA-256 of shields/sigma_numba.py, whose helpers this module's cached kernels contain (see check_helpers).
SIGMA_NUMBA_SHA256 = "020c3655bedd5cae713bd0a0491765034c20a16cda93a21158eed51d2a62c51a"
check_helpers(SIGMA_NUMBA_SHA256, "shields/reserve_numba.py")

_WHEEL_SPEED = BINDING_NAMES.index("wheel_speed")


# ---------------------------------------------------------------- the end of the period
@helper
def _end_values(
    tab: np.ndarray,
    model: np.ndarray,
    q: tuple[float, float, float],
    t: tuple[float, float, float],
    s: float,
    g1: np.ndarray,
    hold: bool,
    w: np.ndarray,
    out: np.ndarray,
) -> bool:
    """ReserveShield._end_violation at scale s into out; whether some row is > 0."""
    e0, e1, e2 = q[0] + s * (t[0] - q[0]), q[1] + s * (t[1] - q[1]), q[2] + s * (t[2] - q[2])
    _speeds(model, e0, e1, e2, w)
    _g0_once(tab, model, e0, e1, e2, w, out)
    violated = False
    for k in range(5 * int(model[_N])):
        applied = out[k] + s * g1[k]
        v = _np_max(out[k], applied) if hold else applied
        out[k] = v
        if v > 0:
            violated = True
    return violated


@helper
def _quadratic_top(c0: float, c1: float, c2: float, s_hi: float) -> float:
    """The largest value of c0 + c1 s + c2 s² over s in [0, s_hi] (shields.reserve_fast's)."""
    top = c0 + s_hi * (c1 + s_hi * c2)
    top = c0 if c0 > top else top
    # The vertex, where it lies inside (0, s_hi); computed either way (no branch: a division by 0 is harmless).
    sv = -c1 / (2 * c2)
    vertex = c0 + sv * (c1 + sv * c2)
    inside = (c2 < 0) & (-c1 > 0) & (-c1 < -2 * c2 * s_hi)
    return vertex if inside & (vertex > top) else top


@helper
def _live_rows(
    tab: np.ndarray,
    model: np.ndarray,
    q: tuple[float, float, float],
    t: tuple[float, float, float],
    s_hi: float,
    x: tuple[float, float, float],
    g1: np.ndarray,
    hold: bool,
    env: np.ndarray,
    live: np.ndarray,
) -> int:
    """_ScalarReserve._live_rows: the rows that may exceed 0 at the period's end for a scale in [0, s_hi].

    The rest stay below 0 at every scale by more than rounding (the bound and
    its floats are the reference's), so the bisection, which only asks
    whether some row is > 0, may leave them out. Fills live[:count] in
    ascending order and returns count.
    """
    n = int(model[_N])
    q0, q1, q2 = q
    u0, u1, u2 = t[0] - q0, t[1] - q1, t[2] - q2
    cx, cy = model[_CX], model[_CY]
    # a0x(s) = −(q2 + s u2)(q1 + s u1) − cx (q2 + s u2)², a0y(s) = (q2 + s u2)(q0 + s u0) − cy (q2 + s u2)².
    ax0, ax1, ax2 = -q2 * q1 - cx * q2 * q2, -(q2 * u1 + u2 * q1) - 2 * cx * q2 * u2, -u2 * u1 - cx * u2 * u2
    ay0, ay1, ay2 = q2 * q0 - cy * q2 * q2, (q2 * u0 + u2 * q0) - 2 * cy * q2 * u2, u2 * u0 - cy * u2 * u2
    m0, m1, m2 = abs(q0) + s_hi * abs(u0), abs(q1) + s_hi * abs(u1), abs(q2) + s_hi * abs(u2)
    tau_p, tau_s, w0, kt, r = model[_TAU_P], model[_TAU_S], model[_W0], model[_KTAU], model[_R]
    w_top = 0.0
    for i in range(n):
        j = _JAC + 3 * i
        j0, j1, j2 = model[j], model[j + 1], model[j + 2]
        # ω_i is linear in s: its largest |ω_i| on [0, s_hi] is at an end.
        wa = abs((q0 * j0 + q1 * j1 + q2 * j2) / r)
        wb = abs(((q0 + s_hi * u0) * j0 + (q1 + s_hi * u1) * j1 + (q2 + s_hi * u2) * j2) / r)
        mw = wa if wa > wb else wb
        w_top = mw if mw > w_top else w_top
        line = tau_s * (1.0 - mw / w0)
        env[3 * n + i] = env[4 * n + i] = -kt * (line if line < tau_p else tau_p)
    # One slack for all rows, from the largest coefficients: larger only keeps more rows live.
    size = (
        model[_R0_MAX] * (m2 * m1 + abs(cx) * m2 * m2)
        + model[_R1_MAX] * (m2 * m0 + abs(cy) * m2 * m2)
        + model[_RC_MAX]
        + kt * (tau_p + tau_s * (1.0 + w_top / w0))
        + s_hi * model[_D_MAX] * (abs(x[0]) + abs(x[1]) + abs(x[2]))
        + model[_Q_MAX] * (m0 + m1 + m2)
    )
    slack = 1e-7 * size + 1e-12
    for k in range(3 * n):
        env[k] = 0.0
    # Two passes: whether each row is live (no branch, so the rows can share vector instructions), then the list.
    for k in range(5 * n):
        c0 = tab[_G0X, k] * ax0 + tab[_G0Y, k] * ay0 + tab[_G0C, k] + _drag(tab, k, q0, q1, q2) + env[k]
        c1_hold = tab[_G0X, k] * ax1 + tab[_G0Y, k] * ay1 + _drag(tab, k, u0, u1, u2)
        c2 = tab[_G0X, k] * ax2 + tab[_G0Y, k] * ay2
        # The row with s ξ applied, and held with none: both must stay below 0.
        applied = _quadratic_top(c0, c1_hold + g1[k], c2, s_hi) + slack >= 0
        held = _quadratic_top(c0, c1_hold, c2, s_hi) + slack >= 0
        live[k] = applied | (hold & held)
    count = 0
    for k in range(5 * n):
        if live[k]:
            live[count] = k
            count += 1
    return count


@helper
def _end_violated(
    tab: np.ndarray,
    model: np.ndarray,
    q: tuple[float, float, float],
    t: tuple[float, float, float],
    s: float,
    g1: np.ndarray,
    hold: bool,
    w: np.ndarray,
    live: np.ndarray,
    count: int,
    first: int,
) -> int:
    """A row of live[:count] violated at the period's end at scale s (−1 if none): the bisection's test.

    Whether some row is > 0 does not depend on the order the rows are tried
    in, so this tries ``first`` (the row that failed last) first, stops at
    the first violated row and computes the wheel speeds only if it reaches
    a torque row. Each row is the float :func:`_end_values` gives it.
    """
    n = int(model[_N])
    e0, e1, e2 = q[0] + s * (t[0] - q[0]), q[1] + s * (t[1] - q[1]), q[2] + s * (t[2] - q[2])
    a0x = -e2 * e1 - e2 * e2 * model[_CX]
    a0y = e2 * e0 - e2 * e2 * model[_CY]
    envelope = False
    for j in range(-1, count):
        k = first if j < 0 else live[j]
        if j >= 0 and k == first:
            continue
        base = a0x * tab[_G0X, k] + a0y * tab[_G0Y, k] + tab[_G0C, k] + _drag(tab, k, e0, e1, e2)
        if k < 3 * n:
            base = base + 0.0
        else:
            if not envelope:  # w[i] becomes −τ_hi of wheel i, w[n + i] its τ_lo
                _speeds(model, e0, e1, e2, w)
                for i in range(n):
                    w[i], w[n + i] = _envelope(model, w[i])
                envelope = True
            base = base + w[k - 3 * n]
        applied = base + s * g1[k]
        v = _np_max(base, applied) if hold else applied
        if v > 0:
            return k
    return -1


@helper
def _end_row(model: np.ndarray, c: tuple[float, ...], mid: float, torque: bool, upper: bool, hold: bool) -> bool:
    """Whether the row of coefficients c (see :func:`_bisect_row`) is > 0 at the period's end at scale mid."""
    q0, q1, q2, u0, u1, u2, cx, cy, r, gx, gy, gc, dx, dy, dz, j0, j1, j2, g1k = c
    e0, e1, e2 = q0 + mid * u0, q1 + mid * u1, q2 + mid * u2
    a0x = -e2 * e1 - e2 * e2 * cx
    a0y = e2 * e0 - e2 * e2 * cy
    base = a0x * gx + a0y * gy + gc + (e0 * dx + e1 * dy + e2 * dz)
    if torque:  # the envelope term of this wheel, at its speed as _speeds computes it
        neg_hi, tau_lo = _envelope(model, (e0 * j0 + e1 * j1 + e2 * j2) / r)
        base = base + (neg_hi if upper else tau_lo)
    else:
        base = base + 0.0
    applied = base + mid * g1k
    v = _np_max(base, applied) if hold else applied
    return v > 0


@helper
def _bisect_row(
    tab: np.ndarray,
    model: np.ndarray,
    q: tuple[float, float, float],
    t: tuple[float, float, float],
    s: float,
    g1k: float,
    hold: bool,
    k: int,
) -> float:
    """_end_scale's bisection when row k is the only live one: each halving's row is _end_violated's float.

    The interval's direction and the row's coefficients are read once, and a
    torque row computes only its own wheel's speed and envelope. Two halvings
    at a time: the second one's midpoint is one of two, both tried beside
    the first (three independent evaluations instead of two in a chain);
    every midpoint is the float the one-at-a-time halving computes.
    """
    n = int(model[_N])
    q0, q1, q2 = q
    j = _JAC + 3 * ((k - 3 * n) % n)
    u0, u1, u2 = t[0] - q0, t[1] - q1, t[2] - q2
    head = (q0, q1, q2, u0, u1, u2, model[_CX], model[_CY], model[_R], tab[_G0X, k], tab[_G0Y, k], tab[_G0C, k])
    c = (*head, tab[_G0QX, k], tab[_G0QY, k], tab[_G0QZ, k], model[j], model[j + 1], model[j + 2], g1k)
    torque, upper = k >= 3 * n, k < 4 * n  # a torque row: −τ_hi (upper) or τ_lo of wheel (k − 3n) mod n
    lo, hi = 0.0, s
    for _ in range(_END_BISECTIONS // 2):
        mid = 0.5 * (lo + hi)
        left, right = 0.5 * (lo + mid), 0.5 * (mid + hi)
        at_mid = _end_row(model, c, mid, torque, upper, hold)
        at_left = _end_row(model, c, left, torque, upper, hold)
        at_right = _end_row(model, c, right, torque, upper, hold)
        if at_mid:
            hi = mid
            lo, hi = (lo, left) if at_left else (left, hi)
        else:
            lo = mid
            lo, hi = (lo, right) if at_right else (right, hi)
    if _END_BISECTIONS % 2:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if _end_row(model, c, mid, torque, upper, hold) else (mid, hi)
    return lo


@helper
def _end_scale(
    tab: np.ndarray,
    model: np.ndarray,
    q: tuple[float, float, float],
    t: tuple[float, float, float],
    s: float,
    x: tuple[float, float, float],
    infeasible: bool,
    hold: bool,
    g1: np.ndarray,
    g_end: np.ndarray,
    w_end: np.ndarray,
    env: np.ndarray,
    live: np.ndarray,
) -> tuple[float, int]:
    """ReserveShield._end_scale for one robot: (scale, the row that bound at the end or -1).

    g1 holds the rows' g1 for ξ = x (as :func:`_detail` leaves it); the rest are work buffers.
    """
    if infeasible or not s > 0:
        return s, -1
    m = 5 * int(model[_N])
    if not _end_values(tab, model, q, t, s, g1, hold, w_end, g_end):
        return s, -1
    end_row = first = _argmax(g_end, m)
    size = abs(q[0]) + abs(q[1]) + abs(q[2]) + abs(t[0]) + abs(t[1]) + abs(t[2])
    size += abs(x[0]) + abs(x[1]) + abs(x[2]) + abs(q[2] * q[1]) + abs(q[2] * q[0]) + q[2] * q[2]
    if size < model[_BIG]:  # no row can overflow: the reference's screening holds
        count = _live_rows(tab, model, q, t, s, x, g1, hold, env, live)
    else:
        count = m
        for k in range(m):
            live[k] = k
    if count == 1 and live[0] == first:  # the usual case: one row can bind over the interval
        return _bisect_row(tab, model, q, t, s, g1[first], hold, first), end_row
    lo, hi = 0.0, s
    for _ in range(_END_BISECTIONS):
        mid = 0.5 * (lo + hi)
        k = _end_violated(tab, model, q, t, mid, g1, hold, w_end, live, count, first)
        if k < 0:
            lo = mid
        else:
            hi, first = mid, k
    return lo, end_row


_end_scale_once = inlined(_end_scale)


@helper
def _brake(
    tab: np.ndarray,
    model: np.ndarray,
    q0: float,
    q1: float,
    q2: float,
    w: np.ndarray,
    dt: float,
    brake: bool,
    g0: np.ndarray,
) -> tuple[float, float, float]:
    """ReserveShield._brake for one robot: the recovery's next twist."""
    _g0(tab, model, q0, q1, q2, w, g0)
    m = 5 * int(model[_N])
    r_min = _INF
    if brake:
        x0, x1, x2 = -q0 / dt, -q1 / dt, -q2 / dt
        for k in range(m):
            r = _ratio(g0[k], _g1(tab, k, x0, x1, x2)) if g0[k] <= 0 else _INF
            r_min = _np_min_acc(r_min, r)
        f = _np_min(1.0, r_min)
        return q0 * (1.0 - f), q1 * (1.0 - f), q2 * (1.0 - f)
    # The coasting acceleration: −a0(q), α = 0, plus the roller drag's own K q (coasting_accel).
    k = _DRIFT
    c0 = -(-q2 * q1 - q2 * q2 * model[_CX]) + (q0 * model[k] + q1 * model[k + 1] + q2 * model[k + 2])
    c1 = -(q2 * q0 - q2 * q2 * model[_CY]) + (q0 * model[k + 3] + q1 * model[k + 4] + q2 * model[k + 5])
    c2 = 0.0 + (q0 * model[k + 6] + q1 * model[k + 7] + q2 * model[k + 8])
    t0, t1, t2 = -q0 / dt - c0, -q1 / dt - c1, -q2 / dt - c2  # toward rest, from coasting
    for k in range(m):
        base = g0[k] + _g1(tab, k, c0, c1, c2)
        r = _ratio(base, _g1(tab, k, t0, t1, t2)) if base <= 0 else _INF
        r_min = _np_min_acc(r_min, r)
    f = _np_min(1.0, r_min)
    return q0 + dt * (c0 + f * t0), q1 + dt * (c1 + f * t1), q2 + dt * (c2 + f * t2)


@helper
def _pull_in(
    tab: np.ndarray,
    model: np.ndarray,
    q: tuple[float, float, float],
    w: np.ndarray,
    nq: tuple[float, float, float],
    infeasible: bool,
    dt: float,
    hold: bool,
    work: np.ndarray,
    live: np.ndarray,
) -> tuple[float, float, float]:
    """ReserveShield._pull_in for one robot: q_next inside the velocity limit (work: :func:`_reserve_row`'s)."""
    g0, g1, g_end, w_end, ws = work[0], work[1], work[2], work[3], work[4]
    _speeds(model, nq[0], nq[1], nq[2], ws)
    lam_next = _lam_of(model, ws)
    f = _np_min(1.0, lam_next)
    i0, i1, i2 = nq[0] * f, nq[1] * f, nq[2] * f
    if not lam_next < 1.0 or infeasible:
        return i0, i1, i2
    _speeds(model, q[0], q[1], q[2], ws)
    if not _lam_of(model, ws) < _OUTSIDE:
        return i0, i1, i2
    x = ((i0 - q[0]) / dt, (i1 - q[1]) / dt, (i2 - q[2]) / dt)
    sigma = _detail(tab, model, q[0], q[1], q[2], x[0], x[1], x[2], w, g0, g1)[0]
    s, _ = _end_scale(tab, model, q, (i0, i1, i2), _np_min(1.0, sigma), x, infeasible, hold, g1, g_end, w_end, ws, live)
    if s < 1.0:
        return q[0] + s * (i0 - q[0]), q[1] + s * (i1 - q[1]), q[2] + s * (i2 - q[2])
    return i0, i1, i2


# ---------------------------------------------------------------- the reserve shield step
@helper
def _reserve_row(
    tab: np.ndarray,
    model: np.ndarray,
    q_src: np.ndarray,
    qc_src: np.ndarray,
    row: int,
    w_src: np.ndarray,
    w_row: int,
    dt: float,
    hold: bool,
    brake: bool,
    work: np.ndarray,
    live: np.ndarray,
    out: np.ndarray,
) -> tuple[float, float, float, int, int, bool, bool]:
    """ReserveShield._filter_batch for robot ``row``: out[row] = (q_next, ω_set); (λ, σ, correction, binding, ...).

    work: the buffers of :func:`shields.sigma_numba._work`, one line each (one argument keeps the calls cheap).
    """
    g0, g1, g_end, w_end, ws, w = work[0], work[1], work[2], work[3], work[4], work[5]
    q0, q1, q2, c0, c1, c2, bad = _sanitize_once(model, q_src, qc_src, row, w_src, w_row, w)
    q = (q0, q1, q2)
    _speeds(model, c0, c1, c2, ws)
    lam = _lam_of(model, ws)
    f = _np_min(1.0, lam)
    t = (c0 * f, c1 * f, c2 * f)
    x = ((t[0] - q0) / dt, (t[1] - q1) / dt, (t[2] - q2) / dt)
    sigma, binding, wheel, infeasible = _detail_once(tab, model, q0, q1, q2, x[0], x[1], x[2], w, g0, g1)
    s, end_row = _end_scale_once(tab, model, q, t, _np_min(1.0, sigma), x, infeasible, hold, g1, g_end, w_end, ws, live)
    nq = (q0 + s * (t[0] - q0), q1 + s * (t[1] - q1), q2 + s * (t[2] - q2))
    if end_row >= 0:
        binding, wheel = int(tab[_KIND, end_row]), int(tab[_WHEEL, end_row])
    if infeasible:
        nq = _brake(tab, model, q0, q1, q2, w, dt, brake, g0)
    nq = _pull_in(tab, model, q, w, nq, infeasible, dt, hold, work, live)
    if sigma >= 1.0 and lam < 1.0:
        _speeds(model, c0, c1, c2, ws)
        for i in range(int(model[_N])):
            ws[i] = abs(ws[i])
        binding, wheel = _WHEEL_SPEED, _argmax(ws, int(model[_N]))
    correction, binding, wheel, infeasible, intervened = _finish_once(
        model, (c0, c1, c2), nq, bad, binding, wheel, infeasible, out, row
    )
    return lam, sigma, correction, binding, wheel, infeasible, intervened


@jit
def _reserve_one_kernel(
    tab: np.ndarray,
    model: np.ndarray,
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    dt: float,
    hold: bool,
    brake: bool,
    out: np.ndarray,
) -> tuple[float, float, float, int, int, bool, bool]:
    work = _work(tab)
    live = np.empty(tab.shape[1], dtype=np.int64)
    n = w.shape[0]
    w2, q2, qc2, out2 = w.reshape((1, n)), q.reshape((1, 3)), qc.reshape((1, 3)), out.reshape((1, out.shape[0]))
    return _reserve_row(tab, model, q2, qc2, 0, w2, 0 if n > 0 else -1, dt, hold, brake, work, live, out2)


@jit
def _reserve_batch_kernel(
    tab: np.ndarray,
    model: np.ndarray,
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    dt: float,
    hold: bool,
    brake: bool,
    out: np.ndarray,
    lam: np.ndarray,
    sigma: np.ndarray,
    correction: np.ndarray,
    binding: np.ndarray,
    wheel: np.ndarray,
    infeasible: np.ndarray,
    intervened: np.ndarray,
) -> None:
    live = np.empty(tab.shape[1], dtype=np.int64)
    _reserve_rows(
        tab,
        model,
        q,
        w,
        qc,
        dt,
        hold,
        brake,
        _work(tab),
        live,
        out,
        (lam, sigma, correction),
        (binding, wheel),
        (infeasible, intervened),
    )


@helper
def _reserve_rows(
    tab: np.ndarray,
    model: np.ndarray,
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    dt: float,
    hold: bool,
    brake: bool,
    work: np.ndarray,
    live: np.ndarray,
    out: np.ndarray,
    floats: tuple[np.ndarray, np.ndarray, np.ndarray],
    ints: tuple[np.ndarray, np.ndarray],
    flags: tuple[np.ndarray, np.ndarray],
) -> None:
    """The batch loop of :func:`_reserve_batch_kernel`, in a helper: no reference counting per robot.

    floats: λ, σ, correction; ints: binding, wheel; flags: infeasible, intervened.
    """
    lam, sigma, correction = floats
    binding, wheel = ints
    infeasible, intervened = flags
    given = w.shape[1] > 0  # else w is (1, 0): wheel speeds from each twist
    for i in range(q.shape[0]):
        res = _reserve_row(tab, model, q, qc, i, w, i if given else -1, dt, hold, brake, work, live, out)
        lam[i], sigma[i], correction[i] = res[0], res[1], res[2]
        binding[i], wheel[i], infeasible[i], intervened[i] = res[3], res[4], res[5], res[6]


def reserve_one(
    p: Packed,
    hold: bool,
    brake: bool,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    """The reserve shield step for one robot, compiled (the same result as ReserveShield's own paths)."""
    q, w, qc = one_robot_arrays(p.n, twist, wheel_speeds, command)
    out = np.empty(3 + p.n)
    lam, sigma, corr, binding, wheel, infeasible, intervened = _reserve_one_kernel(
        p.tab, p.model, q, w, qc, float(dt), hold, brake, out
    )
    return result_for_one(out[:3], out[3:], lam, sigma, intervened, corr, binding, wheel, infeasible)


def reserve_batch(
    p: Packed,
    hold: bool,
    brake: bool,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    """The reserve shield step for a batch (N, 3) (any leading axes), compiled; row by row as ReserveShield's."""
    q, w, qc, lead = _batch_inputs(p, twist, wheel_speeds, command)
    count = q.shape[0]
    out = np.empty((count, 3 + p.n))
    report = _report_arrays(count)
    _reserve_batch_kernel(p.tab, p.model, q, w, qc, float(dt), hold, brake, out, *report)
    return _batch_result(p, out, lead, report)
