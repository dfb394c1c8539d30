"""Compiled kernels (numba) of the raw base (``none``) and the constant boxes, for one robot and for a batch.

The specification is :class:`shields.constant.NoShield` and
:class:`shields.constant.ConstantLimitShield` (numpy, batched); the kernels
here run their floats in their order, robot by robot, including the λ and σ
their reports carry (the exact model boundary, as there), so the results
agree bit for bit (``tests/shields/test_shield_kernels.py``). ``np.clip`` is
``minimum(maximum(x, lo), hi)`` with numpy's NaN rule; the shared pieces are
in :mod:`shields.sigma_numba`.
"""

from __future__ import annotations

import numpy as np

from shields.base import BINDING_NAMES, ShieldResult, result_for_one
from shields.sigma_numba import (
    _EMPTY,
    _JAC,
    _N,
    _R,
    _WMAX,
    Packed,
    _batch_inputs,
    _batch_result,
    _detail,
    _finish,
    _lam_of,
    _np_max,
    _np_min,
    _np_min_acc,
    _report_arrays,
    _sanitize,
    _speeds,
    jit,
)

__all__ = ["box_batch", "box_one", "none_batch", "none_one"]

_BOX, _WHEEL_SPEED = BINDING_NAMES.index("box"), BINDING_NAMES.index("wheel_speed")
_Vec = tuple[float, float, float]


@jit
def _clip(x: float, lo: float, hi: float) -> float:
    """np.clip(x, lo, hi) = minimum(maximum(x, lo), hi), NaN kept."""
    v = x if x != x or x > lo else lo
    return v if v != v or v < hi else hi


@jit
def _report_reserves(
    tab: np.ndarray, model: np.ndarray, q: _Vec, c: _Vec, w: np.ndarray, dt: float, bufs: np.ndarray
) -> tuple[float, float]:
    """shields.constant._report_reserves for one robot: λ of the command, σ of the acceleration toward it."""
    ws = bufs[2]
    _speeds(model, c[0], c[1], c[2], ws)
    lam = _lam_of(model, ws)
    f = _np_min(1.0, lam)
    x0, x1, x2 = (c[0] * f - q[0]) / dt, (c[1] * f - q[1]) / dt, (c[2] * f - q[2]) / dt
    return lam, _detail(tab, model, q[0], q[1], q[2], x0, x1, x2, w, bufs[0], bufs[1])[0]


@jit
def _clip_wheels(model: np.ndarray, p: _Vec, ws: np.ndarray) -> tuple[float, float, float, bool, int]:
    """shields.constant._clip_wheels for one robot: (twist, clipped?, the fastest wheel); ws keeps p's speeds."""
    n, lim = int(model[_N]), model[_WMAX]
    _speeds(model, p[0], p[1], p[2], ws)
    clipped = False
    for i in range(n):
        clipped = clipped or abs(ws[i]) > lim
    if not clipped:
        return p[0], p[1], p[2], False, -1
    out = [0.0, 0.0, 0.0]
    pinv = _JAC + 3 * n  # the pseudo-inverse (3, n), row-major: twist = P (ω_clipped r), summed wheel by wheel
    for j in range(3):
        acc = _clip(ws[0], -lim, lim) * model[_R] * model[pinv + j * n]
        for i in range(1, n):
            acc = acc + _clip(ws[i], -lim, lim) * model[_R] * model[pinv + j * n + i]
        out[j] = acc
    fastest = 0
    top = abs(ws[0])
    for i in range(1, n):  # np.argmax of |ω|: the first NaN, else the first largest
        if top != top:
            break
        a = abs(ws[i])
        if a != a or a > top:
            top, fastest = a, i
    return out[0], out[1], out[2], True, fastest


@jit
def _none_row(
    tab: np.ndarray,
    model: np.ndarray,
    q_in: np.ndarray,
    w_in: np.ndarray,
    qc_in: np.ndarray,
    dt: float,
    bufs: np.ndarray,
    out: np.ndarray,
) -> tuple[float, float, float, int, int, bool, bool]:
    """NoShield.filter for one robot: out = (q_next, ω_set); (λ, σ, correction, binding, wheel, ...)."""
    w = bufs[3]
    q0, q1, q2, c0, c1, c2, bad = _sanitize(model, q_in, w_in, qc_in, w)
    c = (c0, c1, c2)
    lam, sigma = _report_reserves(tab, model, (q0, q1, q2), c, w, dt, bufs)
    n0, n1, n2, clipped, fastest = _clip_wheels(model, c, bufs[2])
    binding = _WHEEL_SPEED if clipped else 0
    correction, binding, wheel, infeasible, intervened = _finish(
        model, c, (n0, n1, n2), bad, binding, fastest, False, out
    )
    return lam, sigma, correction, binding, wheel, infeasible, intervened


@jit
def _np_max_acc(acc: float, v: float) -> float:
    """One step of np.max's reduction: NaN once any value is NaN."""
    if acc != acc:
        return acc
    if v != v:
        return v
    return v if v > acc else acc


@jit
def _box_target(box: np.ndarray, scale: bool, c: _Vec) -> _Vec:
    """The command inside the velocity box: clipped per axis, or scaled as a whole (``scale_velocities``)."""
    if not scale:
        return _clip(c[0], -box[0], box[0]), _clip(c[1], -box[1], box[1]), _clip(c[2], -box[2], box[2])
    over = abs(c[0]) / box[0]
    over = _np_max_acc(over, abs(c[1]) / box[1])
    over = _np_max_acc(over, abs(c[2]) / box[2])
    den = _np_max(1.0, over)
    return c[0] / den, c[1] / den, c[2] / den


@jit
def _box_step(box: np.ndarray, scale: bool, q: _Vec, t: _Vec, dt: float) -> _Vec:
    """The velocity change toward t, each axis within its acceleration or deceleration limit (or scaled together)."""
    dv = [t[0] - q[0], t[1] - q[1], t[2] - q[2]]
    allowed = [0.0, 0.0, 0.0]
    for j in range(3):
        speeding_up = q[j] * t[j] >= 0 and abs(t[j]) >= abs(q[j])
        allowed[j] = (box[3 + j] if speeding_up else box[6 + j]) * dt
    if scale:
        eta = allowed[0] / abs(dv[0]) if abs(dv[0]) > allowed[0] else 1.0
        for j in range(1, 3):
            eta = _np_min_acc(eta, allowed[j] / abs(dv[j]) if abs(dv[j]) > allowed[j] else 1.0)
        return dv[0] * eta, dv[1] * eta, dv[2] * eta
    return (
        _clip(dv[0], -allowed[0], allowed[0]),
        _clip(dv[1], -allowed[1], allowed[1]),
        _clip(dv[2], -allowed[2], allowed[2]),
    )


@jit
def _box_row(
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    scale: bool,
    q_in: np.ndarray,
    w_in: np.ndarray,
    qc_in: np.ndarray,
    dt: float,
    bufs: np.ndarray,
    out: np.ndarray,
) -> tuple[float, float, float, int, int, bool, bool]:
    """ConstantLimitShield.filter for one robot: out = (q_next, ω_set); (λ, σ, correction, binding, wheel, ...)."""
    w = bufs[3]
    q0, q1, q2, c0, c1, c2, bad = _sanitize(model, q_in, w_in, qc_in, w)
    q, c = (q0, q1, q2), (c0, c1, c2)
    lam, sigma = _report_reserves(tab, model, q, c, w, dt, bufs)
    t = _box_target(box, scale, c)
    dv = _box_step(box, scale, q, t, dt)
    n0, n1, n2, clipped, fastest = _clip_wheels(model, (q0 + dv[0], q1 + dv[1], q2 + dv[2]), bufs[2])
    boxed = False
    for j in range(3):
        boxed = boxed or abs(t[j] - c[j]) > 1e-12
    for j in range(3):
        boxed = boxed or abs(dv[j] - (t[j] - q[j])) > 1e-12
    binding = _WHEEL_SPEED if clipped else (_BOX if boxed else 0)
    correction, binding, wheel, infeasible, intervened = _finish(
        model, c, (n0, n1, n2), bad, binding, fastest, False, out
    )
    return lam, sigma, correction, binding, wheel, infeasible, intervened


# ---------------------------------------------------------------- entry points
_Values = tuple[float, float, float, int, int, bool, bool]


@jit
def _none_one_kernel(
    tab: np.ndarray, model: np.ndarray, q: np.ndarray, w: np.ndarray, qc: np.ndarray, dt: float, out: np.ndarray
) -> _Values:
    return _none_row(tab, model, q, w, qc, dt, np.empty((4, max(tab.shape[1], 2 * int(model[_N])))), out)


@jit
def _box_one_kernel(
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    scale: bool,
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    dt: float,
    out: np.ndarray,
) -> _Values:
    bufs = np.empty((4, max(tab.shape[1], 2 * int(model[_N]))))
    return _box_row(tab, model, box, scale, q, w, qc, dt, bufs, out)


@jit
def _batch_kernel(
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    scale: bool,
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
    bufs = np.empty((4, max(tab.shape[1], 2 * int(model[_N]))))
    given = w.shape[1] > 0  # else w is (1, 0): wheel speeds from each twist
    for i in range(q.shape[0]):
        wi = w[i if given else 0]
        if none:
            res = _none_row(tab, model, q[i], wi, qc[i], dt, bufs, out[i])
        else:
            res = _box_row(tab, model, box, scale, q[i], wi, qc[i], dt, bufs, out[i])
        lam[i], sigma[i], corr[i] = res[0], res[1], res[2]
        binding[i], wheel[i], inf[i], inter[i] = res[3], res[4], res[5], res[6]


def _one_inputs(
    p: Packed, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q, qc = np.asarray(twist, dtype=float), np.asarray(command, dtype=float)
    if q.shape != (3,) or qc.shape != (3,):
        raise ValueError(f"twist and command must both have shape (3,) or (N, 3); got {q.shape} and {qc.shape}")
    if wheel_speeds is None:
        return q, _EMPTY, qc
    w = np.asarray(wheel_speeds, dtype=float)
    if w.shape != (p.n,):
        raise ValueError(f"wheel_speeds must have shape ({p.n},); got {w.shape}")
    return q, w, qc


def _one_result(out: np.ndarray, values: _Values) -> ShieldResult:
    lam, sigma, corr, binding, wheel, infeasible, intervened = values
    return result_for_one(out[:3], out[3:], lam, sigma, intervened, corr, binding, wheel, infeasible)


def none_one(
    p: Packed, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
) -> ShieldResult:
    """NoShield's step for one robot, compiled (``p``: the exact boundary's tables, as its report uses)."""
    q, w, qc = _one_inputs(p, twist, wheel_speeds, command)
    out = np.empty(3 + p.n)
    return _one_result(out, _none_one_kernel(p.tab, p.model, q, w, qc, float(dt), out))


def box_one(
    p: Packed,
    box: np.ndarray,
    scale: bool,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    """ConstantLimitShield's step for one robot, compiled; ``box`` = (max_velocity, max_accel, max_decel)."""
    q, w, qc = _one_inputs(p, twist, wheel_speeds, command)
    out = np.empty(3 + p.n)
    return _one_result(out, _box_one_kernel(p.tab, p.model, box, scale, q, w, qc, float(dt), out))


def _batch(
    p: Packed,
    box: np.ndarray,
    scale: bool,
    none: bool,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    q, w, qc, lead = _batch_inputs(p, twist, wheel_speeds, command)
    out = np.empty((q.shape[0], 3 + p.n))
    report = _report_arrays(q.shape[0])
    _batch_kernel(p.tab, p.model, box, scale, none, q, w, qc, float(dt), out, *report)
    return _batch_result(p, out, lead, report)


def none_batch(
    p: Packed, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray, dt: float
) -> ShieldResult:
    """NoShield's step for a batch (any leading axes), compiled."""
    return _batch(p, np.ones(9), False, True, twist, wheel_speeds, command, dt)


def box_batch(
    p: Packed,
    box: np.ndarray,
    scale: bool,
    twist: np.ndarray,
    wheel_speeds: np.ndarray | None,
    command: np.ndarray,
    dt: float,
) -> ShieldResult:
    """ConstantLimitShield's step for a batch (any leading axes), compiled."""
    return _batch(p, box, scale, False, twist, wheel_speeds, command, dt)
