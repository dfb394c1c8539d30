"""Compiled kernel (numba) of the braking profile, the stop guard's per-step integrals.

The specification is :func:`shields.stopping._braking_profile_numpy`: σ at
the grid states u_k q braking along −q (:func:`shields.sigma_numba`'s σ,
the same floats as :func:`shields.acceleration_reserve`), 1/σ, and the two
running sums in numpy's order (``cumsum`` adds left to right); ``u_k`` as
``np.linspace`` gives it; ``|v|`` is ``math.hypot``,
which numba takes from the C library as ``np.hypot`` does. The test ties it
to the reference bit for bit (``tests/shields/test_shield_kernels.py``).

The stop guard's decision kernel (:mod:`shields.stop_guard_numba`) compiles
:func:`_profile_row` into its own cached code, so it records this file's
SHA-256 (:func:`check_profile_helpers`), as this file records sigma_numba's.
"""

from __future__ import annotations

import math

import numpy as np

from shields.kernel_files import check_recorded, file_sha256
from shields.sigma_numba import _N, Packed, _g0, _g1, _np_min_acc, _ratio, _speeds, _work, check_helpers, jit

__all__ = ["braking_arrays", "check_profile_helpers", "profile_helpers_sha256"]

#: SHA-256 of shields/sigma_numba.py, whose helpers this module's cached kernels contain (see check_helpers).
SIGMA_NUMBA_SHA256 = "020c3655bedd5cae713bd0a0491765034c20a16cda93a21158eed51d2a62c51a"
check_helpers(SIGMA_NUMBA_SHA256, "shields/stopping_numba.py")


def profile_helpers_sha256() -> str:
    """SHA-256 of this file, whose :func:`_profile_row` the stop guard's kernel compiles into its cached code."""
    return file_sha256("shields/stopping_numba.py")


def check_profile_helpers(recorded: str, module: str) -> None:
    """Refuse to load ``module`` if it was written against another version of this file (as sigma_numba's check).

    Raises:
        RuntimeError: the recorded SHA-256 is not this file's (the message says what to change).
    """
    check_recorded(recorded, "shields/stopping_numba.py", "STOPPING_NUMBA_SHA256", module)


@jit
def _braking_sigma(
    tab: np.ndarray, model: np.ndarray, s0: float, s1: float, s2: float, g1: np.ndarray, w: np.ndarray, g0: np.ndarray
) -> float:
    """σ at the state s for the rows' g1 of the braking direction: ``sigma_numba._detail``'s σ, nothing else.

    The direction is the same at every grid state, so its g1 is computed once
    per profile; a state that violates a row has σ = 0, as _detail has it.
    """
    _speeds(model, s0, s1, s2, w)
    _g0(tab, model, s0, s1, s2, w, g0)
    sigma = math.inf
    for k in range(5 * int(model[_N])):
        a, b = g0[k], g1[k]
        if a > 0 or not (math.isfinite(a) and math.isfinite(b)):
            return 0.0
        sigma = _np_min_acc(sigma, _ratio(a, b))
    return sigma


@jit
def _profile_row(
    tab: np.ndarray,
    model: np.ndarray,
    work: np.ndarray,
    q0: float,
    q1: float,
    q2: float,
    keep_spin: bool,
    grid: int,
    time: np.ndarray,
    dist: np.ndarray,
    i: int,
) -> None:
    """Row i of time and distance (..., grid + 1): the profile of the one twist (q0, q1, q2)."""
    g0, g1, ws = work[0], work[1], work[4]
    du = 1.0 / grid
    b2 = 0.0 if keep_spin else -q2
    for k in range(5 * int(model[_N])):
        g1[k] = _g1(tab, k, -q0, -q1, b2)
    speed = math.hypot(q0, q1)
    t_sum = d_sum = 0.0
    time[i, 0] = 0.0
    dist[i, 0] = speed * 0.0 if speed > 0 else 0.0
    for k in range(1, grid + 1):
        u = 1.0 if k == grid else k * du  # np.linspace: k times the step, the end exact
        if math.isinf(t_sum) and math.isinf(d_sum):  # both sums stay inf (they add terms >= 0) whatever σ is now
            inv = math.inf
        else:
            s0, s1, s2 = u * q0, u * q1, q2 * 1.0 if keep_spin else u * q2
            sigma = _braking_sigma(tab, model, s0, s1, s2, g1, ws, g0)
            inv = 1.0 / sigma if sigma > 0 else math.inf  # σ = inf (q = 0) gives 0
        t_sum = t_sum + inv * du
        d_sum = d_sum + u * inv * du
        time[i, k] = t_sum
        d = math.inf if math.isinf(d_sum) else speed * d_sum
        dist[i, k] = d if speed > 0 else 0.0


@jit
def _profile_kernel(
    tab: np.ndarray, model: np.ndarray, q: np.ndarray, keep_spin: bool, grid: int, time: np.ndarray, dist: np.ndarray
) -> None:
    """time and distance (N, grid + 1) from rest to u_k q_i for every twist q_i (N, 3)."""
    work = _work(tab)
    for i in range(q.shape[0]):
        _profile_row(tab, model, work, q[i, 0], q[i, 1], q[i, 2], keep_spin, grid, time, dist, i)


def braking_arrays(p: Packed, twist: np.ndarray, keep_spin: bool, grid: int) -> tuple[np.ndarray, np.ndarray]:
    """(distance, time), each (..., grid + 1), of the braking profile of every twist in ``twist`` (..., 3)."""
    q = np.asarray(twist, dtype=float)
    lead = q.shape[:-1]
    flat = np.ascontiguousarray(q.reshape(-1, 3))
    time = np.empty((flat.shape[0], grid + 1))
    dist = np.empty((flat.shape[0], grid + 1))
    _profile_kernel(p.tab, p.model, flat, keep_spin, grid, time, dist)
    return dist.reshape(*lead, grid + 1), time.reshape(*lead, grid + 1)
