"""Free flight: a period far from every wall and obstacle integrated without stepping pymunk.

Replaying a compiled period into pymunk (``SubstepKernels._replay``: set the
chassis velocity, step the space, ten times) was the largest single cost of an
env step once the substeps were compiled, and in open space pymunk does nothing
in it but integrate the pose: with no gravity, no damping, no force and no
contact, its step is ``p += (v + v_bias) dt`` and ``θ += (ω + ω_bias) dt``
with the bias velocities zero, then ``v ← v·1 + 0·dt``. :func:`flight_reference`
is those float operations in the same order; when the chassis circle provably
touches nothing over the period, the simulator applies them itself and sets
pymunk's body to the end state, which is then bit for bit the state stepping
the space would have left (``tests/kiwi_env/test_flight.py`` holds both to it,
and every trajectory the same with flight off).

When a period may fly (:meth:`FreeFlight._fly`), all of these hold, and
otherwise the period is replayed as before:

* the centre of gravity is the body origin (pymunk integrates the CoG; with it
  at the origin the pose it reports is that point, exactly);
* the previous period touched nothing (so pymunk holds no cached contact:
  one is dropped after three steps apart, and a period is ten);
* the disc the chassis sweeps stays clear of every static shape by
  :data:`MARGIN`: the clearance is a pymunk nearest-point query, kept with
  the point it was made at, so that ``clearance − |p − q|`` bounds it
  anywhere (the triangle inequality) and a new query is made only when that
  bound is too small;
* neither end coordinate is exactly zero (where setting the position could
  flip the sign of a zero that stepping would keep).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import pymunk

from kiwi_env.substep_state import SubstepState

__all__ = ["MARGIN", "REACH", "FreeFlight", "flight_reference"]

_cp = pymunk.cp
#: Room [m] kept between the swept chassis circle and the nearest static shape for a period to fly.
MARGIN = 1e-3
#: How far [m] a clearance query looks; farther shapes count as this far.
REACH = 2.0
_SCENERY_ONLY = pymunk.ShapeFilter(mask=0b01)  # the walls' and obstacles' category (sim_world._SCENERY)


def flight_reference(
    vel: Sequence[float], dt: float, x: float, y: float, a: float
) -> tuple[float, float, float, float, float, float, float]:
    """The pose pymunk's steps reach from (x, y, a) at the substeps' world velocities ``vel`` (v_x, v_y, ω)*.

    Returns the end position and angle, pymunk's velocity and yaw rate after the
    last step (its velocity update adds zero), and the farthest the position got
    from (x, y) [m].
    """
    x0, y0 = x, y
    reach2 = 0.0
    vx = vy = w = 0.0
    it = iter(vel)
    for vx, vy, w in zip(it, it, it, strict=True):
        x = x + (vx + 0.0) * dt  # cpBodyUpdatePosition: p + (v + v_bias) dt, v_bias = 0
        y = y + (vy + 0.0) * dt
        a = a + (w + 0.0) * dt
        dx, dy = x - x0, y - y0
        reach2 = max(reach2, dx * dx + dy * dy)
    return x, y, a, vx + 0.0, vy + 0.0, w + 0.0, math.sqrt(reach2)


class FreeFlight(SubstepState):
    """Mixin of :class:`kiwi_env.substeps.SubstepKernels`: the flight test and the clearance it keeps."""

    _room: tuple[float, float, float] | None  # (x, y) of the last clearance query and the clearance there [m]
    chassis_radius: float  # the simulator's (kiwi_env.sim_world)
    _chassis_shape: pymunk.Circle
    _can_fly: bool  # the CoG at the body origin and the compiled kernels in use
    _flights: int  # periods flown since the simulator was built (diagnostics and tests)
    _flight_kernel: Callable[..., tuple[float, ...]]  # kiwi_env.flight_numba.flight
    _flown: tuple[float, float, float, float, float, float] | None  # the end state of a flight, until read

    def _clearance(self, x: float, y: float) -> float:
        """Distance [m] from a chassis circle centred at (x, y) to the nearest wall or obstacle (≤ :data:`REACH`)."""
        info = self._space.point_query_nearest((x, y), REACH, _SCENERY_ONLY)
        return (REACH if info is None else info.distance) - self.chassis_radius

    def _fly(self, o_vel: int, nsub: int, a0: float) -> bool:
        """Fly the period the kernel just computed from angle ``a0``, if it touches nothing (module docstring).

        Returns whether it did.
        """
        body = self._body._body
        p = _cp.cpBodyGetPosition(body)
        x0, y0 = p.x, p.y
        x, y, a, vx, vy, w, reach = self._flight_kernel(self._kf, o_vel, nsub, self.config.sim_dt, x0, y0, a0)
        if x == 0.0 or y == 0.0:
            return False
        room = self._room
        if room is None or room[2] - math.hypot(x0 - room[0], y0 - room[1]) - reach <= MARGIN:
            if room is not None and room[0] == x0 and room[1] == y0:
                return False  # measured here already: too close
            room = self._room = (x0, y0, self._clearance(x0, y0))
            if room[2] - reach <= MARGIN:
                return False
        _cp.cpBodySetAngle(body, a)
        _cp.cpBodySetPosition(body, (x, y))
        _cp.cpBodySetVelocity(body, (vx, vy))
        _cp.cpBodySetAngularVelocity(body, w)
        _cp.cpSpaceReindexShape(self._space._space, self._chassis_shape._shape)  # its box where a step leaves it
        self._flights += 1
        self._flown = (x, y, a, vx, vy, w)  # what Simulator._chassis would read back from pymunk
        return True
