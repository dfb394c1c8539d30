"""|v| of a planar vector as CPython 3.11's ``math.hypot`` computes it, in plain Python (no numba).

The stop guard's reference (:class:`shields.stop_guard.StopGuard`) and its
compiled decision (:mod:`shields.stop_guard_numba`, which compiles this
function) both take a speed's magnitude from :func:`hypot2`, so they agree
bit for bit on any interpreter: CPython's own ``math.hypot`` is not the C
library's (they differ in the last bit about once in 300 pairs) and its
algorithm changed in 3.12. On 3.11 it is ``math.hypot`` exactly (a test
checks it there).

numba compiles this file's function into the stop guard's cached kernels
and checks only that module's file: :mod:`shields.stop_guard_numba` records
this file's SHA-256 and refuses to load when it differs.
"""

from __future__ import annotations

import math

__all__ = ["hypot2"]

#: Veltkamp's splitter 2**27 + 1 (CPython's vector_norm).
_T27 = 134217729.0


def hypot2(x: float, y: float) -> float:
    """``math.hypot(x, y)`` as CPython 3.11 computes it (vector_norm: exact squares, compensated sum, a correction).

    The C library's ``hypot`` (numba's ``math.hypot``, ``np.hypot``) is not always the same float.
    """
    ax, ay = abs(x), abs(y)
    big = 0.0
    if ax > big:
        big = ax
    if ay > big:
        big = ay
    if math.isinf(big):
        return big
    if ax != ax or ay != ay:
        return math.nan
    if big == 0.0:
        return big
    big_e = math.frexp(big)[1]
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if big_e < -1023:  # the largest is deep in the subnormals: divide by it instead of scaling
        for v in (ax, ay):
            t = v / big
            t = t * t
            old = csum
            csum += t
            frac1 += (old - csum) + t
        return big * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -big_e)
    for v in (ax, ay):
        t = v * scale
        split = t * _T27
        hi = split - (split - t)
        lo = t - hi
        sq = hi * hi
        old = csum
        csum += sq
        frac1 += (old - csum) + sq
        sq = 2.0 * hi * lo
        old = csum
        csum += sq
        frac2 += (old - csum) + sq
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    split = h * _T27
    hi = split - (split - h)
    lo = h - hi
    sq = -hi * hi
    old = csum
    csum += sq
    frac1 += (old - csum) + sq
    sq = -2.0 * hi * lo
    old = csum
    csum += sq
    frac2 += (old - csum) + sq
    sq = -lo * lo
    old = csum
    csum += sq
    frac3 += (old - csum) + sq
    t = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + t / (2.0 * h)) / scale
