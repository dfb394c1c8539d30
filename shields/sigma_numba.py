"""Compiled kernels (numba) of λ and σ, and the pieces every compiled shield step shares.

The readable implementations stay the specification: :func:`shields.reserve.velocity_reserve`,
:func:`shields.reserve.acceleration_reserve_detail` and
:func:`shields.base.sanitize_state` / :func:`shields.base.finish` (numpy,
batched). Every kernel here runs the same floating-point operations in the
same order, with numpy's rules where they matter (``np.maximum`` and
``np.minimum`` propagate NaN and return the second operand on a tie,
``argmax`` names the first NaN, ``nan_to_num`` maps ±inf to ±DBL_MAX), so the
two agree bit for bit; ``tests/shields/test_shield_kernels.py`` checks it.

No fastmath, so no reassociation and no fused multiply-adds; the division
model is numpy's (a float division by zero gives inf or NaN, as the
reference's does, instead of raising). ``cache=True`` keeps the compiled
code beside this file, so only the first process after a change compiles.
This module imports numba: :mod:`shields.numba_dispatch` says whether it
may be used, and the shields import it on first use.

numba's cache checks only the file of each cached function, while the
kernels of :mod:`shields.reserve_numba`, :mod:`shields.constant_numba` and
:mod:`shields.stopping_numba` compile this module's helpers into their
own cached code. Each of them therefore records this file's SHA-256
(``SIGMA_NUMBA_SHA256``) and :func:`check_helpers` refuses to load it when
the two differ: a change here must change that line there, which renews
their caches.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba
import numpy as np

from kiwi_model.mechanics import roller_drag_accel
from kiwi_model.spec import RobotSpec
from shields.base import ShieldReport, ShieldResult
from shields.constraints import _NOMINAL, Margins, _overflow_size, _table
from shields.kernel_files import check_recorded, file_sha256
from shields.numba_dispatch import uncounted

__all__ = [
    "HELPER_OPTIONS",
    "Packed",
    "check_helpers",
    "helper",
    "helpers_sha256",
    "inlined",
    "jit",
    "lam_one",
    "once",
    "pack",
    "sigma_many",
    "sigma_one",
]

#: The compiler settings of every shield kernel: cached, no GIL, numpy's float division, no fastmath.
jit = numba.njit(cache=True, nogil=True, error_model="numpy")
#: The same settings for the helpers, which allocate no array, and without numba's reference counting
#: (its NRT; ``_nrt`` is the option numba's own tests use): that would count every array argument in and
#: out with an atomic operation, half the time of a batch. Only the kernels that allocate need it.
#: A numba that no longer knows the (private) option compiles the helpers with reference counting:
#: slower, the same floats (:func:`shields.numba_dispatch.uncounted`).
HELPER_OPTIONS: dict[str, Any] = uncounted(cache=True, nogil=True, error_model="numpy")
helper = numba.njit(**HELPER_OPTIONS)
#: The settings of a helper's inlined twin, for the calls made once a robot: a call passes every array
#: as a handful of words through the stack, and reading them back costs more than a small helper's
#: work; inlining the large helpers everywhere would cost seconds more of compiling instead.
once = numba.njit(**{**HELPER_OPTIONS, "cache": False, "inline": "always"})


def inlined(f: Any) -> Any:
    """The twin of the helper ``f`` that numba inlines where it is called (:data:`once`)."""
    return once(f.py_func)


def helpers_sha256() -> str:
    """SHA-256 of this file, the helpers the other kernel modules compile into their cached code."""
    return file_sha256("shields/sigma_numba.py")


def check_helpers(recorded: str, module: str) -> None:
    """Refuse to load ``module`` if it was written against another version of this file.

    Raises:
        RuntimeError: the recorded SHA-256 is not this file's (the message says what to change).
    """
    check_recorded(recorded, "shields/sigma_numba.py", "SIGMA_NUMBA_SHA256", module)


_DBL_MAX = float(np.finfo(np.float64).max)
_INF = math.inf

# Columns of the packed row table, and slots of the packed model vector.
_G0X, _G0Y, _G0C, _G1X, _G1Y, _G1Z, _TIE, _KIND, _WHEEL, _G0QX, _G0QY, _G0QZ = range(12)
_N, _R, _WMAX, _TAU_P, _TAU_S, _W0, _KTAU, _CX, _CY, _R0_MAX, _R1_MAX, _RC_MAX, _D_MAX, _BIG, _Q_MAX = range(15)
_DRIFT = 15  # 9 entries: the roller drag's acceleration K (3, 3), row-major (mechanics.roller_drag_accel)
_JAC = 24  # then 3n entries of the Jacobian (row-major), then 3n of its pseudo-inverse (3, n)


class Packed(NamedTuple):
    """One (spec, margins) as the kernels read it: two float arrays (few arguments keep a call cheap).

    Attributes:
        tab: (12, 5n): the rows of :func:`shields.constraints._table`, one line per column:
            g0_a0 (2), g0_const, g1_xi (3), tie_break, kind, wheel, g0_q (3).
        model: (24 + 6n,) n, r, Ω_max, τ_p, τ_s, Ω_0, k_τ, c_x, c_y; the largest
            |coefficients| of the rows, the input size below which no row can overflow
            and the largest |g0_q| (as :class:`shields.reserve_fast._ScalarReserve` has them);
            the roller drag's acceleration K (3, 3); the Jacobian J (n, 3) and its
            pseudo-inverse (3, n), all row-major.
        n: the wheel count.
    """

    tab: np.ndarray
    model: np.ndarray
    n: int


def pack(spec: RobotSpec, margins: Margins | None = None) -> Packed:
    """The packed tables of ``spec`` with ``margins`` (default: the exact boundary), cached on the spec."""
    margins = _NOMINAL if margins is None else margins
    cache = spec.__dict__.setdefault("_kernel_tables", {})
    packed = cache.get(margins)
    if packed is not None:
        return packed
    t = _table(spec, margins)
    tab = np.vstack([t.g0_a0.T, t.g0_const, t.g1_xi.T, t.tie_break, t.kind, t.wheel, t.g0_q.T]).astype(float)
    mot = spec.motor
    head = [spec.n_wheels, spec.wheel_radius, mot.max_speed, mot.peak_torque, mot.stall_torque, mot.no_load_speed]
    sizes = [np.max(np.abs(t.g0_a0[:, 0])), np.max(np.abs(t.g0_a0[:, 1])), np.max(np.abs(t.g0_const))]
    sizes += [np.max(np.abs(t.g1_xi)), _overflow_size(t), np.max(np.abs(t.g0_q))]
    model = np.concatenate(
        [
            np.array([*head, margins.k_tau, spec.cog[0], spec.cog[1], *sizes], dtype=float),
            np.asarray(roller_drag_accel(spec, margins.roller_damping), dtype=float).ravel(),
            np.asarray(spec.jacobian, dtype=float).ravel(),
            np.asarray(spec.jacobian_pinv, dtype=float).ravel(),
        ]
    )
    packed = Packed(np.ascontiguousarray(tab), model, spec.n_wheels)
    cache[margins] = packed
    return packed


# ---------------------------------------------------------------- numpy's rules, one value at a time
@helper
def _np_max(a: float, b: float) -> float:
    """np.maximum(a, b): NaN if either is, the second on a tie."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a > b else b


@helper
def _np_min(a: float, b: float) -> float:
    """np.minimum(a, b): NaN if either is, the second on a tie."""
    if a != a:
        return a
    if b != b:
        return b
    return a if a < b else b


@helper
def _np_min_acc(acc: float, v: float) -> float:
    """One step of np.min's reduction: NaN once any value is NaN."""
    if acc != acc:
        return acc
    if v != v:
        return v
    return v if v < acc else acc


@helper
def _np_max_acc(acc: float, v: float) -> float:
    """One step of np.max's reduction: NaN once any value is NaN."""
    if acc != acc:
        return acc
    if v != v:
        return v
    return v if v > acc else acc


@helper
def _ratio(g0: float, g1: float) -> float:
    """One entry of shields.constraints._ratios: max(−g0/g1, 0) where g1 > 0, else +inf."""
    if g1 > 0:
        return _np_max(-g0 / g1, 0.0)
    return _INF


@helper
def _argmax(g: np.ndarray, m: int) -> int:
    """np.argmax over g[:m]: the first NaN, else the first maximum."""
    best = g[0]
    if best != best:
        return 0
    k_best = 0
    for k in range(1, m):
        v = g[k]
        if v != v:
            return k
        if v > best:
            best, k_best = v, k
    return k_best


# ---------------------------------------------------------------- the model's pieces
@helper
def _speeds(model: np.ndarray, q0: float, q1: float, q2: float, out: np.ndarray) -> None:
    """mechanics.wheel_speeds: ω_i = J_i q / r."""
    n, r = int(model[_N]), model[_R]
    for i in range(n):
        j = _JAC + 3 * i
        out[i] = (q0 * model[j] + q1 * model[j + 1] + q2 * model[j + 2]) / r


@helper
def _lam_of(model: np.ndarray, w: np.ndarray) -> float:
    """velocity_reserve from wheel speeds: Ω_max / max|ω_i| (+inf at rest, 0 if not finite)."""
    peak = abs(w[0])
    for i in range(1, int(model[_N])):
        peak = _np_max(peak, abs(w[i]))
    if not math.isfinite(peak):
        return 0.0
    return model[_WMAX] / peak if peak > 0 else _INF


@helper
def _envelope(model: np.ndarray, wi: float) -> tuple[float, float]:
    """mechanics.torque_bounds' terms of one wheel in the rows: (−τ_hi, τ_lo) at wheel speed wi."""
    tau_p, kt = model[_TAU_P], model[_KTAU]
    line = _np_min(tau_p, model[_TAU_S] * (1.0 - abs(wi) / model[_W0]))
    if wi >= 0:
        return -(line * kt), -tau_p * kt
    return -(tau_p * kt), -line * kt


@helper
def _drag(tab: np.ndarray, k: int, q0: float, q1: float, q2: float) -> float:
    """constraint_values' roller-drag term of row k at twist q: matvec(g0_q, q)."""
    return q0 * tab[_G0QX, k] + q1 * tab[_G0QY, k] + q2 * tab[_G0QZ, k]


@helper
def _g0(tab: np.ndarray, model: np.ndarray, q0: float, q1: float, q2: float, w: np.ndarray, out: np.ndarray) -> None:
    """constraint_values' g0 (velocity, roller drag and envelope part) of every row at twist q and wheel speeds w."""
    n = int(model[_N])
    a0x = -q2 * q1 - q2 * q2 * model[_CX]
    a0y = q2 * q0 - q2 * q2 * model[_CY]
    for k in range(3 * n):  # + 0.0: the reference adds the zeros of its concatenate (−0.0 becomes +0.0)
        out[k] = a0x * tab[_G0X, k] + a0y * tab[_G0Y, k] + tab[_G0C, k] + _drag(tab, k, q0, q1, q2) + 0.0
    for i in range(n):
        neg_hi, lo = _envelope(model, w[i])
        k = 3 * n + i
        out[k] = a0x * tab[_G0X, k] + a0y * tab[_G0Y, k] + tab[_G0C, k] + _drag(tab, k, q0, q1, q2) + neg_hi
        k += n
        out[k] = a0x * tab[_G0X, k] + a0y * tab[_G0Y, k] + tab[_G0C, k] + _drag(tab, k, q0, q1, q2) + lo


@helper
def _g1(tab: np.ndarray, k: int, x0: float, x1: float, x2: float) -> float:
    """constraint_values' g1 (the acceleration part) of row k for ξ = x."""
    return x0 * tab[_G1X, k] + x1 * tab[_G1Y, k] + x2 * tab[_G1Z, k]


@helper
def _detail(
    tab: np.ndarray,
    model: np.ndarray,
    q0: float,
    q1: float,
    q2: float,
    x0: float,
    x1: float,
    x2: float,
    w: np.ndarray,
    g0: np.ndarray,
    g1: np.ndarray,
) -> tuple[float, int, int, bool]:
    """acceleration_reserve_detail for one robot: (σ, binding code, wheel, infeasible).

    Leaves the rows' g0 (at q and w) and g1 (for ξ = x) in g0 and g1.
    """
    _g0(tab, model, q0, q1, q2, w, g0)
    m = 5 * int(model[_N])
    for k in range(m):
        g1[k] = _g1(tab, k, x0, x1, x2)
    infeasible = False
    sigma = best = _INF
    k_best = 0
    for k in range(m):
        a, b = g0[k], g1[k]
        if a > 0 or not (math.isfinite(a) and math.isfinite(b)):
            infeasible = True
        rk = _ratio(a, b)
        sigma = _np_min_acc(sigma, rk)
        v = rk * tab[_TIE, k]
        if v < best:
            best, k_best = v, k
    if infeasible:
        # The worst-violated row, with NaN above +inf (np.nan_to_num(g0, nan=inf) then argmax).
        worst = -_INF
        for k in range(m):
            v = g0[k]
            v = _INF if v != v else (_DBL_MAX if v == _INF else (-_DBL_MAX if v == -_INF else v))
            if k == 0 or v > worst:
                worst, k_best = v, k
        sigma = 0.0
    if infeasible or math.isfinite(sigma):
        return sigma, int(tab[_KIND, k_best]), int(tab[_WHEEL, k_best]), infeasible
    return sigma, 0, -1, infeasible


# ---------------------------------------------------------------- inputs, as sanitize_state has them
# The row helpers read and write whole arrays at a row index, and take their work buffers as
# arguments: a slice or a row view made in a helper costs an atomic reference count each time.
@jit
def _work(tab: np.ndarray) -> np.ndarray:
    """Work buffers of one kernel call, a line each of 5n: g0, g1, the end rows, the end wheels, ω, ω measured."""
    return np.empty((6, tab.shape[1]))


@helper
def _sanitize(
    model: np.ndarray, q_src: np.ndarray, qc_src: np.ndarray, row: int, w_src: np.ndarray, w_row: int, w: np.ndarray
) -> tuple[float, float, float, float, float, float, bool]:
    """sanitize_state for robot ``row``: (q, q_c, bad); w gets its wheel speeds (zeros for an unknown state).

    ``w_row`` < 0: the wheel speeds come from the twist, its non-finite entries taken as 0.
    """
    n = int(model[_N])
    q0, q1, q2 = q_src[row, 0], q_src[row, 1], q_src[row, 2]
    if w_row < 0:
        _speeds(
            model,
            q0 if math.isfinite(q0) else 0.0,
            q1 if math.isfinite(q1) else 0.0,
            q2 if math.isfinite(q2) else 0.0,
            w,
        )
    else:
        for i in range(n):
            w[i] = w_src[w_row, i]
    bad = not (math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2))
    for i in range(n):
        bad = bad or not math.isfinite(w[i])
    if bad:
        q0 = q1 = q2 = 0.0
        for i in range(n):
            w[i] = 0.0
    c0, c1, c2 = qc_src[row, 0], qc_src[row, 1], qc_src[row, 2]
    if not (math.isfinite(c0) and math.isfinite(c1) and math.isfinite(c2)):
        c0 = c1 = c2 = 0.0
    return q0, q1, q2, c0, c1, c2, bad


@helper
def _finish(
    model: np.ndarray,
    c: tuple[float, float, float],
    nq: tuple[float, float, float],
    bad: bool,
    binding: int,
    wheel: int,
    infeasible: bool,
    out: np.ndarray,
    row: int,
) -> tuple[float, int, int, bool, bool]:
    """shields.base.finish for one robot: out[row] = (q_next, ω_set).

    Returns (correction, binding, wheel, infeasible, intervened).
    """
    n0, n1, n2 = nq
    if bad:
        n0 = n1 = n2 = 0.0
        infeasible = True
    d0, d1, d2 = c[0] - n0, c[1] - n1, c[2] - n2
    correction = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    intervened = correction > 1e-12
    if not (intervened or infeasible):
        binding, wheel = 0, -1
    out[row, 0], out[row, 1], out[row, 2] = n0, n1, n2
    r = model[_R]
    for i in range(int(model[_N])):  # mechanics.wheel_speeds, as _speeds
        j = _JAC + 3 * i
        out[row, 3 + i] = (n0 * model[j] + n1 * model[j + 1] + n2 * model[j + 2]) / r
    return correction, binding, wheel, infeasible, intervened


_EMPTY = np.empty(0)
_EMPTY2 = np.empty((1, 0))


def _batch_inputs(
    p: Packed, twist: np.ndarray, wheel_speeds: np.ndarray | None, command: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, ...]]:
    """(q, w, q_c) as C-contiguous (N, ·) arrays and the leading shape; the checks of sanitize_state."""
    q, qc = np.asarray(twist, dtype=float), np.asarray(command, dtype=float)
    if q.shape != qc.shape or q.shape[-1:] != (3,):
        raise ValueError(f"twist and command must both have shape (3,) or (N, 3); got {q.shape} and {qc.shape}")
    lead = q.shape[:-1]
    if wheel_speeds is None:
        w = _EMPTY2
    else:
        w = np.asarray(wheel_speeds, dtype=float)
        if w.shape != (*lead, p.n):
            raise ValueError(f"wheel_speeds must have shape {(*lead, p.n)}; got {w.shape}")
        w = np.ascontiguousarray(w.reshape(-1, p.n))
    return np.ascontiguousarray(q.reshape(-1, 3)), w, np.ascontiguousarray(qc.reshape(-1, 3)), lead


def _batch_result(p: Packed, out: np.ndarray, lead: tuple[int, ...], report: tuple[np.ndarray, ...]) -> ShieldResult:
    lam, sigma, corr, binding, wheel, infeasible, intervened = (a.reshape(lead) for a in report)
    rep = ShieldReport(lam, sigma, intervened, corr, binding, wheel, infeasible)
    out = out.reshape(*lead, 3 + p.n)
    return ShieldResult(out[..., :3], out[..., 3:], rep)


def _report_arrays(count: int) -> tuple[np.ndarray, ...]:
    f, i, b = np.float64, np.int64, np.bool_
    return tuple(np.empty(count, dtype=t) for t in (f, f, f, i, i, b, b))


# ---------------------------------------------------------------- σ alone
@jit
def _sigma_many_kernel(
    tab: np.ndarray, model: np.ndarray, q: np.ndarray, xi: np.ndarray, w: np.ndarray, out: np.ndarray
) -> None:
    """acceleration_reserve row by row (wheel speeds from q when w is empty)."""
    work = _work(tab)
    g0, g1, ws = work[0], work[1], work[4]
    for i in range(q.shape[0]):
        if w.shape[1] == 0:
            _speeds(model, q[i, 0], q[i, 1], q[i, 2], ws)
        else:
            for j in range(int(model[_N])):
                ws[j] = w[i, j]
        out[i] = _detail(tab, model, q[i, 0], q[i, 1], q[i, 2], xi[i, 0], xi[i, 1], xi[i, 2], ws, g0, g1)[0]


@jit
def _sigma_one_kernel(
    tab: np.ndarray, model: np.ndarray, q0: float, q1: float, q2: float, x0: float, x1: float, x2: float
) -> float:
    work = _work(tab)
    ws = work[4]
    _speeds(model, q0, q1, q2, ws)
    return _detail(tab, model, q0, q1, q2, x0, x1, x2, ws, work[0], work[1])[0]


def sigma_one(p: Packed, q: np.ndarray, xi: np.ndarray) -> float:
    """acceleration_reserve(spec, q, ξ, margins) for one robot (wheel speeds from q), compiled."""
    q0, q1, q2 = np.asarray(q, dtype=float).tolist()
    x0, x1, x2 = np.asarray(xi, dtype=float).tolist()
    return _sigma_one_kernel(p.tab, p.model, q0, q1, q2, x0, x1, x2)


def sigma_many(p: Packed, q: np.ndarray, xi: np.ndarray, wheel_speeds: np.ndarray | None = None) -> np.ndarray:
    """acceleration_reserve(spec, q, ξ, margins, wheel_speeds) for (..., 3) arrays of one shape, compiled."""
    q, xi = np.asarray(q, dtype=float), np.asarray(xi, dtype=float)
    lead = q.shape[:-1]
    w = _EMPTY2 if wheel_speeds is None else np.ascontiguousarray(np.asarray(wheel_speeds, float).reshape(-1, p.n))
    out = np.empty(int(np.prod(lead)))
    _sigma_many_kernel(
        p.tab, p.model, np.ascontiguousarray(q.reshape(-1, 3)), np.ascontiguousarray(xi.reshape(-1, 3)), w, out
    )
    return out.reshape(lead)


@jit
def _lam_one_kernel(model: np.ndarray, q0: float, q1: float, q2: float) -> float:
    w = np.empty(int(model[_N]))
    _speeds(model, q0, q1, q2, w)
    return _lam_of(model, w)


def lam_one(p: Packed, q: np.ndarray) -> float:
    """velocity_reserve(spec, q) for one robot, compiled."""
    q0, q1, q2 = np.asarray(q, dtype=float).tolist()
    return _lam_one_kernel(p.model, q0, q1, q2)


# The inlined twins of the helpers every shield step calls once a robot (the reserve and constant kernels).
_detail_once = inlined(_detail)
_g0_once = inlined(_g0)
_sanitize_once = inlined(_sanitize)
_finish_once = inlined(_finish)
