"""Compiled range readings (numba; the ``fast`` extra): Chipmunk's segment query against the static scenery.

:func:`cast` is what :meth:`kiwi_env.sim.Simulator.ray_cast` asks pymunk
for, ray by ray (``cpSpaceSegmentQueryFirst`` with radius 0 from the body
origin), for the shapes the simulator builds: the arena walls (rounded
segments), circles and convex polygons, all on the static body. It runs
the floating-point operations of Chipmunk's own shape queries (Munk2D's
``cpSegmentShapeSegmentQuery``, ``CircleSegmentQuery`` and
``cpPolyShapeSegmentQuery``, radius 0) in their order, with no fastmath, so
a ray's range is the pymunk query's bit for bit; ``tests/kiwi_env/test_rays.py``
holds the two to that on random layouts, poses, angles and ranges. The
pymunk query stays the specification (``KIWI_KERNELS=reference`` runs it).

Two things the kernel leaves to pymunk, flagging the ray (``flags[k] = 1``)
for the caller to ask pymunk instead:

* a ray whose origin lies on or inside a shape (within ``_INSIDE`` metres):
  Chipmunk answers alpha 0 from a point query first;
* a ray whose best two hits on different shapes lie within ``_TIE`` of each
  other (in alpha, the fraction of the ray), and a ray nearly parallel to a
  polygon face that it could reach (Munk2D skips a face whose
  ``|a·n − b·n| < 1e-5``, older Chipmunk divides). Chipmunk's bounding-box
  tree skips a shape whose box the ray enters no sooner than the best hit so
  far; a skipped shape can only have been the nearest when its hit and the
  box entry differ by rounding, so the nearest two hits then lie within
  rounding of each other. Such rays (through the very corner of two shapes)
  are rare, and pymunk answers them as it always did.

``flags[k]`` is otherwise what the ray hit: 0 nothing, 2 a segment's face,
3 a segment's rounded end, 4 a circle, 5 a polygon face (the tests count them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from kiwi_env.rays import CIRCLE, FALLBACK, MISS, POLY_FACE, SEGMENT_END, SEGMENT_FACE
from shields.numba_dispatch import uncounted

_TIE = 1e-6  # [alpha]
_INSIDE = 1e-6  # [m]
_NEAR_PARALLEL = 10e-6  # Munk2D's bound on |a·n − b·n| in cpPolyShapeSegmentQuery


#: Cached, no GIL, and no reference counting: nothing here allocates (:func:`shields.numba_dispatch.uncounted`).
_kernel = njit(**uncounted(cache=True, nogil=True))


@_kernel
def _circle(cx: float, cy: float, r1: float, ax: float, ay: float, bx: float, by: float) -> float:
    """CircleSegmentQuery with r2 = 0: the hit's alpha, or 1.0 (Chipmunk's blank) for a miss."""
    dax, day = ax - cx, ay - cy
    dbx, dby = bx - cx, by - cy
    rsum = r1 + 0.0
    aa = dax * dax + day * day
    ab = dax * dbx + day * dby
    qa = aa - 2.0 * ab + (dbx * dbx + dby * dby)
    qb = ab - aa
    det = qb * qb - qa * (aa - rsum * rsum)
    if det >= 0.0:
        t = (-qb - math.sqrt(det)) / qa
        if 0.0 <= t <= 1.0:
            return t
    return 1.0


@_kernel
def _segment(segs: np.ndarray, i: int, ax: float, ay: float, bx: float, by: float) -> tuple[float, int]:
    """cpSegmentShapeSegmentQuery with r2 = 0 on row i = (ta, tb, tn, r): alpha (1.0 for a miss) and the part hit."""
    tax, tay, tbx, tby = segs[i, 0], segs[i, 1], segs[i, 2], segs[i, 3]
    nx, ny, sr = segs[i, 4], segs[i, 5], segs[i, 6]
    d = (tax - ax) * nx + (tay - ay) * ny
    r = sr + 0.0
    fnx, fny = (-nx, -ny) if d > 0.0 else (nx, ny)
    offx, offy = fnx * r - ax, fny * r - ay
    sax, say = tax + offx, tay + offy
    sbx, sby = tbx + offx, tby + offy
    dx, dy = bx - ax, by - ay
    if (dx * say - dy * sax) * (dx * sby - dy * sbx) <= 0.0:
        d_offset = d + (-r if d > 0.0 else r)
        ad = -d_offset
        bd = (dx * nx + dy * ny) - d_offset
        if ad * bd < 0.0:
            return ad / (ad - bd), SEGMENT_FACE
        return 1.0, MISS
    if r != 0.0:
        t1 = _circle(tax, tay, sr, ax, ay, bx, by)
        t2 = _circle(tbx, tby, sr, ax, ay, bx, by)
        return (t1 if t1 < t2 else t2), SEGMENT_END
    return 1.0, MISS


@_kernel
def _poly(planes: np.ndarray, lo: int, hi: int, ax: float, ay: float, bx: float, by: float) -> float:
    """cpPolyShapeSegmentQuery with r = r2 = 0 on planes[lo:hi] = (v0, n): alpha (1.0 for a miss), or -1.0 to fall back.

    As in Chipmunk, a later face that passes its test replaces an earlier one's alpha.
    """
    count = hi - lo
    alpha = 1.0
    for i in range(count):
        vx, vy, nx, ny = planes[lo + i, 0], planes[lo + i, 1], planes[lo + i, 2], planes[lo + i, 3]
        an = ax * nx + ay * ny
        d = an - (vx * nx + vy * ny) - 0.0
        if d < 0.0:
            continue
        bn = bx * nx + by * ny
        if an - bn < _NEAR_PARALLEL and an - bn > -_NEAR_PARALLEL:
            return -1.0  # Munk2D skips this face, Chipmunk divides: pymunk's own build decides
        t = d / (an - bn)
        if t < 0.0 or t > 1.0:
            continue
        px, py = ax * (1.0 - t) + bx * t, ay * (1.0 - t) + by * t
        dt = nx * py - ny * px
        j = lo + (i - 1 + count) % count
        if nx * planes[j, 1] - ny * planes[j, 0] <= dt and dt <= nx * vy - ny * vx:
            alpha = t
    return alpha


@_kernel
def _inside(segs: np.ndarray, circles: np.ndarray, planes: np.ndarray, starts: np.ndarray, x: float, y: float) -> bool:
    """Whether (x, y) lies within ``_INSIDE`` of a shape or inside one (a margin, not Chipmunk's arithmetic)."""
    for s in segs:
        ex, ey = s[2] - s[0], s[3] - s[1]
        ll = ex * ex + ey * ey
        u = ((x - s[0]) * ex + (y - s[1]) * ey) / ll if ll > 0.0 else 0.0
        u = min(max(u, 0.0), 1.0)
        if math.hypot(x - s[0] - u * ex, y - s[1] - u * ey) <= s[6] + _INSIDE:
            return True
    for c in circles:
        if math.hypot(x - c[0], y - c[1]) <= c[2] + _INSIDE:
            return True
    for k in range(len(starts) - 1):
        outside = -math.inf
        for i in range(starts[k], starts[k + 1]):
            p = planes[i]
            outside = max(outside, (x - p[0]) * p[2] + (y - p[1]) * p[3])
        if outside <= _INSIDE:  # a convex polygon: at least this far outside when positive
            return True
    return False


@_kernel
def _beyond(b: np.ndarray, j: int, ox: float, oy: float, c: float, s: float, max_range: float, best: float) -> bool:
    """Whether the ray from (ox, oy) along (c, s) misses bounding circle j, or meets it only past ``best + _TIE``.

    A margin of ``_INSIDE`` keeps the test on the safe side of rounding: a shape it
    skips is no hit for Chipmunk, or one no nearer than the tie band.
    """
    ux, uy, rb = b[j, 0] - ox, b[j, 1] - oy, b[j, 2] + _INSIDE
    along = ux * c + uy * s
    return abs(ux * s - uy * c) > rb or along < -rb or (along - rb) / max_range > best + _TIE


@_kernel
def cast(
    ox: float,
    oy: float,
    th: float,
    angles: np.ndarray,
    max_range: float,
    segs: np.ndarray,
    circles: np.ndarray,
    planes: np.ndarray,
    starts: np.ndarray,
    bounds: np.ndarray,
    ranges: np.ndarray,
    flags: np.ndarray,
) -> int:
    """Ranges from (ox, oy) along body angles ``angles`` (heading ``th``) into ``ranges``; returns the fall-backs.

    ``segs`` rows are (ta_x, ta_y, tb_x, tb_y, tn_x, tn_y, r), ``circles`` rows (c_x, c_y, r),
    ``planes`` rows (v0_x, v0_y, n_x, n_y), polygon k owning rows ``starts[k]:starts[k + 1]``,
    ``bounds`` the polygons' bounding circles (c_x, c_y, r). Only the walls are tried on
    every ray; a circle or polygon whose bounding circle the ray misses (or meets only
    beyond the nearest hit so far) cannot change the range or the tie test, and is skipped.
    """
    if _inside(segs, circles, planes, starts, ox, oy):
        flags[:] = FALLBACK
        return len(angles)
    fallbacks = 0
    for k in range(len(angles)):
        wa = th + angles[k]
        c, s = math.cos(wa), math.sin(wa)
        bx, by = ox + max_range * c, oy + max_range * s
        # Chipmunk's blank answer (alpha 1.0, no shape) competes too: a hit just short of 1.0 is a near tie.
        best, second, kind, fall = 1.0, 1.0, MISS, False
        for i in range(len(segs)):
            t, part = _segment(segs, i, ox, oy, bx, by)
            if t < best:
                best, second, kind = t, best, part
            elif t < second:
                second = t
        for i in range(len(circles)):
            if _beyond(circles, i, ox, oy, c, s, max_range, best):
                continue
            t = _circle(circles[i, 0], circles[i, 1], circles[i, 2], ox, oy, bx, by)
            if t < best:
                best, second, kind = t, best, CIRCLE
            elif t < second:
                second = t
        for j in range(len(starts) - 1):
            if _beyond(bounds, j, ox, oy, c, s, max_range, best):
                continue
            t = _poly(planes, starts[j], starts[j + 1], ox, oy, bx, by)
            if t < 0.0:
                fall = True
                break
            if t < best:
                best, second, kind = t, best, POLY_FACE
            elif t < second:
                second = t
        if fall or (best < 1.0 and second - best <= _TIE):
            flags[k] = FALLBACK
            fallbacks += 1
            continue
        flags[k] = kind
        ranges[k] = best * max_range if best < 1.0 else max_range
    return fallbacks
