"""Compiled kernel (numba) of the braking profile, the stop guard's per-step integrals.

The specification is :func:`shields.stopping._braking_profile_numpy`: σ at
the grid states u_k q braking along −q (:func:`shields.sigma_numba`'s σ,
the same floats as :func:`shields.acceleration_reserve`), 1/σ, and the two
running sums in numpy's order (``cumsum`` adds left to right); ``u_k`` as
``np.linspace`` gives it; ``|v|`` is ``math.hypot``,
which numba takes from the C library as ``np.hypot`` does. The test ties it
to the reference bit for bit (``tests/shields/test_shield_kernels.py``).
"""

from __future__ import annotations

import math

import numpy as np

from shields.sigma_numba import Packed, _detail, _speeds, _work, check_helpers, jit

__all__ = ["braking_arrays"]

#: SHA-256 of shields/sigma_numba.py, whose helpers this module's cached kernels contain (see check_helpers).
SIGMA_NUMBA_SHA256 = "ca6ac46c27c17ff234ca9e5678a1fd53f239072f06c5e75552bdd971bbba0c01"
check_helpers(SIGMA_NUMBA_SHA256, "shields/stopping_numba.py")


@jit
def _profile_kernel(
    tab: np.ndarray, model: np.ndarray, q: np.ndarray, keep_spin: bool, grid: int, time: np.ndarray, dist: np.ndarray
) -> None:
    """time and distance (N, grid + 1) from rest to u_k q_i for every twist q_i (N, 3)."""
    work = _work(tab)
    g0, g1, ws = work[0], work[1], work[4]
    du = 1.0 / grid
    for i in range(q.shape[0]):
        q0, q1, q2 = q[i, 0], q[i, 1], q[i, 2]
        b2 = 0.0 if keep_spin else -q2
        speed = math.hypot(q0, q1)
        t_sum = d_sum = 0.0
        time[i, 0] = 0.0
        dist[i, 0] = speed * 0.0 if speed > 0 else 0.0
        for k in range(1, grid + 1):
            u = 1.0 if k == grid else k * du  # np.linspace: k times the step, the end exact
            s0, s1, s2 = u * q0, u * q1, q2 * 1.0 if keep_spin else u * q2
            _speeds(model, s0, s1, s2, ws)
            sigma = _detail(tab, model, s0, s1, s2, -q0, -q1, b2, ws, g0, g1)[0]
            inv = 1.0 / sigma if sigma > 0 else math.inf  # σ = inf (q = 0) gives 0
            t_sum = t_sum + inv * du
            d_sum = d_sum + u * inv * du
            time[i, k] = t_sum
            d = math.inf if math.isinf(d_sum) else speed * d_sum
            dist[i, k] = d if speed > 0 else 0.0


def braking_arrays(p: Packed, twist: np.ndarray, keep_spin: bool, grid: int) -> tuple[np.ndarray, np.ndarray]:
    """(distance, time), each (..., grid + 1), of the braking profile of every twist in ``twist`` (..., 3)."""
    q = np.asarray(twist, dtype=float)
    lead = q.shape[:-1]
    flat = np.ascontiguousarray(q.reshape(-1, 3))
    time = np.empty((flat.shape[0], grid + 1))
    dist = np.empty((flat.shape[0], grid + 1))
    _profile_kernel(p.tab, p.model, flat, keep_spin, grid, time, dist)
    return dist.reshape(*lead, grid + 1), time.reshape(*lead, grid + 1)
