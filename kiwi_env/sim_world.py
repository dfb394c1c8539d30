"""The simulator's pymunk world: the arena walls, the obstacles, the chassis, and what a reset keeps of them."""

from __future__ import annotations

import math
from collections.abc import Sequence

import pymunk

from kiwi_env.layout import CircleObstacle, Obstacle
from kiwi_env.sim_types import SimConfig
from kiwi_model.spec import RobotSpec

__all__ = ["SimWorld"]

_cp = pymunk.cp  # pymunk's raw Chipmunk functions: a reset sets the chassis state without the property wrappers
_ROBOT, _WALL, _OBSTACLE = 1, 2, 3  # collision types
_ROBOT_CATEGORY = 0b10
_SCENERY = pymunk.ShapeFilter(categories=0b01)  # kiwi_env.flight queries this category


class SimWorld:
    """Mixin of :class:`kiwi_env.sim.Simulator`: builds and renews its pymunk space (the state is the simulator's)."""

    config: SimConfig
    chassis_radius: float
    _obstacles: tuple[Obstacle, ...]
    _spec: RobotSpec
    _space: pymunk.Space
    _body: pymunk.Body
    _chassis_shape: pymunk.Circle
    _scenery: tuple[SimConfig, tuple[Obstacle, ...]] | None  # what the static shapes were built from
    _obstacle_shapes: list[pymunk.Shape]
    _n: int
    _peak: tuple[float, ...]
    _contacts: int
    _hit: str | None
    _room: tuple[float, float, float] | None  # free flight's clearance (kiwi_env.flight)

    def _obstacle_shape(self, o: Obstacle) -> pymunk.Shape:
        static = self._space.static_body
        if isinstance(o, CircleObstacle):
            shape: pymunk.Shape = pymunk.Circle(static, o.radius, (o.x, o.y))
        else:
            c, s = math.cos(o.angle), math.sin(o.angle)
            hw, hh = o.width / 2, o.height / 2
            corners = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
            shape = pymunk.Poly(static, [(o.x + c * x - s * y, o.y + s * x + c * y) for x, y in corners])
        shape.collision_type = _OBSTACLE
        shape.friction = self.config.wall_friction
        shape.elasticity = 0.0
        shape.filter = _SCENERY
        return shape

    def _build_space(self) -> None:
        """A fresh pymunk Space: arena walls, obstacles and the chassis (nothing survives a reset)."""
        cfg = self.config
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = 0.001  # [m]; pymunk's default (0.1) is meant for pixels
        self._space = space
        self._room = None  # no clearance measured in this space yet (kiwi_env.flight)
        hw, hh = cfg.arena_size[0] / 2, cfg.arena_size[1] / 2
        t = 0.05  # wall half-thickness: the segment is moved out so its inner face is the arena edge
        corners = [(-hw - t, -hh - t), (hw + t, -hh - t), (hw + t, hh + t), (-hw - t, hh + t)]
        walls = []
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            seg = pymunk.Segment(space.static_body, a, b, t)
            seg.collision_type = _WALL
            seg.friction = cfg.wall_friction
            seg.elasticity = 0.0
            seg.filter = _SCENERY
            walls.append(seg)
        space.add(*walls)
        self._obstacle_shapes = [self._obstacle_shape(o) for o in self._obstacles]
        space.add(*self._obstacle_shapes)
        self._add_robot()
        space.on_collision(_ROBOT, _WALL, pre_solve=self._on_contact, data="wall")
        space.on_collision(_ROBOT, _OBSTACLE, pre_solve=self._on_contact, data="obstacle")
        self._scenery = (cfg, self._obstacles)

    def _add_robot(self) -> None:
        """A new chassis body and its circle in the space."""
        spec = self._spec
        body = pymunk.Body(spec.mass, spec.yaw_inertia)
        body.center_of_gravity = spec.cog
        chassis = pymunk.Circle(body, self.chassis_radius)
        chassis.collision_type = _ROBOT
        chassis.friction = self.config.wall_friction
        chassis.elasticity = 0.0
        chassis.filter = pymunk.ShapeFilter(categories=_ROBOT_CATEGORY)
        self._space.add(body, chassis)
        self._body, self._chassis_shape = body, chassis

    def _renew_world(self) -> None:
        """The world of a reset: the same robot put back as new where the walls and obstacles are those last built.

        Building the walls is most of a reset's cost, and building a robot most of
        the rest, while an episode of an unshielded robot under random actions lasts
        a few steps. So the static shapes stand as they were built, and the chassis
        body and shape are taken out of the space, given exactly the state a new
        body has, and put back (:meth:`_renew_robot`): the space then steps as a
        rebuilt one does (``tests/kiwi_env/test_sim_reset.py`` compares both, step
        for step). The obstacles changed by :meth:`set_obstacles` or a reset's own
        obstacles rebuild it all.
        """
        if self.__dict__.get("_scenery") != (self.config, self._obstacles):
            self._build_space()
            return
        self._renew_robot()

    def _renew_robot(self) -> None:
        """The chassis out of the space, reset to the state of a new body, and back in (raw Chipmunk calls).

        Removing the shape drops its cached contacts (no contact impulse is carried
        over); adding it again gives it a new id and a new leaf in the broad phase,
        as a new shape gets. In between the body gets what ``cpBodyNew`` and
        :meth:`_add_robot` give one: the solver's bias velocities cleared (an
        update of zero duration), no velocity, force or torque, the spec's mass,
        moment and centre of gravity, its origin at (0, 0) at angle 0. So the
        shape's bounding box as it enters the broad phase is a new shape's, and
        :meth:`_place` then sets the pose from the state a new body has.
        """
        space, body, shape = self._space._space, self._body._body, self._chassis_shape._shape
        spec = self._spec
        _cp.cpSpaceRemoveShape(space, shape)
        _cp.cpSpaceRemoveBody(space, body)
        _cp.cpBodyUpdatePosition(body, 0.0)  # zeroes the bias velocities a contact left
        _cp.cpBodySetVelocity(body, (0.0, 0.0))
        _cp.cpBodySetAngularVelocity(body, 0.0)
        _cp.cpBodySetForce(body, (0.0, 0.0))
        _cp.cpBodySetTorque(body, 0.0)
        _cp.cpBodySetMass(body, spec.mass)
        _cp.cpBodySetMoment(body, spec.yaw_inertia)
        _cp.cpBodySetCenterOfGravity(body, tuple(spec.cog))
        _cp.cpBodySetAngle(body, 0.0)
        _cp.cpBodySetPosition(body, (0.0, 0.0))  # the origin at (0, 0), so the shape's box is a new one's
        _cp.cpSpaceAddBody(space, body)
        _cp.cpSpaceAddShape(space, shape)

    def _place(self, pose: tuple[float, float, float], twist: tuple[float, float, float]) -> None:
        """The chassis' origin O at ``pose`` (x, y, θ) moving at ``twist`` (body frame), as reset sets them."""
        body = self._body._body
        _cp.cpBodySetPosition(body, pose[:2])
        _cp.cpBodySetAngle(body, pose[2])
        self._set_twist(twist)

    def _set_twist(self, q: Sequence[float]) -> None:
        """The chassis' velocity and yaw rate for the twist ``q`` of O (body frame)."""
        vx, vy, w = q
        cx, cy = self._spec.cog
        ux, uy = vx - w * cy, vy + w * cx  # v_CoG = v_O + ω ẑ × c, body axes
        body = self._body._body
        th = _cp.cpBodyGetAngle(body)
        c, s = math.cos(th), math.sin(th)
        _cp.cpBodySetVelocity(body, (c * ux - s * uy, s * ux + c * uy))
        _cp.cpBodySetAngularVelocity(body, w)

    def _on_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: str) -> None:
        self._contacts += 1  # the chassis state must be re-read: pymunk changed it
        if self._hit != "obstacle":
            self._hit = data
        if self.config.bumper_stop:
            # The substep loops re-read the envelope after a contact: zero torque, wheels coast.
            self._peak = (0.0,) * self._n
