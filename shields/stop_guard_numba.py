"""Compiled kernel (numba) of the stop guard's free distance along a path.

The specification is :meth:`shields.stop_guard.StopGuard._free_distance_numpy`:
the straight path's closed form, or the circular path sampled as
``np.linspace`` samples it, with the disk's clearance to every reading and
the first contact interpolated between two samples. The kernel runs the same
floating-point operations in the same order (``np.linspace`` is
``k * (stop / (num − 1))`` with the last sample set to ``stop``; ``x ** 2`` is
``x * x``; ``np.sin``, ``np.cos``, ``np.hypot`` and ``np.sqrt`` are the C
library's, as numba's ``math`` functions are), so the result is the same bit
for bit. It scans each reading's samples only up to its first contact, where
numpy builds the whole (samples × readings) table: the first contact and the
least of them do not depend on the rest. ``tests/shields/test_shield_kernels.py``
ties the two on random rings, paths and reaches.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["free_distance_kernel"]

_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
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
    px, py, width = np.empty(k), np.empty(k), np.empty(k)
    toward = np.empty(k, dtype=np.bool_)
    r_max, p_max = -np.inf, -np.inf
    for i in range(k):
        r = max(ranges[i], 1e-9)
        px[i], py[i] = r * unit[i, 0], r * unit[i, 1]
        width[i] = base_width + r * half_gap
        toward[i] = unit[i, 0] * d0 + unit[i, 1] * d1 > 1e-12
        r_max = max(r_max, r)
        p_max = max(p_max, math.hypot(px[i], py[i]))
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
    s, x, y = np.empty(num), np.empty(num), np.empty(num)
    for j in range(num):
        s[j] = (j / (num - 1)) * horizon if step == 0 else j * step + 0.0
    s[num - 1] = horizon
    for j in range(num):
        th = curvature * s[j]
        along, left = math.sin(th) / curvature, (1.0 - math.cos(th)) / curvature
        x[j] = along * d0 - left * d1
        y[j] = along * d1 + left * d0
    inside = np.empty(k, dtype=np.bool_)
    for i in range(k):
        inside[i] = math.hypot(x[0] - px[i], y[0] - py[i]) - width[i] < 0
        if inside[i] and toward[i]:
            return 0.0
    best = np.inf
    for i in range(k):
        if inside[i]:
            continue
        g_prev = math.hypot(x[0] - px[i], y[0] - py[i]) - width[i]
        for j in range(1, num):
            g = math.hypot(x[j] - px[i], y[j] - py[i]) - width[i]
            if g < 0:
                best = min(best, s[j - 1] + (s[j] - s[j - 1]) * g_prev / (g_prev - g))
                break
            g_prev = g
    return max(0.0, best)
