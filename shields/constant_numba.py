"""Compiled kernels (numba) of the raw base (``none``) and the constant boxes, for one robot and for a batch.

The specification is :class:`shields.constant.NoShield` and
:class:`shields.constant.ConstantLimitShield` (numpy, batched); the kernels
here run their floats in their order, robot by robot, including the λ and σ
their reports carry (the exact model boundary, as there), so the results
agree bit for bit (``tests/shields/test_shield_kernels.py``). ``np.clip`` is
``minimum(maximum(x, lo), hi)`` with numpy's NaN rule; the shared pieces are
in :mod:`shields.sigma_numba`.

As in :mod:`shields.reserve_numba`, the step of a robot and the batch loop
are helpers without numba's reference counting, the pieces run once a robot
are inlined into them (:data:`shields.sigma_numba.once`), the work buffers travel as one array,
and only the kernels that allocate them count references, once a call.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from shields.base import BINDING_NAMES, ShieldResult, one_robot_arrays, result_for_one
from shields.sigma_numba import (
    _JAC,
    _N,
    _R,
    _WMAX,
    Packed,
    _batch_inputs,
    _batch_result,
    _detail_once,
    _finish_once,
    _lam_of,
    _np_max,
    _np_max_acc,
    _np_min,
    _np_min_acc,
    _report_arrays,
    _sanitize_once,
    _speeds,
    _work,
    check_helpers,
    helper,
    jit,
    once,
)

__all__ = ["box_batch", "box_one", "box_params", "none_batch", "none_one"]

#: SHA-256 of shields/sigma_numba.py, whose helpers this module's cached kernels contain (see check_helpers).
SIGMA_NUMBA_SHA256 = "020c3655bedd5cae713bd0a0491765034c20a16cda93a21158eed51d2a62c51a"
check_helpers(SIGMA_NUMBA_SHA256, "shields/constant_numba.py")

_BOX, _WHEEL_SPEED = BINDING_NAMES.index("box"), BINDING_NAMES.index("wheel_speed")
_Vec = tuple[float, float, float]
_NO_BOX = np.ones(10)  # the raw base has no box; the kernels take one all the same


@once
def _clip(x: float, lo: float, hi: float) -> float:
    """np.clip(x, lo, hi) = minimum(maximum(x, lo), hi), NaN kept."""
    v = x if x != x or x > lo else lo
    return v if v != v or v < hi else hi


@once
def _report_reserves(
    tab: np.ndarray,
    model: np.ndarray,
    q: _Vec,
    c: _Vec,
    w: np.ndarray,
    dt: float,
    g0: np.ndarray,
    g1: np.ndarray,
    ws: np.ndarray,
) -> tuple[float, float]:
    """shields.constant._report_reserves for one robot: λ of the command, σ of the acceleration toward it."""
    _speeds(model, c[0], c[1], c[2], ws)
    lam = _lam_of(model, ws)
    f = _np_min(1.0, lam)
    x0, x1, x2 = (c[0] * f - q[0]) / dt, (c[1] * f - q[1]) / dt, (c[2] * f - q[2]) / dt
    return lam, _detail_once(tab, model, q[0], q[1], q[2], x0, x1, x2, w, g0, g1)[0]


@once
def _clip_wheels(model: np.ndarray, p: _Vec, ws: np.ndarray) -> tuple[float, float, float, bool, int]:
    """shields.constant._clip_wheels for one robot: (twist, clipped?, the fastest wheel); ws keeps p's speeds."""
    n, lim, r = int(model[_N]), model[_WMAX], model[_R]
    _speeds(model, p[0], p[1], p[2], ws)
    clipped = False
    for i in range(n):
        clipped = clipped or abs(ws[i]) > lim
    if not clipped:
        return p[0], p[1], p[2], False, -1
    # twist = P (ω_clipped r), P the pseudo-inverse (3, n) row-major, summed wheel by wheel
    pinv = _JAC + 3 * n
    t0 = _clip(ws[0], -lim, lim) * r * model[pinv]
    t1 = _clip(ws[0], -lim, lim) * r * model[pinv + n]
    t2 = _clip(ws[0], -lim, lim) * r * model[pinv + 2 * n]
    for i in range(1, n):
        x = _clip(ws[i], -lim, lim) * r
        t0, t1, t2 = t0 + x * model[pinv + i], t1 + x * model[pinv + n + i], t2 + x * model[pinv + 2 * n + i]
    fastest = 0
    top = abs(ws[0])
    for i in range(1, n):  # np.argmax of |ω|: the first NaN, else the first largest
        if top != top:
            break
        a = abs(ws[i])
        if a != a or a > top:
            top, fastest = a, i
    return t0, t1, t2, True, fastest


@helper
def _none_row(
    tab: np.ndarray,
    model: np.ndarray,
    q_src: np.ndarray,
    qc_src: np.ndarray,
    row: int,
    w_src: np.ndarray,
    w_row: int,
    dt: float,
    work: np.ndarray,
    out: np.ndarray,
) -> tuple[float, float, float, int, int, bool, bool]:
    """NoShield.filter for robot ``row``: out[row] = (q_next, ω_set); (λ, σ, correction, binding, wheel, ...)."""
    g0, g1, ws, w = work[0], work[1], work[4], work[5]
    q0, q1, q2, c0, c1, c2, bad = _sanitize_once(model, q_src, qc_src, row, w_src, w_row, w)
    c = (c0, c1, c2)
    lam, sigma = _report_reserves(tab, model, (q0, q1, q2), c, w, dt, g0, g1, ws)
    n0, n1, n2, clipped, fastest = _clip_wheels(model, c, ws)
    binding = _WHEEL_SPEED if clipped else 0
    correction, binding, wheel, infeasible, intervened = _finish_once(
        model, c, (n0, n1, n2), bad, binding, fastest, False, out, row
    )
    return lam, sigma, correction, binding, wheel, infeasible, intervened


@once
def _box_target(box: np.ndarray, scale: bool, c: _Vec) -> _Vec:
    """The command inside the velocity box: clipped per axis, or scaled as a whole (``scale_velocities``)."""
    if not scale:
        return _clip(c[0], -box[0], box[0]), _clip(c[1], -box[1], box[1]), _clip(c[2], -box[2], box[2])
    over = abs(c[0]) / box[0]
    over = _np_max_acc(over, abs(c[1]) / box[1])
    over = _np_max_acc(over, abs(c[2]) / box[2])
    den = _np_max(1.0, over)
    return c[0] / den, c[1] / den, c[2] / den


@once
def _box_step(box: np.ndarray, scale: bool, q: _Vec, t: _Vec, dt: float) -> _Vec:
    """The velocity change toward t, each axis within its acceleration or deceleration limit (or scaled together)."""
    d0, d1, d2 = t[0] - q[0], t[1] - q[1], t[2] - q[2]
    a0 = (box[3] if q[0] * t[0] >= 0 and abs(t[0]) >= abs(q[0]) else box[6]) * dt  # speeding up, or slowing
    a1 = (box[4] if q[1] * t[1] >= 0 and abs(t[1]) >= abs(q[1]) else box[7]) * dt
    a2 = (box[5] if q[2] * t[2] >= 0 and abs(t[2]) >= abs(q[2]) else box[8]) * dt
    if not scale:
        return _clip(d0, -a0, a0), _clip(d1, -a1, a1), _clip(d2, -a2, a2)
    eta = a0 / abs(d0) if abs(d0) > a0 else 1.0
    eta = _np_min_acc(eta, a1 / abs(d1) if abs(d1) > a1 else 1.0)
    eta = _np_min_acc(eta, a2 / abs(d2) if abs(d2) > a2 else 1.0)
    return d0 * eta, d1 * eta, d2 * eta


@helper
def _box_row(
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    scale: bool,
    q_src: np.ndarray,
    qc_src: np.ndarray,
    row: int,
    w_src: np.ndarray,
    w_row: int,
    dt: float,
    work: np.ndarray,
    out: np.ndarray,
) -> tuple[float, float, float, int, int, bool, bool]:
    """ConstantLimitShield.filter for robot ``row``: out[row] = (q_next, ω_set); (λ, σ, correction, ...)."""
    g0, g1, ws, w = work[0], work[1], work[4], work[5]
    q0, q1, q2, c0, c1, c2, bad = _sanitize_once(model, q_src, qc_src, row, w_src, w_row, w)
    q, c = (q0, q1, q2), (c0, c1, c2)
    lam, sigma = _report_reserves(tab, model, q, c, w, dt, g0, g1, ws)
    t = _box_target(box, scale, c)
    dv = _box_step(box, scale, q, t, dt)
    n0, n1, n2, clipped, fastest = _clip_wheels(model, (q0 + dv[0], q1 + dv[1], q2 + dv[2]), ws)
    boxed = False
    for j in range(3):
        boxed = boxed or abs(t[j] - c[j]) > 1e-12
    for j in range(3):
        boxed = boxed or abs(dv[j] - (t[j] - q[j])) > 1e-12
    binding = _WHEEL_SPEED if clipped else (_BOX if boxed else 0)
    correction, binding, wheel, infeasible, intervened = _finish_once(
        model, c, (n0, n1, n2), bad, binding, fastest, False, out, row
    )
    return lam, sigma, correction, binding, wheel, infeasible, intervened


# ---------------------------------------------------------------- entry points
def box_params(
    max_velocity: Iterable[float], max_accel: Iterable[float], max_decel: Iterable[float], scale: bool
) -> np.ndarray:
    """The box as the kernels take it: 10 floats, (max_velocity, max_accel, max_decel, 1 if scaled else 0).

    One array instead of an array and a flag: each argument of a compiled call costs its own type check.
    """
    return np.array([*max_velocity, *max_accel, *max_decel, 1.0 if scale else 0.0], dtype=float)


_Values = tuple[float, float, float, int, int, bool, bool]


@jit
def _none_one_kernel(
    tab: np.ndarray, model: np.ndarray, q: np.ndarray, w: np.ndarray, qc: np.ndarray, dt: float, out: np.ndarray
) -> _Values:
    n = w.shape[0]
    w2, q2, qc2, out2 = w.reshape((1, n)), q.reshape((1, 3)), qc.reshape((1, 3)), out.reshape((1, out.shape[0]))
    return _none_row(tab, model, q2, qc2, 0, w2, 0 if n > 0 else -1, dt, _work(tab), out2)


@jit
def _box_one_kernel(
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    dt: float,
    out: np.ndarray,
) -> _Values:
    n = w.shape[0]
    w2, q2, qc2, out2 = w.reshape((1, n)), q.reshape((1, 3)), qc.reshape((1, 3)), out.reshape((1, out.shape[0]))
    scale = box[9] != 0.0
    return _box_row(tab, model, box, scale, q2, qc2, 0, w2, 0 if n > 0 else -1, dt, _work(tab), out2)


@jit
def _batch_kernel(
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    none: bool,
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    dt: float,
    out: np.ndarray,
    lam: np.ndarray,
    sigma: np.ndarray,
    corr: np.ndarray,
    binding: np.ndarray,
    wheel: np.ndarray,
    inf: np.ndarray,
    inter: np.ndarray,
) -> None:
    flags = (box[9] != 0.0, none)
    _rows(tab, model, box, flags, q, w, qc, dt, _work(tab), out, (lam, sigma, corr), (binding, wheel), (inf, inter))


@helper
def _rows(
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    flags: tuple[bool, bool],
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    dt: float,
    work: np.ndarray,
    out: np.ndarray,
    floats: tuple[np.ndarray, np.ndarray, np.ndarray],
    ints: tuple[np.ndarray, np.ndarray],
    bools: tuple[np.ndarray, np.ndarray],
) -> None:
    """The batch loop of :func:`_batch_kernel`, in a helper: no reference counting per robot.

    flags: (scale_velocities, the raw base?); floats: λ, σ, correction; ints: binding, wheel;
    bools: infeasible, intervened.
    """
    scale, none = flags
    lam, sigma, corr = floats
    binding, wheel = ints
    inf, inter = bools
    given = w.shape[1] > 0  # else w is (1, 0): wheel speeds from each twist
    for i in range(q.shape[0]):
        w_row = i if given else -1
        if none:
            res = _none_row(tab, model, q, qc, i, w, w_row, dt, work, out)
        else:
            res = _box_row(tab, model, box, scale, q, qc, i, w, w_row, dt, work, out)
        lam[i], sigma[i], corr[i] = res[0], res[1], res[2]
        binding[i], wheel[i], inf[i], inter[i] = res[3], res[4], res[5], res[6]


def none_one(
    p: Packed, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
) -> ShieldResult:
    """NoShield's step for one robot, compiled (``p``: the exact boundary's tables, as its report uses)."""
    q, w, qc = one_robot_arrays(p.n, twist, wheel_speeds, command)
    out = np.empty(3 + p.n)
    lam, sigma, corr, binding, wheel, infeasible, intervened = _none_one_kernel(
        p.tab, p.model, q, w, qc, float(dt), out
    )
    return result_for_one(out[:3], out[3:], lam, sigma, intervened, corr, binding, wheel, infeasible)


def box_one(
    p: Packed,
    box: np.ndarray,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    """ConstantLimitShield's step for one robot, compiled; ``box`` from :func:`box_params`."""
    q, w, qc = one_robot_arrays(p.n, twist, wheel_speeds, command)
    out = np.empty(3 + p.n)
    lam, sigma, corr, binding, wheel, infeasible, intervened = _box_one_kernel(
        p.tab, p.model, box, q, w, qc, float(dt), out
    )
    return result_for_one(out[:3], out[3:], lam, sigma, intervened, corr, binding, wheel, infeasible)


def _batch(
    p: Packed,
    box: np.ndarray,
    none: bool,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    q, w, qc, lead = _batch_inputs(p, twist, wheel_speeds, command)
    out = np.empty((q.shape[0], 3 + p.n))
    report = _report_arrays(q.shape[0])
    _batch_kernel(p.tab, p.model, box, none, q, w, qc, float(dt), out, *report)
    return _batch_result(p, out, lead, report)


def none_batch(
    p: Packed, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
) -> ShieldResult:
    """NoShield's step for a batch (any leading axes), compiled."""
    return _batch(p, _NO_BOX, True, twist, wheel_speeds, command, dt)


def box_batch(
    p: Packed,
    box: np.ndarray,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    """ConstantLimitShield's step for a batch (any leading axes), compiled; ``box`` from :func:`box_params`."""
    return _batch(p, box, False, twist, wheel_speeds, command, dt)
