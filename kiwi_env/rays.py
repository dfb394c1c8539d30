"""Range readings from the chassis centre: pymunk's segment query (the specification) and its compiled twin.

:func:`query_ranges` asks pymunk (Chipmunk's ``cpSpaceSegmentQueryFirst``)
ray by ray, as the simulator always did. :class:`RayScene` holds the static
shapes a ray can hit as the arrays of :func:`kiwi_env.rays_numba.cast`, which
runs the same queries compiled in one call and returns the same floats
(see that module); a ray it flags is answered by :func:`query_ranges`. A space
holding a shape the kernel does not know (a dynamic shape the rays do not
filter out, a shape on a moved static body, a sensor, another shape type)
has no scene, and every ray goes to pymunk.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np
import pymunk

__all__ = ["CIRCLE", "FALLBACK", "MISS", "POLY_FACE", "SEGMENT_END", "SEGMENT_FACE", "RayScene", "query_ranges"]

_cp = pymunk.cp  # pymunk's raw Chipmunk functions (no Vec2d wrapper per call)

#: The compiled query's flag of a ray it leaves to pymunk (see :mod:`kiwi_env.rays_numba`).
FALLBACK = 1
#: Its flags of the rays it answered: what the ray hit first.
MISS, SEGMENT_FACE, SEGMENT_END, CIRCLE, POLY_FACE = 0, 2, 3, 4, 5


def query_ranges(
    space: pymunk.Space,
    query_filter: object,
    hit: object,
    origin: tuple[float, float],
    heading: float,
    angles: list[float],
    max_range: float,
) -> list[float]:
    """Ranges [m] along world angles ``heading + a`` from ``origin``, by pymunk's query (``max_range`` for no hit).

    ``query_filter`` is the rays' ``cpShapeFilter`` struct and ``hit`` a
    ``cpSegmentQueryInfo *`` the queries fill (one struct, reused: building a
    ``SegmentQueryInfo`` with two Vec2d per ray cost more than the query).
    """
    ox, oy = origin
    query, raw, null = _cp.cpSpaceSegmentQueryFirst, space._space, pymunk.ffi.NULL
    cos, sin = math.cos, math.sin
    ranges = []
    for a in angles:
        wa = heading + a
        end = (ox + max_range * cos(wa), oy + max_range * sin(wa))
        shape = query(raw, origin, end, 0.0, query_filter, hit)
        ranges.append(max_range if shape == null else hit.alpha * max_range)  # type: ignore[attr-defined]
    return ranges


class RayScene:
    """The static shapes of a space that rays can hit, as the compiled query's arrays.

    Args:
        segs: (k, 7) rows (a_x, a_y, b_x, b_y, n_x, n_y, radius) of the segments.
        circles: (k, 3) rows (c_x, c_y, radius).
        planes: (k, 4) rows (v0_x, v0_y, n_x, n_y) of every polygon face, as Chipmunk orders them.
        starts: polygon j owns ``planes[starts[j]:starts[j + 1]]``.
    """

    def __init__(self, segs: np.ndarray, circles: np.ndarray, planes: np.ndarray, starts: np.ndarray) -> None:
        self.segs = np.ascontiguousarray(segs, dtype=float).reshape(-1, 7)
        self.circles = np.ascontiguousarray(circles, dtype=float).reshape(-1, 3)
        self.planes = np.ascontiguousarray(planes, dtype=float).reshape(-1, 4)
        self.starts = np.ascontiguousarray(starts, dtype=np.int64)
        # Each polygon's bounding circle about its vertices' mean, a little wide (the kernel's skip test).
        bounds = []
        for j in range(len(self.starts) - 1):
            v = self.planes[self.starts[j] : self.starts[j + 1], :2]
            centre = v.mean(axis=0)
            bounds.append((*centre, float(np.max(np.hypot(*(v - centre).T))) * (1 + 1e-9)))
        self.bounds = np.array(bounds, dtype=float).reshape(-1, 3)
        #: The kernel's scene arguments, in its order.
        self.arrays = (self.segs, self.circles, self.planes, self.starts, self.bounds)
        self._flags = np.zeros(0, dtype=np.int8)

    @classmethod
    def of(cls, space: pymunk.Space, ray_filter: pymunk.ShapeFilter) -> RayScene | None:
        """The scene of ``space`` for rays with ``ray_filter``; None if they can hit a shape the kernel lacks."""
        segs: list[tuple[float, ...]] = []
        circles: list[tuple[float, float, float]] = []
        planes: list[tuple[float, float, float, float]] = []
        starts = [0]
        for shape in space.shapes:
            if ray_filter.rejects_collision(shape.filter):
                continue
            body = shape.body
            if shape.sensor or body is None or body.body_type != pymunk.Body.STATIC:
                return None
            if tuple(body.position) != (0.0, 0.0) or body.angle != 0.0:
                return None  # the shape's cached (world) geometry is then not its local one
            if isinstance(shape, pymunk.Segment):
                (ax, ay), (bx, by), (nx, ny) = shape.a, shape.b, shape.normal
                segs.append((ax, ay, bx, by, nx, ny, shape.radius))
            elif isinstance(shape, pymunk.Circle):
                (cx, cy) = shape.offset
                circles.append((cx, cy, shape.radius))
            elif isinstance(shape, pymunk.Poly) and shape.radius == 0.0:
                planes += _poly_planes([(float(v.x), float(v.y)) for v in shape.get_vertices()])
                starts.append(len(planes))
            else:
                return None
        return cls(np.array(segs), np.array(circles), np.array(planes), np.array(starts))

    def flags(self, n: int) -> np.ndarray:
        """The kernel's flag buffer for ``n`` rays (one kept per scene: its contents are the last cast's)."""
        if len(self._flags) != n:
            self._flags = np.zeros(n, dtype=np.int8)
        return self._flags

    def cast(
        self,
        kernels: ModuleType,
        origin: tuple[float, float],
        heading: float,
        angles: np.ndarray,
        max_range: float,
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """Ranges [m] along ``heading + angles`` (a 1-D float array), the kernel's flags, and how many rays fell back.

        ``kernels`` is :mod:`kiwi_env.rays_numba`. A ray flagged :data:`FALLBACK` has no range yet:
        the caller asks pymunk (:meth:`kiwi_env.sim.Simulator.ray_cast` does).
        """
        ranges, flags = np.empty(len(angles)), self.flags(len(angles))
        fallbacks = kernels.cast(origin[0], origin[1], heading, angles, max_range, *self.arrays, ranges, flags)
        return ranges, flags, fallbacks


def _poly_planes(verts: list[tuple[float, float]]) -> list[tuple[float, float, float, float]]:
    """Chipmunk's splitting planes of a polygon's hull vertices (``SetVerts``): v0 = vertex i, n = its edge's normal.

    n = cpvnormalize(cpvrperp(v_i − v_{i−1})), with cpvnormalize's v / (|v| + DBL_MIN), in its order.
    """
    out = []
    count = len(verts)
    for i in range(count):
        ax, ay = verts[(i - 1 + count) % count]
        bx, by = verts[i]
        dx, dy = bx - ax, by - ay
        rx, ry = dy, -dx  # cpvrperp
        s = 1.0 / (math.sqrt(rx * rx + ry * ry) + 2.2250738585072014e-308)
        out.append((bx, by, rx * s, ry * s))
    return out
