"""The pymunk simulator: the ground truth the shields are judged on (MODEL.md, "The simulator").

The chassis is a pymunk body (mass m, moment I_z about the CoG, CoG offset c)
in a walled arena with optional static obstacles. Each wheel has a speed
state ω_i driven by a PI speed controller whose torque is clipped to the motor
envelope, J_w ω̇_i = τ_i − r F_i. Traction along the drive direction d_i is
Coulomb friction resolved at velocity level every substep:

* the impulses P_i = F_i dt that make every rim speed r ω_i equal the ground
  speed of its contact point along d_i are solved jointly, through the
  chassis' inverse mass matrix and each wheel's effective inertia (the PI's
  proportional term is integrated implicitly, so it adds Kp dt to the wheel
  inertia). That matrix is constant in the body frame, so its inverse is
  precomputed, once per combination of wheel modes;
* a wheel whose impulse would exceed μ_s N_i dt (μ_k N_i dt if it was already
  sliding) slides with μ_k N_i dt against the slip and the rest are re-solved;
  a sliding wheel rolls again once kinetic friction would reverse its slip;
* a motor whose PI torque leaves the envelope is held at the envelope (its
  wheel then has its bare inertia J_w) and the rest are re-solved.

Across the roller axis each wheel rolls freely, with a small viscous force.
Normal loads come from MODEL.md's load-transfer equations with the chassis'
actual acceleration in that substep (the traction and roller forces over m);
any N_i < 0 is a tipover. Wheel odometry integrates the twist the wheel speeds
imply (as a robot's base driver would), so slip shows up as drift.

The hot loop works on plain floats and tuples (numpy on 3-element arrays costs
more than the physics); numpy arrays are built only for the :class:`StepReport`.
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymunk

from kiwi_env.layout import BoxObstacle, CircleObstacle, Obstacle
from kiwi_model import mechanics
from kiwi_model.config import ConfigError, build, require
from kiwi_model.spec import RobotSpec

__all__ = [
    "BoxObstacle",
    "CircleObstacle",
    "GripPatch",
    "SimConfig",
    "Simulator",
    "StepReport",
    "load_sim_config",
]

# pymunk's raw Chipmunk functions: the property wrappers build a Vec2d per call and
# cost ~1 µs each; the hot loop reads and writes the chassis state ~6 times a substep.
_cp = pymunk.cp
_ROBOT, _WALL, _OBSTACLE = 1, 2, 3  # collision types
_ROBOT_CATEGORY = 0b10
_SCENERY = pymunk.ShapeFilter(categories=0b01)
_RAYS = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ _ROBOT_CATEGORY)
_MAX_MODE_ITERS = 12


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings (SI units); validated on construction and by :func:`load_sim_config`.

    Attributes:
        control_dt: control period T [s] (50 Hz, like ``cmd_vel``).
        sim_dt: physics substep [s]; ``control_dt`` must be an integer multiple of it.
        arena_size: (width, height) of the walled rectangle centred on the world origin [m].
        chassis_radius: radius of the collision circle [m]; 0 derives it as the
            largest wheel distance + 0.03 m.
        roller_damping: viscous resistance across each wheel's roller axis [N s/m].
        model_matching: validation mode: μ_k = μ_s and no roller resistance, so the
            simulator has exactly the model's limits.
        speed_kp: proportional gain of the wheel speed controller [N m per rad/s].
        speed_ki: integral gain of the wheel speed controller [N m per rad]
            (torque per radian of accumulated speed error).
        wall_friction: Coulomb friction between the chassis bumper and walls or obstacles.
        bumper_stop: a chassis contact latches an emergency stop, as a real base's
            bumper switch does: every drive's torque is cut to zero until the next
            reset, so the wheels coast. Without it the drives keep pushing into the
            wall with up to μ_s N per wheel, and a tall robot can tip over backward
            from that alone (the pushing wheels' traction acts at floor level).
    """

    control_dt: float = 0.02
    sim_dt: float = 0.002
    arena_size: tuple[float, float] = (6.0, 6.0)
    chassis_radius: float = 0.0
    roller_damping: float = 0.5
    model_matching: bool = False
    speed_kp: float = 80.0
    speed_ki: float = 500.0
    wall_friction: float = 0.3
    bumper_stop: bool = True

    def __post_init__(self) -> None:
        require(self.control_dt > 0, "control_dt", f"must be > 0 s, got {self.control_dt}")
        require(
            0 < self.sim_dt <= self.control_dt,
            "sim_dt",
            f"must be in (0, control_dt = {self.control_dt}] s, got {self.sim_dt}",
        )
        ratio = self.control_dt / self.sim_dt
        require(
            abs(ratio - round(ratio)) < 1e-9 * ratio,
            "sim_dt",
            f"control_dt ({self.control_dt} s) must be an integer multiple of sim_dt, got {self.sim_dt} s "
            f"(ratio {ratio:.6g})",
        )
        w, h = self.arena_size
        require(w > 0 and h > 0, "arena_size", f"both sides must be > 0 m, got {self.arena_size}")
        require(self.chassis_radius >= 0, "chassis_radius", f"must be >= 0 m (0 = derived), got {self.chassis_radius}")
        require(self.roller_damping >= 0, "roller_damping", f"must be >= 0 N s/m, got {self.roller_damping}")
        require(self.speed_kp > 0, "speed_kp", f"must be > 0 N m s/rad, got {self.speed_kp}")
        require(self.speed_ki >= 0, "speed_ki", f"must be >= 0 N m/rad, got {self.speed_ki}")
        require(self.wall_friction >= 0, "wall_friction", f"must be >= 0, got {self.wall_friction}")

    @property
    def substeps(self) -> int:
        """Physics substeps per control period."""
        return round(self.control_dt / self.sim_dt)


def load_sim_config(data: dict[str, Any], source: str = "") -> SimConfig:
    """Build a :class:`SimConfig` from a YAML-style mapping, strictly (unknown keys refused).

    Raises:
        ConfigError: naming ``source`` and the field.
    """
    return build(SimConfig, data, source)


@dataclass(frozen=True)
class GripPatch:
    """A floor region where both friction coefficients are scaled (low-grip fault).

    Attributes:
        x, y: centre [m], world frame.
        radius: [m].
        mu_scale: factor on μ_s and μ_k inside the patch (>= 0).
    """

    x: float
    y: float
    radius: float
    mu_scale: float

    def __post_init__(self) -> None:
        require(self.radius > 0, "radius", f"must be > 0 m, got {self.radius}")
        require(self.mu_scale >= 0, "mu_scale", f"must be >= 0, got {self.mu_scale}")


@dataclass(slots=True)
class StepReport:
    """What happened over one control step (true state beside what the robot's sensors see).

    A plain slotted dataclass (a frozen one costs ~3 µs more to build, every step).

    Attributes:
        time: simulated time at the end of the step [s].
        pose: true (x, y, θ) of the body origin O, world frame [m, m, rad].
        twist: true (v_x, v_y, ω) of O in the body frame [m/s, m/s, rad/s].
        wheel_speeds: ω_i [rad/s], (n,).
        sliding: the wheel slid in any substep of this step, (n,) bool.
        saturated: the wheel's motor was held at its torque envelope in any substep, (n,) bool.
        loads: normal loads N_i in the last substep [N], (n,).
        forces: traction F_i along d_i in the last substep [N], (n,).
        torques: motor torques τ_i in the last substep [N m], (n,).
        min_load: smallest N_i over the step's substeps [N], (n,).
        tipped: some N_i < 0 in this step (the robot tips over).
        collided: the chassis touched a wall or an obstacle in this step.
        collided_with: ``"wall"``, ``"obstacle"`` (if both, ``"obstacle"``) or None.
        odom_pose: wheel-odometry pose (x, y, θ), integrated from wheel speeds.
        odom_twist: the twist the wheel speeds imply (what odometry reports).
        accel: measured body acceleration ξ = (twist_end − twist_start) / control_dt.
    """

    time: float
    pose: np.ndarray
    twist: np.ndarray
    wheel_speeds: np.ndarray
    sliding: np.ndarray
    saturated: np.ndarray
    loads: np.ndarray
    forces: np.ndarray
    torques: np.ndarray
    min_load: np.ndarray
    tipped: bool
    collided: bool
    collided_with: str | None
    odom_pose: np.ndarray
    odom_twist: np.ndarray
    accel: np.ndarray


def _as_patch(p: GripPatch | Sequence[float]) -> GripPatch:
    if isinstance(p, GripPatch):
        return p
    try:
        x, y, radius, scale = (float(v) for v in p)
    except (TypeError, ValueError):
        raise ConfigError("grip patch", "", f"expected (x, y, radius, mu_scale), got {p!r}") from None
    return GripPatch(x, y, radius, scale)


class Simulator:
    """A kiwi-drive (any n-omniwheel) base in a pymunk world.

    Args:
        spec: the robot (the simulator's truth; a fault can change it mid-episode).
        config: :class:`SimConfig`.
        obstacles: static :class:`CircleObstacle` and :class:`BoxObstacle` shapes.

    Robot faults (:meth:`set_payload`, :meth:`set_motor_scale`) last until the next
    :meth:`reset`; the world (obstacles, :meth:`set_grip_patches`) persists across resets.
    """

    _space: pymunk.Space
    _body: pymunk.Body
    _obstacle_shapes: list[pymunk.Shape]
    _spec: RobotSpec
    _n: int
    _peak: tuple[float, ...]
    _contacts: int
    _hit: str | None

    def __init__(
        self,
        spec: RobotSpec,
        config: SimConfig = SimConfig(),
        obstacles: Sequence[Obstacle] = (),
    ) -> None:
        if not isinstance(config, SimConfig):
            raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
        self.nominal_spec = spec
        self.config = config
        self._obstacles: tuple[Obstacle, ...] = self._check_obstacles(obstacles)
        self._patches: tuple[GripPatch, ...] = ()
        radius = config.chassis_radius or float(np.max(np.hypot(*spec.positions.T))) + 0.03
        self.chassis_radius = radius
        self.reset()

    # ------------------------------------------------------------ public state
    @property
    def spec(self) -> RobotSpec:
        """The robot as currently simulated (the nominal spec unless a payload fault changed it)."""
        return self._spec

    @property
    def pose(self) -> np.ndarray:
        """True (x, y, θ) of the body origin O in the world [m, m, rad]."""
        p = _cp.cpBodyGetPosition(self._body._body)
        return np.array([p.x, p.y, _cp.cpBodyGetAngle(self._body._body)])

    @property
    def twist(self) -> np.ndarray:
        """True (v_x, v_y, ω) of O in the body frame."""
        return np.array(self._twist_tuple())

    @property
    def wheel_speeds(self) -> np.ndarray:
        """Wheel speeds ω_i [rad/s] (what the encoders read)."""
        return np.array(self._w)

    @property
    def odom_pose(self) -> np.ndarray:
        """Wheel-odometry pose (x, y, θ)."""
        return np.array(self._odom)

    @property
    def time(self) -> float:
        """Simulated time since the last reset [s]."""
        return self._steps * self.config.control_dt

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """The static obstacles."""
        return self._obstacles

    # ------------------------------------------------------------ world setup
    @staticmethod
    def _check_obstacles(obstacles: Sequence[Obstacle]) -> tuple[Obstacle, ...]:
        obs = tuple(obstacles)
        for o in obs:
            if not isinstance(o, CircleObstacle | BoxObstacle):
                raise TypeError(f"obstacles must be CircleObstacle or BoxObstacle, got {type(o).__name__}")
        return obs

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Replace the static obstacles now (and for later resets)."""
        self._obstacles = self._check_obstacles(obstacles)
        space = self._space
        space.remove(*self._obstacle_shapes)
        self._obstacle_shapes = [self._obstacle_shape(o) for o in self._obstacles]
        space.add(*self._obstacle_shapes)

    def set_grip_patches(self, patches: Sequence[GripPatch | Sequence[float]]) -> None:
        """Low-grip regions: each (x, y, radius, mu_scale) scales μ_s and μ_k for wheels inside it.

        Where patches overlap, the smallest scale applies. Persists across resets.
        """
        self._patches = tuple(_as_patch(p) for p in patches)

    def set_payload(
        self,
        mass: float | None = None,
        cog_height: float | None = None,
        yaw_inertia: float | None = None,
        cog: tuple[float, float] | None = None,
    ) -> None:
        """Change the robot's mass properties now (a payload fault), keeping its motion.

        Raises:
            ConfigError: a value out of range (names the field).
        """
        changes = {
            k: v
            for k, v in (("mass", mass), ("cog_height", cog_height), ("yaw_inertia", yaw_inertia), ("cog", cog))
            if v is not None
        }
        q = self._twist_tuple()
        data = {f.name: getattr(self._spec, f.name) for f in dataclasses.fields(self._spec) if f.init}
        data.update(changes)
        self._spec = build(RobotSpec, data, "set_payload")
        body = self._body
        body.mass = self._spec.mass
        body.moment = self._spec.yaw_inertia
        body.center_of_gravity = self._spec.cog
        self._set_twist(q)
        self._prepare()
        self._payload_changed = True

    def set_motor_scale(self, wheel: int, scale: float) -> None:
        """Scale one motor's peak torque (current limit) by ``scale`` >= 0 (a weak-motor fault)."""
        if not 0 <= wheel < self._n:
            raise ValueError(f"wheel must be in 0..{self._n - 1}, got {wheel}")
        if not (math.isfinite(scale) and scale >= 0):
            raise ValueError(f"scale must be a finite number >= 0, got {scale}")
        peak = list(self._peak)
        peak[wheel] = self._spec.motor.peak_torque * scale
        self._peak = tuple(peak)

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
        cfg, spec = self.config, self._spec
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = 0.001  # [m]; pymunk's default (0.1) is meant for pixels
        self._space = space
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
        body = pymunk.Body(spec.mass, spec.yaw_inertia)
        body.center_of_gravity = spec.cog
        chassis = pymunk.Circle(body, self.chassis_radius)
        chassis.collision_type = _ROBOT
        chassis.friction = cfg.wall_friction
        chassis.elasticity = 0.0
        chassis.filter = pymunk.ShapeFilter(categories=_ROBOT_CATEGORY)
        space.add(body, chassis)
        self._body = body
        space.on_collision(_ROBOT, _WALL, pre_solve=self._on_contact, data="wall")
        space.on_collision(_ROBOT, _OBSTACLE, pre_solve=self._on_contact, data="obstacle")

    def _on_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: str) -> None:
        self._contacts += 1  # the chassis state must be re-read: pymunk changed it
        if self._hit != "obstacle":
            self._hit = data
        if self.config.bumper_stop:
            # The substep loops re-read the envelope after a contact: zero torque, wheels coast.
            self._peak = (0.0,) * self._n

    # ------------------------------------------------------------ precomputation
    def _prepare(self) -> None:
        """Everything the substep loop needs, as floats and tuples (after a reset or a payload fault)."""
        spec, cfg = self._spec, self.config
        n, r, dt = spec.n_wheels, spec.wheel_radius, cfg.sim_dt
        self._n = n
        A = spec.force_matrix  # columns (d_x, d_y, (p − c) × d): contact speed = A_iᵀ u
        rel = spec.positions - np.asarray(spec.cog)
        e = np.column_stack([-spec.directions[:, 1], spec.directions[:, 0]])  # roller axes ẑ × d
        self._A = tuple((float(A[0, i]), float(A[1, i]), float(A[2, i])) for i in range(n))
        self._B = tuple(
            (float(e[i, 0]), float(e[i, 1]), float(rel[i, 0] * e[i, 1] - rel[i, 1] * e[i, 0])) for i in range(n)
        )
        self._inv_m, self._inv_I = 1.0 / spec.mass, 1.0 / spec.yaw_inertia
        minv = np.diag([self._inv_m, self._inv_m, self._inv_I])
        self._W = A.T @ minv @ A  # contact-speed change per unit impulse (chassis part)
        self._Wrows = tuple(tuple(float(v) for v in row) for row in self._W)
        jw = spec.wheel_inertia
        self._jw = max(jw, 1e-9)  # J_w = 0 is allowed: keep a tiny inertia so the solve stays finite
        self._j_unsat = jw + cfg.speed_kp * dt  # implicit P: Kp dt joins the wheel's inertia
        self._solves: dict[tuple, tuple] = {}
        mp = mechanics.linear_maps(spec)
        self._Nc = tuple(float(v) for v in mp.load_const)
        # N = load_const + load_a0 · a, with a the CoG's inertial acceleration in body axes.
        self._L = tuple((float(mp.load_a0[i, 0]), float(mp.load_a0[i, 1])) for i in range(n))
        mu_s = spec.ground.mu_static
        self._mu_s = mu_s
        self._mu_k = mu_s if cfg.model_matching else spec.ground.mu_kinetic
        self._damp = 0.0 if cfg.model_matching else cfg.roller_damping
        jp = spec.jacobian_pinv * r
        self._odo = tuple(tuple(float(v) for v in row) for row in jp)
        self._cog = (float(spec.cog[0]), float(spec.cog[1]))
        self._pos = tuple((float(x), float(y)) for x, y in spec.positions)
        self._r = r
        self._unrolled = n == 3
        self._Ax = tuple(a[0] for a in self._A)
        self._Ay = tuple(a[1] for a in self._A)
        self._Ak = tuple(a[2] for a in self._A)
        B = np.array(self._B)
        damp = self._damp * dt
        # Generalised roller impulse on the chassis (x, y, yaw) per unit CoG velocity: −c dt B Bᵀ.
        self._G = tuple(tuple(float(v) for v in row) for row in -damp * B.T @ B) if damp else None
        self._inv_roll = self._solver(((0,) * n, (self._mu_k,) * n))
        self._mus_nominal = ((self._mu_k,) * n, (self._mu_s,) * n)
        self._line = (spec.motor.stall_torque, 1.0 / spec.motor.no_load_speed)
        kp = cfg.speed_kp
        self._resolve_consts = (n, dt, r, kp, cfg.speed_ki * dt, self._jw, self._j_unsat, self._inv_m / dt)

    # ------------------------------------------------------------ reset / step
    def reset(self, pose: Sequence[float] = (0.0, 0.0, 0.0), twist: Sequence[float] = (0.0, 0.0, 0.0)) -> StepReport:
        """Rebuild the world from scratch with the robot at ``pose`` moving at ``twist``.

        The wheels spin to match the twist, and the speed controllers start holding
        it (their integrators preloaded with the model's steady torques), so a
        cruise starts in steady state. Robot faults are cleared.

        Args:
            pose: (x, y, θ) of the body origin in the world [m, m, rad].
            twist: (v_x, v_y, ω) of the body origin in the body frame.
        """
        pose_t = tuple(float(v) for v in pose)
        q = tuple(float(v) for v in twist)
        if len(pose_t) != 3 or len(q) != 3 or not all(map(math.isfinite, pose_t + q)):
            raise ValueError(f"pose and twist must be 3 finite numbers each, got {pose!r} and {twist!r}")
        if self.__dict__.get("_spec") is not self.nominal_spec or self.__dict__.get("_payload_changed", True):
            self._spec = self.nominal_spec
            self._prepare()
            self._payload_changed = False
        self._peak = (self._spec.motor.peak_torque,) * self._n
        self._build_space()
        body = self._body
        body.position = pose_t[:2]
        body.angle = pose_t[2]
        self._set_twist(q)
        qa = np.array(q)
        w = mechanics.wheel_speeds(self._spec, qa)
        self._w = [float(v) for v in w]
        self._set_prev = tuple(self._w)
        torque0 = mechanics.wheel_torques(self._spec, qa, np.zeros(3))
        lo, hi = mechanics.torque_bounds(self._spec, w)
        self._integ = [float(v) for v in np.clip(torque0, lo, hi)]
        self._sat_side = [0] * self._n
        self._dw_prev = 0.0
        self._contacts = 0
        self._codes = [0] * self._n
        self._was_sliding = [False] * self._n
        self._odom = list(pose_t)
        self._steps = 0
        self._q_last = self._twist_tuple()
        self._hit = None
        loads = mechanics.wheel_loads(self._spec, qa, np.zeros(3))
        return StepReport(
            time=0.0,
            pose=self.pose,
            twist=np.array(self._twist_tuple()),
            wheel_speeds=w,
            sliding=np.zeros(self._n, dtype=bool),
            saturated=np.zeros(self._n, dtype=bool),
            loads=loads,
            forces=mechanics.wheel_forces(self._spec, qa, np.zeros(3)),
            torques=np.array(self._integ),
            min_load=loads.copy(),
            tipped=bool(np.any(loads < 0)),
            collided=False,
            collided_with=None,
            odom_pose=np.array(self._odom),
            odom_twist=np.array(self._odom_twist()),
            accel=np.zeros(3),
        )

    def _twist_tuple(self) -> tuple[float, float, float]:
        b = self._body._body
        v = _cp.cpBodyGetVelocity(b)
        w = _cp.cpBodyGetAngularVelocity(b)
        th = _cp.cpBodyGetAngle(b)
        c, s = math.cos(th), math.sin(th)
        cx, cy = self._cog
        # v_O = v_CoG − ω ẑ × c, in body axes.
        return (c * v.x + s * v.y + w * cy, -s * v.x + c * v.y - w * cx, w)

    def _set_twist(self, q: Sequence[float]) -> None:
        vx, vy, w = q
        cx, cy = self._spec.cog
        ux, uy = vx - w * cy, vy + w * cx  # v_CoG = v_O + ω ẑ × c, body axes
        th = self._body.angle
        c, s = math.cos(th), math.sin(th)
        self._body.velocity = (c * ux - s * uy, s * ux + c * uy)
        self._body.angular_velocity = w

    def step(self, wheel_setpoints: np.ndarray) -> StepReport:
        """Advance one control period with new wheel-speed setpoints [rad/s].

        Each drive ramps its setpoint linearly from the previous one across the
        period (setpoint interpolation) and clips it to ±Ω_max.

        Raises:
            ValueError: wrong shape or a non-finite setpoint.
        """
        n = self._n
        arr = wheel_setpoints if isinstance(wheel_setpoints, np.ndarray) else np.asarray(wheel_setpoints, dtype=float)
        sp = arr.tolist()
        if arr.shape != (n,) or not all(isinstance(v, float | int) for v in sp):
            raise ValueError(f"wheel_setpoints must have shape ({n},), got {np.shape(wheel_setpoints)}")
        if not all(map(math.isfinite, sp)):
            raise ValueError(f"wheel_setpoints must be finite, got {wheel_setpoints}")
        lim = self._spec.motor.max_speed
        target = tuple(lim if v > lim else (-lim if v < -lim else float(v)) for v in sp)
        q0 = self._q_last
        self._hit = None
        sliding, saturated, loads, forces, torques, min_load, tipped = (
            self._simulate3(target) if self._unrolled else self._simulate(target)
        )
        self._set_prev = target
        self._steps += 1
        q1 = self._q_last = self._twist_tuple()
        inv_t = 1.0 / self.config.control_dt
        b = self._body._body
        p = _cp.cpBodyGetPosition(b)
        # One float array for the report, sliced into views (a dozen np.array calls cost more than the physics).
        accel = ((q1[0] - q0[0]) * inv_t, (q1[1] - q0[1]) * inv_t, (q1[2] - q0[2]) * inv_t)
        head = (p.x, p.y, _cp.cpBodyGetAngle(b), *q1)
        flat = np.array(
            [*head, *self._w, *loads, *forces, *torques, *min_load, *self._odom, *self._odom_twist(), *accel]
        )
        flags = np.array([sliding, saturated])
        k = 6
        views = []
        for size in (n, n, n, n, n, 3, 3, 3):
            views.append(flat[k : k + size])
            k += size
        return StepReport(
            time=self._steps * self.config.control_dt,
            pose=flat[0:3],
            twist=flat[3:6],
            wheel_speeds=views[0],
            sliding=flags[0],
            saturated=flags[1],
            loads=views[1],
            forces=views[2],
            torques=views[3],
            min_load=views[4],
            tipped=tipped,
            collided=self._hit is not None,
            collided_with=self._hit,
            odom_pose=views[5],
            odom_twist=views[6],
            accel=views[7],
        )

    def _odom_twist(self) -> list[float]:
        w = self._w
        return [sum(map(operator.mul, row, w)) for row in self._odo]

    def _grip(self) -> list[float]:
        """Friction scale per wheel from the grip patches under its contact point."""
        b = self._body._body
        p = _cp.cpBodyGetPosition(b)
        th = _cp.cpBodyGetAngle(b)
        ct, st = math.cos(th), math.sin(th)
        scales = []
        for px, py in self._pos:
            x, y = p.x + ct * px - st * py, p.y + st * px + ct * py
            s = 1.0
            for patch in self._patches:
                if (x - patch.x) ** 2 + (y - patch.y) ** 2 <= patch.radius**2:
                    s = min(s, patch.mu_scale)
            scales.append(s)
        return scales

    def _solver(self, key: tuple) -> tuple[tuple[float, ...], ...]:
        """Inverse of the substep's impulse system for one combination of wheel modes.

        ``key`` = (codes, mus): per wheel 0 = rolling, 1 = rolling with its motor at
        the envelope, 2 / 3 = sliding forward / backward (P = ±μ N dt, N itself
        depending on every P through the chassis' acceleration), 4 = unloaded (P = 0).
        Rolling rows: (W + diag(r²/J_eff)) P = b; the matrix is constant in the body
        frame, so each combination is inverted once and cached.
        """
        hit = self._solves.get(key)
        if hit is not None:
            return hit
        codes, mus = key
        n, r2, m = self._n, self._r**2, self._spec.mass
        A = np.array(self._A)  # (n, 3)
        L = np.array(self._L)  # (n, 2)
        M = np.zeros((n, n))
        for i, code in enumerate(codes):
            if code <= 1:
                M[i] = self._W[i]
                M[i, i] += r2 / (self._j_unsat if code == 0 else self._jw)
            elif code <= 3:
                sign = 1.0 if code == 2 else -1.0
                M[i] = -sign * mus[i] * (L[i] @ A[:, :2].T) / m
                M[i, i] += 1.0
            else:
                M[i, i] = 1.0
        inv = np.linalg.inv(M)
        entry = tuple(tuple(float(v) for v in row) for row in inv)
        self._solves[key] = entry
        return entry

    def _simulate(self, target: tuple[float, ...]) -> tuple:
        """The substep loop (see the module docstring); returns per-step wheel data.

        The common substep (every wheel was rolling and no motor saturated) takes a
        fast path: one solve with the all-rolling inverse, then a check that no
        wheel needs more than μ_s N dt and every PI torque lies in the envelope.
        Anything else goes to :meth:`_resolve`, which settles the wheel modes.
        """
        cfg = self.config
        n, nsub, dt = self._n, cfg.substeps, cfg.sim_dt
        body = self._body._body
        space = self._space._space
        getv, getw, geta = _cp.cpBodyGetVelocity, _cp.cpBodyGetAngularVelocity, _cp.cpBodyGetAngle
        setv, setw, cpstep = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity, _cp.cpSpaceStep
        cos, sin, mul = math.cos, math.sin, operator.mul
        A, Ax, Ay, Ak, Nc, L = self._A, self._Ax, self._Ay, self._Ak, self._Nc, self._L
        inv_m, inv_I, r = self._inv_m, self._inv_I, self._r
        inv_ju, r_ju = 1.0 / self._j_unsat, r / self._j_unsat
        kp, kidt = cfg.speed_kp, cfg.speed_ki * dt
        G = self._G
        mus_dt = self._mu_s * dt
        mot = self._spec.motor
        tau_s, inv_w0 = mot.stall_torque, 1.0 / mot.no_load_speed
        peak = self._peak
        r0, r1, r2 = self._odo
        inv_mdt = inv_m / dt
        inv_roll = self._inv_roll
        jw = self._jw
        w, integ, sat_side, was = self._w, self._integ, self._sat_side, self._was_sliding
        s0 = self._set_prev
        ds = [t - a for t, a in zip(target, s0, strict=True)]
        sliding = [False] * n
        saturated = [False] * n
        min_load = [math.inf] * n
        tipped = False
        odom = self._odom
        patches = bool(self._patches)
        dw_prev = self._dw_prev
        # The chassis state is read once; pymunk only changes it when it resolves a contact.
        v = getv(body)
        vxw, vyw = v.x, v.y
        wz = getw(body)
        th = geta(body)
        contacts = self._contacts
        P = N = tau = [0.0] * n
        for k in range(nsub):
            if self._contacts != contacts:
                contacts = self._contacts
                v = getv(body)
                vxw, vyw = v.x, v.y
                wz = getw(body)
                th = geta(body)
                peak = self._peak  # a bumper stop cuts the drives
            # Body axes at the END of the substep (pymunk turns the body by ω_new dt after we
            # set the velocity): rolling then holds in the frame the next substep sees, and the
            # centripetal ω × v force is a traction impulse like any other.
            th_end = th + (wz + dw_prev) * dt
            ct, st = cos(th_end), sin(th_end)
            ux = ct * vxw + st * vyw
            uy = -st * vxw + ct * vyw
            if G is not None:
                # Roller axis: free rolling with a small viscous force (explicit; c dt / m is ~1e-4).
                g0, g1, g2 = G
                gx = g0[0] * ux + g0[1] * uy + g0[2] * wz
                gy = g1[0] * ux + g1[1] * uy + g1[2] * wz
                gz = g2[0] * ux + g2[1] * uy + g2[2] * wz
                ux += gx * inv_m
                uy += gy * inv_m
                wz += gz * inv_I
            else:
                gx = gy = 0.0
            frac = (k + 1) / nsub
            sets = [a + d * frac for a, d in zip(s0, ds, strict=True)]
            s = [ax * ux + ay * uy + ak * wz for ax, ay, ak in A]
            fast = not (patches or any(was) or any(sat_side))
            if fast:
                wfree = [(jw * wi + dt * (kp * si + ii)) * inv_ju for wi, si, ii in zip(w, sets, integ, strict=True)]
                rhs = [r * f - c for f, c in zip(wfree, s, strict=True)]
                P = [sum(map(mul, row, rhs)) for row in inv_roll]
                # Loads from the chassis' actual acceleration under these impulses.
                ax_ = (gx + sum(map(mul, Ax, P))) * inv_mdt
                ay_ = (gy + sum(map(mul, Ay, P))) * inv_mdt
                N = [c + lx * ax_ + ly * ay_ for c, (lx, ly) in zip(Nc, L, strict=True)]
                for p, ni in zip(P, N, strict=True):
                    if abs(p) > mus_dt * ni:
                        fast = False
                        break
            if fast:
                wn = [f - r_ju * p for f, p in zip(wfree, P, strict=True)]
                err = [a - b for a, b in zip(sets, wn, strict=True)]
                tau = [kp * e + ii for e, ii in zip(err, integ, strict=True)]
                for t, wi, pk in zip(tau, w, peak, strict=True):
                    # Outside the envelope (mechanics.torque_bounds): the current limit on either
                    # side, the torque–speed line only when motoring.
                    if t > pk or t < -pk or ((t > 0) == (wi >= 0) and abs(t) > tau_s * (1.0 - abs(wi) * inv_w0)):
                        fast = False
                        break
            if fast:
                for i, (e, pk) in enumerate(zip(err, peak, strict=True)):
                    ii = integ[i] + kidt * e
                    integ[i] = pk if ii > pk else (-pk if ii < -pk else ii)
                w[:] = wn
            else:
                P, N, tau, tip = self._resolve(sets, s, gx, gy, sliding, saturated)
                tipped = tipped or tip
            min_load = list(map(min, min_load, N))
            fx = sum(map(mul, Ax, P))
            fy = sum(map(mul, Ay, P))
            dw_prev = sum(map(mul, Ak, P)) * inv_I
            ux += fx * inv_m
            uy += fy * inv_m
            wz += dw_prev
            vxw = ct * ux - st * uy
            vyw = st * ux + ct * uy
            setv(body, (vxw, vyw))
            setw(body, wz)
            th += wz * dt  # what pymunk's integrator does (re-read after a contact and every step)
            # Wheel odometry (midpoint heading), as the base driver integrates encoder speeds.
            ovx = sum(map(mul, r0, w))
            ovy = sum(map(mul, r1, w))
            ow = sum(map(mul, r2, w))
            hm = odom[2] + 0.5 * ow * dt
            ch, sh = cos(hm), sin(hm)
            odom[0] += (ch * ovx - sh * ovy) * dt
            odom[1] += (sh * ovx + ch * ovy) * dt
            odom[2] += ow * dt
            cpstep(space, dt)
        self._dw_prev = dw_prev
        forces = [p / dt for p in P]
        return sliding, saturated, N, forces, tau, min_load, tipped

    def _simulate3(self, target: tuple[float, ...]) -> tuple:
        """:meth:`_simulate` unrolled for three wheels (the kiwi drive): same physics, same order.

        Python spends ~1 µs on a 3-element comprehension and ~0.1 µs on the same
        sum written out, so the fast path keeps every per-wheel quantity in a local.
        """
        cfg = self.config
        nsub, dt = cfg.substeps, cfg.sim_dt
        body = self._body._body
        space = self._space._space
        getv, getw, geta = _cp.cpBodyGetVelocity, _cp.cpBodyGetAngularVelocity, _cp.cpBodyGetAngle
        setv, setw, cpstep = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity, _cp.cpSpaceStep
        cos, sin = math.cos, math.sin
        (a0x, a0y, a0k), (a1x, a1y, a1k), (a2x, a2y, a2k) = self._A
        n0, n1, n2 = self._Nc
        (l0x, l0y), (l1x, l1y), (l2x, l2y) = self._L
        (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = self._inv_roll
        (o00, o01, o02), (o10, o11, o12), (o20, o21, o22) = self._odo
        p0, p1, p2 = self._peak
        inv_m, inv_I, r = self._inv_m, self._inv_I, self._r
        inv_ju, r_ju = 1.0 / self._j_unsat, r / self._j_unsat
        jw = self._jw
        kp, kidt = cfg.speed_kp, cfg.speed_ki * dt
        G = self._G
        mus_dt = self._mu_s * dt
        mot = self._spec.motor
        tau_s, inv_w0 = mot.stall_torque, 1.0 / mot.no_load_speed
        inv_mdt = inv_m / dt
        w, integ, sat_side, was = self._w, self._integ, self._sat_side, self._was_sliding
        w0, w1, w2 = w
        i0, i1, i2 = integ
        q0, q1, q2 = self._set_prev
        d0, d1, d2 = target[0] - q0, target[1] - q1, target[2] - q2
        sliding = [False] * 3
        saturated = [False] * 3
        mn0 = mn1 = mn2 = math.inf
        tipped = False
        odom = self._odom
        ox, oy, oth = odom
        patches = bool(self._patches)
        slow = patches or any(was) or any(sat_side)
        dw_prev = self._dw_prev
        # The chassis state is read once; pymunk only changes it when it resolves a contact.
        v = getv(body)
        vxw, vyw = v.x, v.y
        wz = getw(body)
        th = geta(body)
        contacts = self._contacts
        P0 = P1 = P2 = N0 = N1 = N2 = T0 = T1 = T2 = 0.0
        half_dt = 0.5 * dt
        for k in range(nsub):
            if self._contacts != contacts:
                contacts = self._contacts
                v = getv(body)
                vxw, vyw = v.x, v.y
                wz = getw(body)
                th = geta(body)
                p0, p1, p2 = self._peak  # a bumper stop cuts the drives
            th_end = th + (wz + dw_prev) * dt  # see _simulate
            ct, st = cos(th_end), sin(th_end)
            ux = ct * vxw + st * vyw
            uy = -st * vxw + ct * vyw
            if G is not None:
                g0, g1, g2 = G
                gx = g0[0] * ux + g0[1] * uy + g0[2] * wz
                gy = g1[0] * ux + g1[1] * uy + g1[2] * wz
                gz = g2[0] * ux + g2[1] * uy + g2[2] * wz
                ux += gx * inv_m
                uy += gy * inv_m
                wz += gz * inv_I
            else:
                gx = gy = 0.0
            frac = (k + 1) / nsub
            e0, e1, e2 = q0 + d0 * frac, q1 + d1 * frac, q2 + d2 * frac  # the ramped setpoints
            s0 = a0x * ux + a0y * uy + a0k * wz
            s1 = a1x * ux + a1y * uy + a1k * wz
            s2 = a2x * ux + a2y * uy + a2k * wz
            fast = not slow
            if fast:
                f0 = (jw * w0 + dt * (kp * e0 + i0)) * inv_ju
                f1 = (jw * w1 + dt * (kp * e1 + i1)) * inv_ju
                f2 = (jw * w2 + dt * (kp * e2 + i2)) * inv_ju
                b0, b1, b2 = r * f0 - s0, r * f1 - s1, r * f2 - s2
                P0 = m00 * b0 + m01 * b1 + m02 * b2
                P1 = m10 * b0 + m11 * b1 + m12 * b2
                P2 = m20 * b0 + m21 * b1 + m22 * b2
                ax = (gx + a0x * P0 + a1x * P1 + a2x * P2) * inv_mdt
                ay = (gy + a0y * P0 + a1y * P1 + a2y * P2) * inv_mdt
                N0 = n0 + l0x * ax + l0y * ay
                N1 = n1 + l1x * ax + l1y * ay
                N2 = n2 + l2x * ax + l2y * ay
                fast = abs(P0) <= mus_dt * N0 and abs(P1) <= mus_dt * N1 and abs(P2) <= mus_dt * N2
                if fast:
                    wn0, wn1, wn2 = f0 - r_ju * P0, f1 - r_ju * P1, f2 - r_ju * P2
                    T0 = kp * (e0 - wn0) + i0
                    T1 = kp * (e1 - wn1) + i1
                    T2 = kp * (e2 - wn2) + i2
                    # Inside the envelope: the current limit either way, the torque–speed line when motoring.
                    fast = (
                        -p0 <= T0 <= p0
                        and -p1 <= T1 <= p1
                        and -p2 <= T2 <= p2
                        and ((T0 > 0) != (w0 >= 0) or abs(T0) <= tau_s * (1.0 - abs(w0) * inv_w0))
                        and ((T1 > 0) != (w1 >= 0) or abs(T1) <= tau_s * (1.0 - abs(w1) * inv_w0))
                        and ((T2 > 0) != (w2 >= 0) or abs(T2) <= tau_s * (1.0 - abs(w2) * inv_w0))
                    )
                    if fast:
                        i0 += kidt * (e0 - wn0)
                        i1 += kidt * (e1 - wn1)
                        i2 += kidt * (e2 - wn2)
                        i0 = p0 if i0 > p0 else (-p0 if i0 < -p0 else i0)
                        i1 = p1 if i1 > p1 else (-p1 if i1 < -p1 else i1)
                        i2 = p2 if i2 > p2 else (-p2 if i2 < -p2 else i2)
                        w0, w1, w2 = wn0, wn1, wn2
            if not fast:
                w[0], w[1], w[2] = w0, w1, w2
                integ[0], integ[1], integ[2] = i0, i1, i2
                P, N, tau, tip = self._resolve([e0, e1, e2], [s0, s1, s2], gx, gy, sliding, saturated)
                P0, P1, P2 = P
                N0, N1, N2 = N
                T0, T1, T2 = tau
                w0, w1, w2 = w
                i0, i1, i2 = integ
                tipped = tipped or tip
                slow = patches or any(was) or any(sat_side)
            if mn0 > N0:
                mn0 = N0
            if mn1 > N1:
                mn1 = N1
            if mn2 > N2:
                mn2 = N2
            dw_prev = (a0k * P0 + a1k * P1 + a2k * P2) * inv_I
            ux += (a0x * P0 + a1x * P1 + a2x * P2) * inv_m
            uy += (a0y * P0 + a1y * P1 + a2y * P2) * inv_m
            wz += dw_prev
            vxw = ct * ux - st * uy
            vyw = st * ux + ct * uy
            setv(body, (vxw, vyw))
            setw(body, wz)
            th += wz * dt
            # Wheel odometry (midpoint heading).
            ovx = o00 * w0 + o01 * w1 + o02 * w2
            ovy = o10 * w0 + o11 * w1 + o12 * w2
            ow = o20 * w0 + o21 * w1 + o22 * w2
            hm = oth + ow * half_dt
            ch, sh = cos(hm), sin(hm)
            ox += (ch * ovx - sh * ovy) * dt
            oy += (sh * ovx + ch * ovy) * dt
            oth += ow * dt
            cpstep(space, dt)
        w[0], w[1], w[2] = w0, w1, w2
        integ[0], integ[1], integ[2] = i0, i1, i2
        odom[0], odom[1], odom[2] = ox, oy, oth
        self._dw_prev = dw_prev
        inv_dt = 1.0 / dt
        return (
            sliding,
            saturated,
            [N0, N1, N2],
            [P0 * inv_dt, P1 * inv_dt, P2 * inv_dt],
            [T0, T1, T2],
            [mn0, mn1, mn2],
            tipped,
        )

    def _resolve(
        self,
        sets: list[float],
        s: list[float],
        gx: float,
        gy: float,
        sliding: list[bool],
        saturated: list[bool],
    ) -> tuple[list[float], list[float], list[float], bool]:
        """One substep's wheel modes, settled by active-set iteration; updates the wheel state.

        Starting from the last substep's modes: solve, compute the loads, slide the
        most overloaded rolling wheel (against its slip, with μ_k N dt), let a
        sliding wheel roll again when kinetic friction would reverse its slip
        within the substep, lift a wheel whose load is negative, move motors onto
        or off the envelope, and repeat until nothing changes (at most
        ``_MAX_MODE_ITERS`` solves). Returns (P, N, τ, tipped).
        """
        n, dt, r, kp, kidt, jw, j_unsat, inv_mdt = self._resolve_consts
        rng = range(n)
        A, Nc, L, inv_m, peak = self._A, self._Nc, self._L, self._inv_m, self._peak
        w, integ, sat_side, was = self._w, self._integ, self._sat_side, self._was_sliding
        if self._patches:
            grip = self._grip()
            mus_k = tuple(self._mu_k * g for g in grip)
            mus_s = tuple(self._mu_s * g for g in grip)
        else:
            mus_k, mus_s = self._mus_nominal
        tau_s, inv_w0 = self._line
        lo, hi = [0.0] * n, [0.0] * n
        for i in rng:
            # Motor envelope at the substep's start speed (mechanics.torque_bounds, per wheel).
            wi, pk = w[i], peak[i]
            line = tau_s * (1.0 - abs(wi) * inv_w0)
            if line > pk:
                line = pk
            if wi >= 0:
                hi[i], lo[i] = line, -pk
            else:
                hi[i], lo[i] = pk, -line
        # Warm start: the last substep's modes (a sliding wheel keeps sliding unless its slip reverses).
        side = list(sat_side)
        code = [c if c >= 2 else (0 if sd == 0 else 1) for c, sd in zip(self._codes, side, strict=True)]
        Wr = self._Wrows
        P, N = [0.0] * n, [0.0] * n
        wfree, jeff, rhs = [0.0] * n, [0.0] * n, [0.0] * n
        for _ in range(_MAX_MODE_ITERS):
            for i in rng:
                c, sd = code[i], side[i]
                if sd == 0:
                    wfree[i] = (jw * w[i] + dt * (kp * sets[i] + integ[i])) / j_unsat
                    jeff[i] = j_unsat
                else:
                    wfree[i] = w[i] + (hi[i] if sd > 0 else lo[i]) * dt / jw
                    jeff[i] = jw
                if c <= 1:
                    rhs[i] = r * wfree[i] - s[i]
                elif c <= 3:
                    mu = mus_k[i] if c == 2 else -mus_k[i]
                    rhs[i] = mu * (dt * Nc[i] + (L[i][0] * gx + L[i][1] * gy) * inv_m)
                else:
                    rhs[i] = 0.0
            key = (tuple(code), mus_k)
            inv = self._solves.get(key) or self._solver(key)
            fx, fy = gx, gy
            for i in rng:
                P[i] = sum(map(operator.mul, inv[i], rhs))
                fx += A[i][0] * P[i]
                fy += A[i][1] * P[i]
            ax, ay = fx * inv_mdt, fy * inv_mdt
            changed = False
            worst, worst_i = 1.0, -1
            for i in rng:
                Ni = Nc[i] + L[i][0] * ax + L[i][1] * ay
                N[i] = Ni
                c = code[i]
                if c <= 1:
                    # Still sliding from the last substep: kinetic friction must stop it.
                    cap = (mus_k[i] if was[i] else mus_s[i]) * Ni * dt
                    if abs(P[i]) > cap:
                        ratio = abs(P[i]) / cap if cap > 0.0 else math.inf
                        if ratio > worst or worst_i < 0:
                            worst, worst_i = ratio, i
                elif c <= 3:
                    if Ni < 0.0:
                        code[i] = 4  # the wheel lifts: no traction
                        changed = True
                    else:
                        # Kinetic friction would stop the slip within this substep: try rolling.
                        slip = r * (wfree[i] - r * P[i] / jeff[i]) - s[i] - sum(map(operator.mul, Wr[i], P))
                        if (slip < 0.0) if c == 2 else (slip > 0.0):
                            code[i] = 0 if side[i] == 0 else 1
                            changed = True
                elif Ni > 0.0:
                    code[i] = 0 if side[i] == 0 else 1  # back on the ground
                    changed = True
                # The motor: the torque the PI asks for at the new wheel speed.
                want = kp * (sets[i] - (wfree[i] - r * P[i] / jeff[i])) + integ[i]
                sd = side[i]
                if sd == 0:
                    if want > hi[i] or want < lo[i]:
                        side[i] = 1 if want > hi[i] else -1
                        changed = True
                elif (want <= hi[i]) if sd > 0 else (want >= lo[i]):
                    side[i] = 0
                    changed = True
                if code[i] <= 1:
                    code[i] = 0 if side[i] == 0 else 1
            if worst_i >= 0:
                # Slide the most overloaded wheel, against the slip (the others may then hold).
                code[worst_i] = 4 if N[worst_i] <= 0.0 else (2 if P[worst_i] > 0 else 3)
                changed = True
            if not changed:
                break
        tau = [0.0] * n
        tipped = False
        for i in rng:
            wn = wfree[i] - r * P[i] / jeff[i]
            sd = side[i]
            if sd == 0:
                e = sets[i] - wn
                tau[i] = kp * e + integ[i]
                ii = integ[i] + kidt * e
                pk = peak[i]
                integ[i] = pk if ii > pk else (-pk if ii < -pk else ii)
            else:
                tau[i] = hi[i] if sd > 0 else lo[i]  # conditional integration: a saturated drive does not wind up
                saturated[i] = True
            w[i] = wn
            sat_side[i] = sd
            self._codes[i] = code[i]
            was[i] = code[i] >= 2
            if was[i]:
                sliding[i] = True
            if N[i] < 0.0:
                tipped = True
        return P, N, tau, tipped

    # ------------------------------------------------------------ sensing
    def ray_cast(self, angles_body: np.ndarray, max_range: float) -> np.ndarray:
        """Ranges [m] from the body origin along body-frame angles, to walls and obstacles.

        The robot's own shape is excluded; a ray that hits nothing returns ``max_range``.
        """
        angles = np.asarray(angles_body, dtype=float)
        p = _cp.cpBodyGetPosition(self._body._body)
        th = _cp.cpBodyGetAngle(self._body._body)
        ox, oy = p.x, p.y
        query = self._space.segment_query_first
        out = np.empty(angles.shape)
        flat = out.reshape(-1)
        for k, a in enumerate(angles.reshape(-1)):
            wa = th + float(a)
            end = (ox + max_range * math.cos(wa), oy + max_range * math.sin(wa))
            hit = query((ox, oy), end, 0.0, _RAYS)
            flat[k] = max_range if hit is None else hit.alpha * max_range
        return out
