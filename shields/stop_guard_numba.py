"""Compiled kernels (numba) of the stop guard: its free distance, and its whole decision in one call.

The specifications are :meth:`shields.stop_guard.StopGuard._free_distance_numpy`
(the free distance) and :meth:`shields.stop_guard.StopGuard._guarded_reference`
(the decision: the current motion checked, then the command scaled). The
kernels run the same floating-point operations in the same order, so the
results are the same bit for bit:

* ``np.linspace`` is ``k * (stop / (num − 1))`` with the last sample set to
  ``stop``; ``x ** 2`` of an array is ``x * x``; ``np.sin``, ``np.cos``,
  ``np.hypot`` and ``np.sqrt`` are the C library's, as numba's ``math``
  functions are;
* Python's ``math.hypot`` is not the C library's (the two differ in the last
  bit about once in 300 pairs), and it changed in CPython 3.12: both paths
  compute |v| with :func:`shields.hypot2.hypot2` (CPython 3.11's algorithm),
  compiled here as :func:`py_hypot`;
* λ and the braking profile are :mod:`shields.sigma_numba`'s and
  :mod:`shields.stopping_numba`'s helpers, the floats of the compiled λ and
  :func:`shields.stopping.braking_profile`;
* Python's ``min(1.0, x)`` is ``x if x < 1.0 else 1.0``.

The free distance along a curved path skips work that cannot change its
result: a reading whose disk stays more than a margin (1e-9 of the sizes
involved, far above the rounding) away from the path's circle, or from the
samples a chord's length can reach, never meets a sample, so its samples are
not evaluated; a reading's scan stops where a contact could no longer be
below the least one found (a contact between samples k − 1 and k is at least
sample k − 1's path length). Samples are evaluated once, when first needed.
The first contact of every reading that has one, and the least of them, are
those numpy finds in its whole (samples × readings) table.
``tests/shields/test_stop_guard_kernel.py`` ties both kernels to their
references on random rings, paths, commands and motions, on presets and
generated robots.

The decision kernel compiles the helpers of :mod:`shields.sigma_numba` and
:mod:`shields.stopping_numba` into its cached code, and numba's cache checks
only this file: this module records both files' SHA-256 and refuses to load
when either differs (a change there must change the line here).
"""

from __future__ import annotations

import math

import numpy as np

from shields import hypot2
from shields.kernel_files import check_recorded
from shields.sigma_numba import _lam_of, _speeds, _work, check_helpers, jit
from shields.stopping_numba import _profile_row, check_profile_helpers

__all__ = ["PARAMS", "free_distance_kernel", "guard_kernel", "py_hypot", "sanitized"]

#: SHA-256 of shields/sigma_numba.py, whose helpers this module's cached kernels contain (see check_helpers).
SIGMA_NUMBA_SHA256 = "020c3655bedd5cae713bd0a0491765034c20a16cda93a21158eed51d2a62c51a"
#: SHA-256 of shields/stopping_numba.py, whose braking profile this module's cached kernels contain.
STOPPING_NUMBA_SHA256 = "40109fe2c919ce253d72ec03434480a54b5b616790551ee28cfce3580df3a4f0"
check_helpers(SIGMA_NUMBA_SHA256, "shields/stop_guard_numba.py")
check_profile_helpers(STOPPING_NUMBA_SHA256, "shields/stop_guard_numba.py")
#: SHA-256 of shields/hypot2.py, whose function this module compiles into its cached kernels.
HYPOT2_SHA256 = "e78df1d4dcfa1f8c438247456304419badbe5b6bb797385d682dac6f02a61bf1"
check_recorded(HYPOT2_SHA256, "shields/hypot2.py", "HYPOT2_SHA256", "shields/stop_guard_numba.py")

#: The slots of the decision kernel's parameter vector, in order.
PARAMS: tuple[str, ...] = (
    "base_width",  # the robot's radius plus the clearance [m]
    "half_gap",  # sin(π / K): half the gap between two rays per metre of range
    "arc_step",  # the curved path's sampling [m]
    "arc_samples",  # and its most samples
    "creep",  # below this speed [m/s] the current motion is not checked
    "still_safe",  # the current motion counts as too fast below this fraction of it
    "constant",  # 1: the constant-deceleration model, 0: braking at the reserve
    "decel",  # the constant model's deceleration a [m/s^2]
    "reaction",  # the reaction time t_r [s]
    "reaction_decel_sq",  # (t_r a) ** 2, as Python computes it (the C library's pow)
)
_WIDTH, _HALF_GAP, _ARC_STEP, _ARC_SAMPLES, _CREEP, _STILL_SAFE, _CONSTANT, _DECEL, _TR, _TA2 = range(len(PARAMS))

#: The free distance's skip margin, relative to the sizes involved [m/m].
_SKIP = 1e-9


# ---------------------------------------------------------------- Python's floats
#: CPython 3.11's ``math.hypot`` of two floats, compiled (the reference calls the same function).
py_hypot = jit(hypot2.hypot2)


# ---------------------------------------------------------------- the readings
@jit
def sanitized(ranges: np.ndarray) -> np.ndarray:
    """A copy of the readings with every NaN, infinite or negative one set to 0 (``StopGuard.sense``'s rule)."""
    out = np.empty(ranges.shape[0])
    for i in range(ranges.shape[0]):
        r = ranges[i]
        out[i] = r if math.isfinite(r) and r >= 0 else 0.0
    return out


# ---------------------------------------------------------------- the free distance
@jit
def _sample(
    j: int, num: int, step: float, horizon: float, curvature: float, d0: float, d1: float, pts: np.ndarray
) -> None:
    """Sample j of the curved path into pts[:, j] (path length, x, y), as the reference's arrays have it."""
    s = (j / (num - 1)) * horizon if step == 0 else j * step + 0.0
    if j == num - 1:
        s = horizon  # np.linspace sets the end exactly
    th = curvature * s
    along, left = math.sin(th) / curvature, (1.0 - math.cos(th)) / curvature
    pts[0, j], pts[1, j], pts[2, j] = s, along * d0 - left * d1, along * d1 + left * d0
    pts[3, j] = 1.0


@jit
def _gap(
    j: int,
    num: int,
    step: float,
    horizon: float,
    c: float,
    d0: float,
    d1: float,
    pts: np.ndarray,
    px: float,
    py: float,
    w: float,
) -> float:
    """The disk's clearance at sample j to the reading (px, py) of width w (evaluating the sample once)."""
    if pts[3, j] == 0.0:
        _sample(j, num, step, horizon, c, d0, d1, pts)
    return math.hypot(pts[1, j] - px, pts[2, j] - py) - w


@jit
def free_distance_kernel(
    ranges: np.ndarray,
    unit: np.ndarray,
    base_width: float,
    half_gap: float,
    d0: float,
    d1: float,
    curvature: float,
    reach: float,
    arc_step: float,
    arc_samples: int,
) -> float:
    """Path length before the disk meets a reading [m] (inf: none within ``reach``); see the module doc.

    Args:
        ranges: the readings (finite, >= 0), (K,).
        unit: the rays' unit vectors, (K, 2).
        base_width: the robot's radius plus the clearance [m].
        half_gap: sin(π / K), half the gap between two rays per metre of range.
        d0, d1: the unit direction the path starts along.
        curvature: ω / |v| [1/m].
        reach: how far the path is followed [m].
        arc_step, arc_samples: the curved path's sampling [m] and its most samples.
    """
    k = ranges.shape[0]
    px, py, width, dist = np.empty(k), np.empty(k), np.empty(k), np.empty(k)
    toward = np.empty(k, dtype=np.bool_)
    r_max, p_max = -np.inf, -np.inf
    for i in range(k):
        r = max(ranges[i], 1e-9)
        px[i], py[i] = r * unit[i, 0], r * unit[i, 1]
        width[i] = base_width + r * half_gap
        toward[i] = unit[i, 0] * d0 + unit[i, 1] * d1 > 1e-12
        r_max = max(r_max, r)
        dist[i] = math.hypot(px[i], py[i])
        p_max = max(p_max, dist[i])
    if abs(curvature) * min(reach, 2.0 * r_max) < 1e-3:
        best = np.inf
        for i in range(k):
            side = abs(px[i] * d1 - py[i] * d0)
            if toward[i] and side < width[i]:
                best = min(best, (px[i] * d0 + py[i] * d1) - math.sqrt(width[i] * width[i] - side * side))
        return max(0.0, best)
    horizon = min(reach, 2.0 * math.pi / abs(curvature), p_max + 1.0)
    num = max(2, min(arc_samples, math.ceil(horizon / arc_step) + 1))
    step = horizon / (num - 1)
    pts = np.zeros((4, num))  # path length, x, y, evaluated (1.0) of every sample
    inside = np.empty(k, dtype=np.bool_)
    for i in range(k):
        inside[i] = _gap(0, num, step, horizon, curvature, d0, d1, pts, px[i], py[i], width[i]) < 0
        if inside[i] and toward[i]:
            return 0.0
    return max(0.0, _first_contact(px, py, width, dist, inside, num, step, horizon, curvature, d0, d1, pts))


@jit
def _first_contact(
    px: np.ndarray,
    py: np.ndarray,
    width: np.ndarray,
    dist: np.ndarray,
    inside: np.ndarray,
    num: int,
    step: float,
    horizon: float,
    c: float,
    d0: float,
    d1: float,
    pts: np.ndarray,
) -> float:
    """The least first contact along the circular path over the readings not inside the disk at its start (inf: none).

    The path's samples lie on the circle of centre (−d1, d0) / c and radius |d| / |c|,
    and a sample at path length s is at most |d| s from the start.
    """
    dn = math.hypot(d0, d1)
    radius, cx, cy = dn / abs(c), -d1 / c, d0 / c
    best = np.inf
    for i in range(px.shape[0]):
        if inside[i]:
            continue
        w = width[i]
        margin = _SKIP * (1.0 + radius + dist[i] + w)
        if abs(math.hypot(px[i] - cx, py[i] - cy) - radius) - w > margin:
            continue  # the disk never comes near the reading on this circle
        near = (dist[i] - w - margin) / dn  # no sample this close to the start meets the reading
        if near > horizon:
            continue
        j0 = max(1, int(near / step) - 1) if near > step else 1  # the samples before j0 are all closer than near
        if pts[3, j0 - 1] == 0.0:
            _sample(j0 - 1, num, step, horizon, c, d0, d1, pts)
        if pts[0, j0 - 1] >= best:
            continue
        g_prev = _gap(j0 - 1, num, step, horizon, c, d0, d1, pts, px[i], py[i], w)
        for j in range(j0, num):
            if pts[0, j - 1] >= best:
                break  # a contact from here on is at least best
            g = _gap(j, num, step, horizon, c, d0, d1, pts, px[i], py[i], w)
            if g < 0:
                s0, s1 = pts[0, j - 1], pts[0, j]
                best = min(best, s0 + (s1 - s0) * g_prev / (g_prev - g))
                break
            g_prev = g
    return best


# ---------------------------------------------------------------- the decision
@jit
def guard_kernel(
    ranges: np.ndarray,
    unit: np.ndarray,
    tab: np.ndarray,
    model: np.ndarray,
    grid_u: np.ndarray,
    par: np.ndarray,
    q0: float,
    q1: float,
    q2: float,
    c0: float,
    c1: float,
    c2: float,
    out: np.ndarray,
) -> float:
    """The guard's decision for one period: what ``StopGuard._guarded_reference`` returns.

    Args:
        ranges, unit: the sanitised readings (K,) and the rays' unit vectors (K, 2).
        tab, model: :func:`shields.sigma_numba.pack` of the robot with the inner shield's margins.
        grid_u: the braking profile's grid u_k, (GRID + 1,).
        par: the parameters named by :data:`PARAMS`.
        q0, q1, q2: the current twist (NaN: not checked).
        c0, c1, c2: the command (finite).
        out: (3,): the guarded command, when there is one.

    Returns:
        The guard's scale: inf when the command passes unchanged (β >= 1);
        0.0 when the current motion is too fast and ``out`` is it slowed to its
        safe speed; else β < 1 (or NaN) and ``out`` is the command scaled by λ β.
    """
    grid = grid_u.shape[0] - 1
    work = _work(tab)
    prof = np.empty((3, grid + 1))  # the braking time, distance and stopping distance of the twist being fitted
    finite = math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2)
    if finite and py_hypot(q0, q1) > par[_CREEP]:
        m = _lam_capped(model, work, q0, q1, q2)
        s0, s1, s2 = q0 * m, q1 * m, q2 * m
        now = _fit(ranges, unit, tab, model, work, grid_u, par, s0, s1, s2, prof)
        if now < par[_STILL_SAFE]:
            out[0], out[1], out[2] = s0 * now, s1 * now, s2 * now
            return 0.0
    m = _lam_capped(model, work, c0, c1, c2)
    beta = _fit(ranges, unit, tab, model, work, grid_u, par, c0 * m, c1 * m, c2 * m, prof)
    if beta >= 1.0:
        return math.inf
    f = m * beta
    out[0], out[1], out[2] = c0 * f, c1 * f, c2 * f
    return beta


@jit
def _lam_capped(model: np.ndarray, work: np.ndarray, q0: float, q1: float, q2: float) -> float:
    """min(1.0, λ(q)) as Python takes it, λ the compiled lam_one's."""
    w = work[5]
    _speeds(model, q0, q1, q2, w)
    lam = _lam_of(model, w)
    return lam if lam < 1.0 else 1.0


@jit
def _fit(
    ranges: np.ndarray,
    unit: np.ndarray,
    tab: np.ndarray,
    model: np.ndarray,
    work: np.ndarray,
    grid_u: np.ndarray,
    par: np.ndarray,
    s0: float,
    s1: float,
    s2: float,
    prof: np.ndarray,
) -> float:
    """``StopGuard._fit``: the largest β in [0, 1] with which β s stops within the free distance along its path."""
    v = py_hypot(s0, s1)
    if not v > 0:
        return 1.0
    d0, d1, k = s0 / v, s1 / v, s2 / v
    width, gap, step, samples = par[_WIDTH], par[_HALF_GAP], par[_ARC_STEP], int(par[_ARC_SAMPLES])
    t_r = par[_TR]
    if par[_CONSTANT] != 0.0:
        a = par[_DECEL]
        room = free_distance_kernel(ranges, unit, width, gap, d0, d1, k, v * t_r + v * v / (2.0 * a), step, samples)
        reach = -t_r * a + math.sqrt(par[_TA2] + 2.0 * a * room) if math.isfinite(room) else math.inf
        r = reach / v
        return r if r < 1.0 else 1.0
    grid = grid_u.shape[0] - 1
    _profile_row(tab, model, work, s0, s1, s2, False, grid, prof[0:1], prof[1:2], 0)
    need = prof[2]
    for j in range(grid + 1):
        need[j] = grid_u[j] * v * t_r + prof[1, j]  # reaction, then braking, from u_j s
    room = free_distance_kernel(ranges, unit, width, gap, d0, d1, k, need[grid], step, samples)
    return _largest_within(grid_u, need, room)


@jit
def _largest_within(u: np.ndarray, need: np.ndarray, room: float) -> float:
    """``stop_guard._largest_within``: the largest β with the piecewise-linear need(β) at most room."""
    last = need.shape[0] - 1
    if need[last] <= room:
        return 1.0
    k = 0  # np.argmax(need > room): the first grid point past room (0 if none)
    for j in range(last + 1):
        if need[j] > room:
            k = j
            break
    below = k - 1 if k > 0 else last  # numpy's index -1
    lo, hi = need[below], need[k]
    if not math.isfinite(hi):
        return u[below]
    return u[below] + (room - lo) / (hi - lo) * (u[k] - u[below])
