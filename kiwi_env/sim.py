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
  wheel then has its bare inertia J_w) and the rest are re-solved;
* where that iteration cycles, a search finds the consistent mode set nearest
  the last substep's (``SubstepKernels._search_modes``).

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
import functools
import math
import struct
from collections.abc import Sequence
from types import ModuleType

import numpy as np
import pymunk

from kiwi_env.layout import BoxObstacle, CircleObstacle, Obstacle
from kiwi_env.rays import FALLBACK, RayScene, query_ranges
from kiwi_env.sim_types import GripPatch, SimConfig, StepReport, _as_patch, load_sim_config
from kiwi_env.sim_world import _ROBOT_CATEGORY, SimWorld
from kiwi_env.substep_state import shared_solves
from kiwi_env.substeps import SubstepKernels, compiled_kernels
from kiwi_model import mechanics
from kiwi_model.config import build
from kiwi_model.spec import RobotSpec, load_robot

__all__ = [
    "LAG_REFERENCE",
    "BoxObstacle",
    "CircleObstacle",
    "GripPatch",
    "SimConfig",
    "Simulator",
    "StepReport",
    "drive_gain_scale",
    "load_sim_config",
    "reference_drive_lag",
]

# pymunk's raw Chipmunk functions: the property wrappers build a Vec2d per call, several
# times the cost of the raw call; the hot loop reads and writes the chassis state every substep.
_cp = pymunk.cp
_RAYS = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ _ROBOT_CATEGORY)
# The rays' filter as Chipmunk's struct, converted once (Space.segment_query_first converts it per call).
_RAYS_C = pymunk.ffi.new("cpShapeFilter *", tuple(_RAYS))[0]


#: The preset whose drive lag J_eff / Kp the default PI gains were tuned to.
LAG_REFERENCE = "kiwi_tall"


@functools.cache
def reference_drive_lag() -> float:
    """J_eff / Kp [s] of :data:`LAG_REFERENCE` with the default drive gains."""
    return mechanics.reflected_inertia(load_robot(LAG_REFERENCE)) / SimConfig().speed_kp


def drive_gain_scale(spec: RobotSpec, base: SimConfig | None = None) -> float:
    """Factor on both PI gains of ``base`` so the robot's drives lag no more than the reference's (>= 1).

    Scaling Kp and Ki alike keeps the poles of J_eff s² + Kp s + Ki where the
    reference robot has them: a drive tuned to its robot. Robots no heavier on
    their wheels than the reference keep the gains (factor 1).
    """
    kp = (base or SimConfig()).speed_kp
    return max(1.0, mechanics.reflected_inertia(spec) / (reference_drive_lag() * kp))


class Simulator(SubstepKernels, SimWorld):
    """A kiwi-drive (any n-omniwheel) base in a pymunk world.

    Args:
        spec: the robot (the simulator's truth; a fault can change it mid-episode).
        config: :class:`SimConfig` (default: its defaults).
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
        config: SimConfig | None = None,
        obstacles: Sequence[Obstacle] = (),
    ) -> None:
        config = SimConfig() if config is None else config
        if not isinstance(config, SimConfig):
            raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
        self.nominal_spec = spec
        self.config = config
        self._obstacles: tuple[Obstacle, ...] = self._check_obstacles(obstacles)
        self._patches: tuple[GripPatch, ...] = ()
        radius = config.chassis_radius or float(np.max(np.hypot(*spec.positions.T))) + 0.03
        self.chassis_radius = radius
        self._kernels = compiled_kernels()
        self._flights = 0
        self._flown = None
        self._ray_hit = pymunk.ffi.new("cpSegmentQueryInfo *")  # filled by every ray's query
        self._ray_scene: tuple = (None, None, None, None)  # see _new_scene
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
        self._scenery = None  # the static shapes were changed in place: the next reset builds them anew
        self._room = None  # and the clearance measured among the old ones no longer holds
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

    # ------------------------------------------------------------ precomputation
    def _prepare(self) -> None:
        """Everything the substep loop needs, as floats and tuples (after a reset or a payload fault)."""
        spec, cfg = self._spec, self.config
        n, r, dt = spec.n_wheels, spec.wheel_radius, cfg.sim_dt
        self._n = n
        A = spec.force_matrix  # columns (d_x, d_y, (p − c) × d): contact speed = A_iᵀ u
        self._A = tuple((float(A[0, i]), float(A[1, i]), float(A[2, i])) for i in range(n))
        self._B = tuple(tuple(float(v) for v in row) for row in mechanics.roller_map(spec))  # across the rollers
        self._inv_m, self._inv_I = 1.0 / spec.mass, 1.0 / spec.yaw_inertia
        self._W = mechanics.mobility(spec)  # contact-speed change per unit impulse (chassis part)
        self._Wrows = tuple(tuple(float(v) for v in row) for row in self._W)
        jw = spec.wheel_inertia
        self._jw = max(jw, 1e-9)  # J_w = 0 is allowed: keep a tiny inertia so the solve stays finite
        self._j_unsat = jw + cfg.speed_kp * dt  # implicit P: Kp dt joins the wheel's inertia
        self._cruises: dict[bytes, tuple] = {}  # reset's start states, per twist (see _cruise)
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
        self._solves = shared_solves(self)  # after everything a solve reads
        self._inv_roll = self._solver(((0,) * n, (self._mu_k,) * n))
        self._mus_nominal = ((self._mu_k,) * n, (self._mu_s,) * n)
        self._line = (spec.motor.stall_torque, 1.0 / spec.motor.no_load_speed)
        kp = cfg.speed_kp
        self._resolve_consts = (n, dt, r, kp, cfg.speed_ki * dt, self._jw, self._j_unsat, self._inv_m / dt)
        self._setup_kernels()

    # ------------------------------------------------------------ reset / step
    def reset(
        self,
        pose: Sequence[float] = (0.0, 0.0, 0.0),
        twist: Sequence[float] = (0.0, 0.0, 0.0),
        obstacles: Sequence[Obstacle] | None = None,
    ) -> StepReport:
        """Start afresh with the robot at ``pose`` moving at ``twist`` (a world that steps as one built anew).

        The wheels spin to match the twist, and the speed controllers start holding
        it (their integrators preloaded with the model's steady torques), so a
        cruise starts in steady state. Robot faults are cleared.

        Args:
            pose: (x, y, θ) of the body origin in the world [m, m, rad].
            twist: (v_x, v_y, ω) of the body origin in the body frame.
            obstacles: new static obstacles, as :meth:`set_obstacles` would set them
                (None keeps the current ones); the world is rebuilt with them only once.
        """
        pose_t = tuple(map(float, pose))
        q = tuple(map(float, twist))
        if len(pose_t) != 3 or len(q) != 3 or not all(map(math.isfinite, pose_t + q)):
            raise ValueError(f"pose and twist must be 3 finite numbers each, got {pose!r} and {twist!r}")
        if obstacles is not None:
            self._obstacles = self._check_obstacles(obstacles)
        if self.__dict__.get("_spec") is not self.nominal_spec or self.__dict__.get("_payload_changed", True):
            self._spec = self.nominal_spec
            self._prepare()
            self._payload_changed = False
        self._peak = (self._spec.motor.peak_torque,) * self._n
        self._renew_world()
        self._flown = None  # the chassis is placed anew
        self._place(pose_t, q)
        w, integ, tail, tipped = self._cruise(q)
        n = self._n
        self._w = list(w)
        self._set_prev = w
        self._integ = list(integ)
        self._sat_side = [0] * n
        self._dw_prev = 0.0
        self._contacts = 0
        self._touching = False
        self._codes = [0] * n
        self._was_sliding = [False] * n
        self._odom = list(pose_t)
        self._steps = 0
        self._hit = None
        x, y, th, vx, vy, wz = self._chassis()
        self._q_last = (vx, vy, wz)
        # pose, twist, no acceleration, then ω, loads, forces, torques, smallest loads, odometry pose and twist.
        flat = np.array([x, y, th, vx, vy, wz, 0.0, 0.0, 0.0, *tail[: 5 * n], *pose_t, *tail[5 * n :]])
        return self._report(flat, np.zeros((2, n), dtype=bool), tipped)

    def _cruise(self, q: tuple[float, float, float]) -> tuple[tuple[float, ...], tuple[float, ...], list[float], bool]:
        """Wheel speeds, integrator preloads, the report's numbers and tipped, of a steady cruise at twist ``q``.

        The report's numbers are ω, loads, forces, torques (the preloads), smallest
        loads (the loads) and the odometry twist. The model's answers for this spec,
        kept for a few twists (an env resets at rest every episode); the key is the
        twist's bytes, so a -0.0 is not a 0.0.
        """
        key = struct.pack("3d", *q)
        hit = self._cruises.get(key)
        if hit is None:
            qa, zero = np.array(q), np.zeros(3)
            speeds = mechanics.wheel_speeds(self._spec, qa)
            torque0 = mechanics.wheel_torques(self._spec, qa, zero)
            lo, hi = mechanics.torque_bounds(self._spec, speeds)
            integ = tuple(float(v) for v in np.clip(torque0, lo, hi))
            w = tuple(speeds.tolist())
            loads = mechanics.wheel_loads(self._spec, qa, zero).tolist()
            forces = mechanics.wheel_forces(self._spec, qa, zero).tolist()
            hit = (w, integ, [*w, *loads, *forces, *integ, *loads, *self._odom_twist(w)], any(v < 0 for v in loads))
            if len(self._cruises) < 8:
                self._cruises[key] = hit
        return hit

    def _twist_tuple(self) -> tuple[float, float, float]:
        b = self._body._body
        v = _cp.cpBodyGetVelocity(b)
        w = _cp.cpBodyGetAngularVelocity(b)
        th = _cp.cpBodyGetAngle(b)
        c, s = math.cos(th), math.sin(th)
        cx, cy = self._cog
        # v_O = v_CoG − ω ẑ × c, in body axes.
        return (c * v.x + s * v.y + w * cy, -s * v.x + c * v.y - w * cx, w)

    def _chassis(self) -> tuple[float, float, float, float, float, float]:
        """Pose (x, y, θ) and twist (v_x, v_y, ω) of O, each pymunk value read once (as in :meth:`_twist_tuple`)."""
        flown = self._flown
        if flown is not None:  # the state a free flight just set: the same floats pymunk would return
            self._flown = None
            px, py, th, vx, vy, w = flown
        else:
            b = self._body._body
            p = _cp.cpBodyGetPosition(b)
            v = _cp.cpBodyGetVelocity(b)
            w = _cp.cpBodyGetAngularVelocity(b)
            th = _cp.cpBodyGetAngle(b)
            px, py, vx, vy = p.x, p.y, v.x, v.y
        c, s = math.cos(th), math.sin(th)
        cx, cy = self._cog
        return (px, py, th, c * vx + s * vy + w * cy, -s * vx + c * vy - w * cx, w)

    def step(self, wheel_setpoints: np.ndarray) -> StepReport:
        """Advance one control period with new wheel-speed setpoints [rad/s].

        Each drive ramps its setpoint linearly from the previous one across the
        period (setpoint interpolation) and clips it to ±Ω_max.

        Raises:
            ValueError: wrong shape or a non-finite setpoint.
        """
        target = self._target(wheel_setpoints)
        q0 = self._q_last
        self._hit = None
        # One float array for the report, sliced into views (a dozen np.array calls cost more than the physics).
        flat, flags, tipped = self._advance(target)
        self._set_prev = target
        self._steps += 1
        x, y, th, vx, vy, w = self._chassis()
        self._q_last = (vx, vy, w)
        inv_t = 1.0 / self.config.control_dt
        flat[:9] = (x, y, th, vx, vy, w, (vx - q0[0]) * inv_t, (vy - q0[1]) * inv_t, (w - q0[2]) * inv_t)
        return self._report(flat, flags, tipped)

    def _report(self, flat: np.ndarray, flags: np.ndarray, tipped: bool) -> StepReport:
        """The :class:`StepReport` of ``flat`` (the step's floats in the report's order) as views, and the flags."""
        n = self._n
        if n == 3:  # ten rows of three: the views in one call
            pose, twist, accel, wheels, loads, forces, torques, min_load, odom, odom_twist = flat.reshape(10, 3)
        else:
            pose, twist, accel = flat[0:3], flat[3:6], flat[6:9]
            wheels, loads, forces, torques, min_load = (flat[9 + k * n : 9 + (k + 1) * n] for k in range(5))
            odom, odom_twist = flat[9 + 5 * n : 12 + 5 * n], flat[12 + 5 * n :]
        sliding, saturated = flags
        return StepReport(
            self._steps * self.config.control_dt,
            pose,
            twist,
            wheels,
            sliding,
            saturated,
            loads,
            forces,
            torques,
            min_load,
            tipped,
            self._hit is not None,
            self._hit,
            odom,
            odom_twist,
            accel,
        )

    def _target(self, wheel_setpoints: np.ndarray) -> tuple[float, ...]:
        """The setpoints checked and clipped to ±Ω_max, as floats."""
        n = self._n
        arr = wheel_setpoints if isinstance(wheel_setpoints, np.ndarray) else np.asarray(wheel_setpoints, dtype=float)
        sp = arr.tolist()
        # A float array's list holds floats; anything else (object, complex, text) is checked entry by entry.
        if arr.shape != (n,) or (arr.dtype.kind != "f" and not all(isinstance(v, float | int) for v in sp)):
            raise ValueError(f"wheel_setpoints must have shape ({n},), got {np.shape(wheel_setpoints)}")
        if not all(map(math.isfinite, sp)):
            raise ValueError(f"wheel_setpoints must be finite, got {wheel_setpoints}")
        lim = self._spec.motor.max_speed
        return tuple([lim if v > lim else (-lim if v < -lim else float(v)) for v in sp])

    def ray_cast(self, angles_body: np.ndarray, max_range: float) -> np.ndarray:
        """Ranges [m] from the body origin along body-frame angles, to walls and obstacles.

        The robot's own shape is excluded; a ray that hits nothing returns ``max_range``.
        pymunk's segment query answers (:func:`kiwi_env.rays.query_ranges`), or with the
        compiled kernels its twin :mod:`kiwi_env.rays_numba`, the same floats in one call.
        """
        angles = np.asarray(angles_body, dtype=float)
        b = self._body._body
        p = _cp.cpBodyGetPosition(b)
        th = _cp.cpBodyGetAngle(b)
        origin = (p.x, p.y)
        flat = angles if angles.ndim == 1 and angles.flags.c_contiguous else np.ascontiguousarray(angles.reshape(-1))
        cached = self._ray_scene
        if cached[0] is not self._space or cached[1] is not self._obstacle_shapes:
            cached = self._new_scene()
        scene = cached[2]
        if scene is None:
            ranges = np.array(query_ranges(self._space, _RAYS_C, self._ray_hit, origin, th, flat.tolist(), max_range))
            return ranges.reshape(angles.shape)
        out = np.empty(len(flat))
        flags = scene.flags(len(flat))
        if cached[3].cast(origin[0], origin[1], th, flat, max_range, *scene.arrays, out, flags):
            for k in np.flatnonzero(flags == FALLBACK).tolist():  # the rare ray the kernel leaves to pymunk
                (out[k],) = query_ranges(self._space, _RAYS_C, self._ray_hit, origin, th, [float(flat[k])], max_range)
        return out if out.shape == angles.shape else out.reshape(angles.shape)

    def _new_scene(self) -> tuple:
        """(space, obstacle shapes, scene, kernels): the compiled query's copy of the static shapes and what it is of.

        Built anew when the space or its obstacle shapes are new; no scene under the
        reference kernels, or when a shape is one the compiled query does not know.
        """
        scene: RayScene | None = None
        kernels: ModuleType | None = None
        if self._kernels is not None:
            from kiwi_env import rays_numba  # numba is there: the substep kernels imported it

            scene, kernels = RayScene.of(self._space, _RAYS), rays_numba
        self._ray_scene = (self._space, self._obstacle_shapes, scene, kernels)
        return self._ray_scene
