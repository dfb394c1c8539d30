"""The compiled twin of :func:`kiwi_env.flight.flight_reference` (numba; the ``fast`` extra).

It reads the substeps' world velocities where :func:`kiwi_env.substeps_numba.period`
wrote them in its float workspace, with the same operations in the same order
as the reference (no fastmath), so the same floats.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shields.numba_dispatch import uncounted

__all__ = ["flight"]


#: Cached, no GIL, and no reference counting: nothing here allocates (:func:`shields.numba_dispatch.uncounted`).
_kernel = njit(**uncounted(cache=True, nogil=True))


@_kernel
def flight(
    kf: np.ndarray, o_vel: int, nsub: int, dt: float, x: float, y: float, a: float
) -> tuple[float, float, float, float, float, float, float]:
    """:func:`kiwi_env.flight.flight_reference` with the velocities read from ``kf[o_vel]`` on."""
    x0, y0 = x, y
    reach2 = 0.0
    vx = vy = w = 0.0
    for k in range(nsub):
        v = o_vel + 3 * k
        vx, vy, w = kf[v], kf[v + 1], kf[v + 2]
        x = x + (vx + 0.0) * dt
        y = y + (vy + 0.0) * dt
        a = a + (w + 0.0) * dt
        dx, dy = x - x0, y - y0
        reach2 = max(reach2, dx * dx + dy * dy)
    return x, y, a, vx + 0.0, vy + 0.0, w + 0.0, math.sqrt(reach2)
