"""Gymnasium environments: drive a kiwi-drive robot to a goal through a shield.

``KiwiDrive-v0`` is the open walled arena; ``KiwiDriveObstacles-v0`` adds a
seeded obstacle layout and a ring of range readings. Every action passes
through the shield (``reserve`` by default) before the wheel setpoints reach
the pymunk simulator; the shield sees only what the robot's controller would
know (odometry twist and wheel speeds).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from kiwi_env.env_config import EnvConfig, FaultConfig, RewardWeights
from kiwi_env.env_inputs import (
    Scenario,
    check_option_names,
    check_reset,
    check_room,
    check_shield_params,
    checked_action,
    checked_point,
    clip01,
    clip_float32,
    draw_scenario,
)
from kiwi_env.layout import Obstacle, random_layout
from kiwi_env.sim import Simulator, StepReport
from kiwi_model.config import ConfigError
from kiwi_model.mechanics import twist_from_wheel_speeds
from kiwi_model.spec import RobotSpec, load_robot
from shields import BINDING_NAMES, Shield, StopGuard, make_pipeline
from shields.constant import axis_maxima

__all__ = ["EnvConfig", "FaultConfig", "KiwiDriveEnv", "KiwiDriveObstaclesEnv", "RewardWeights"]


# A drawn start (and goal) keeps this much room between the chassis and the walls [m].
_WALL_CLEARANCE = 0.2


class KiwiDriveEnv(gym.Env):
    """Drive a kiwi-drive robot to a goal in a walled arena, through a shield.

    Each episode draws a start pose and a goal ``goal_distance`` away from
    ``self.np_random``. The action is a twist command, the shield turns it
    into wheel setpoints, pymunk integrates the robot with wheel slip, load
    transfer and tipover.

    **Action** (``Box(-1, 1, (3,), float32)``): the commanded twist
    (v_x, v_y, ω) in the body frame, as fractions of the robot's per-axis top
    speeds (λ along each axis alone). The box's corners ask for more than any
    robot can do: the shield decides what is feasible. Out-of-box actions are
    clipped; NaN or infinite actions raise ``ValueError``.

    **Observation** (``Box``, float32, every entry bounded):

    ========  ==========================================================  ==========
    index     meaning                                                       range
    ========  ==========================================================  ==========
    0-1       goal in the body frame / arena diagonal                       [-1, 1]
    2-3       heading (cos θ, sin θ)                                        [-1, 1]
    4-6       odometry twist / per-axis top speed                           [-2, 2]
    7-7+n     encoder wheel speeds / Ω_max (only if ``observe_wheels``)     [-2, 2]
    next 3    previous action                                               [-1, 1]
    next 2    λ and σ, min(x, 10)/10 (only if ``observe_reserves``)         [0, 1]
    last k    ranges / ray_range (obstacles variant, ``n_rays`` readings)   [0, 1]
    ========  ==========================================================  ==========

    The goal uses the true pose (localisation is assumed); twist and wheel
    speeds are what the robot's own encoders know (slip makes them wrong).

    **Reward** (weights in :class:`RewardWeights`):

    =============  =====================================================
    term           per step
    =============  =====================================================
    progress       ``progress`` × (d_prev − d_now), d = distance to goal
    time           ``time`` (a constant penalty)
    success        ``success`` once, on success
    slip           ``slip`` × number of sliding wheels
    tipover        ``tipover`` once
    collision      ``collision`` once
    =============  =====================================================

    **Termination**: success (within ``goal_tolerance`` and slower than
    ``stop_speed``), tipover, or collision. **Truncation**: ``time_limit``, by
    the env itself (20 s = 1000 steps at the default 50 Hz); the ids are
    registered without a fixed ``max_episode_steps``, and ``env.spec.max_episode_steps``
    reports ``time_limit / control_dt`` (a ``max_episode_steps`` given to
    ``gym.make`` adds Gymnasium's TimeLimit, which can only end episodes sooner).

    **info** every step: ``cost`` (1.0 on a step with a sliding wheel, a
    tipover or a collision, else 0.0), ``lambda``, ``sigma``,
    ``shield_intervened``, ``correction``, ``binding`` (constraint name),
    ``binding_wheel``, ``slipping`` (per wheel), ``normal_loads``, ``tipped``,
    ``collided``, ``collided_with``, ``is_success``, ``odometry_error`` [m],
    ``time`` [s], ``distance`` [m], ``speed`` [m/s].

    ``reset(options=...)`` accepts ``start`` (x, y, θ), ``goal`` (x, y) and,
    for the obstacles variant, ``obstacles`` (a sequence of obstacles) to
    place a scenario exactly; another key is refused, listing these. A
    ``goal_distance`` whose minimum no start and goal inside the walls can have
    is refused by ``gym.make``; a maximum beyond the arena's diagonal is drawn
    up to it.

    Args:
        robot: preset name, YAML path or :class:`RobotSpec`.
        shield: a :func:`shields.make_shield` name or a shield object; either runs
            behind its state estimator (:func:`shields.make_pipeline`), reset with the env.
            Default :attr:`default_shield` (``reserve``; ``reserve+stop`` among obstacles).
        render_mode: ``"rgb_array"`` or ``"human"``.
        config: an :class:`EnvConfig`, a mapping, or a ``configs/envs`` preset/path.
        shield_params: parameters for :func:`shields.make_pipeline`: the shield's
            (e.g. margins) and its estimator's (``feedback``, ``command_delay``, ``encoder_noise``, ...).
        **options: any option of :meth:`EnvConfig.option_names` (flat names, the simulator's
            settings too), overriding ``config``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}  # noqa: RUF012 (gymnasium's convention)
    _with_obstacles = False
    #: The shield when ``gym.make`` names none.
    default_shield = "reserve"

    def __init__(
        self,
        robot: str | Path | RobotSpec = "kiwi_tall",
        shield: str | Shield | None = None,
        render_mode: str | None = None,
        config: EnvConfig | Mapping[str, Any] | str | Path | None = None,
        shield_params: Mapping[str, Any] | None = None,
        **options: Any,
    ) -> None:
        check_option_names(options)
        shield_params = check_shield_params(shield_params)
        shield = self.default_shield if shield is None else shield
        self.cfg = EnvConfig.load(config, **options)
        self.spec_robot: RobotSpec = load_robot(robot)
        n = self.spec_robot.n_wheels
        if self.cfg.faults.weak_wheel >= n:
            raise ConfigError(
                "gym.make",
                "faults.weak_wheel",
                f"must be a wheel index 0..{n - 1} or -1, got {self.cfg.faults.weak_wheel}",
            )
        self.shield = self._make_shield(shield, shield_params)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError("gym.make", "render_mode", f"got {render_mode!r}; choose one of: human, rgb_array")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.cfg.sim.control_dt)}
        self.sim = Simulator(self.spec_robot, self.cfg.sim)
        # A stop guard senses the world through the env's range sensor, and its robot is the chassis drawn here.
        self._guard = self.shield if isinstance(self.shield, StopGuard) else None
        self._rays: np.ndarray | None = None  # the observation's range readings (obstacles variant)
        self._guard_angles: np.ndarray | None = None  # a guard's (read-only) ray angles found equal to them
        if self._guard is not None:
            self._guard.radius = self.sim.chassis_radius
        check_room(self.cfg, self._margin(), _WALL_CLEARANCE)
        self._axis_max = axis_maxima(self.spec_robot)
        self._axis_max_f = tuple(self._axis_max.tolist())
        self._diag = math.hypot(*self.cfg.sim.arena_size)
        n_wheel_obs = n if self.cfg.observe_wheels else 0
        self._n_obs = 2 + 2 + 3 + n_wheel_obs + 3 + (2 if self.cfg.observe_reserves else 0)
        if self._with_obstacles:
            self._n_obs += self.cfg.n_rays
            self._ray_angles = np.linspace(0.0, 2 * math.pi, self.cfg.n_rays, endpoint=False)
        lo, hi = self._obs_bounds()
        self.observation_space: spaces.Box = spaces.Box(lo, hi, dtype=np.float32)
        self._obs_box = (self.observation_space.low.tolist(), self.observation_space.high.tolist())
        self._obs_box_arrays = (self.observation_space.low.astype(float), self.observation_space.high.astype(float))
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.obstacles: tuple[Obstacle, ...] = ()
        self._pending: list[np.ndarray] = []
        self._payload_added = False
        self._sensed: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.zeros(n))
        # The latest report as floats, read once per step: pose (x, y, θ), planar speed, which wheels slid.
        self._pose: list[float] = [0.0, 0.0, 0.0]
        self._speed = 0.0
        self._slid: list[bool] = [False] * n
        self._prev_action: list[float] = [0.0, 0.0, 0.0]
        self._renderer: Any = None
        self._report: StepReport | None = None
        self.goal = np.zeros(2)

    # ----------------------------------------------------------------- set-up
    def _make_shield(self, shield: str | Shield, params: Mapping[str, Any]) -> Shield:
        """The shield behind its state estimator (``shield_params`` may hold the estimator's options too)."""
        if not isinstance(shield, str) and not hasattr(shield, "filter"):
            raise ConfigError("gym.make", "shield", f"expected a shield name or an object with .filter, got {shield!r}")
        if not isinstance(shield, str) and params:
            raise ConfigError("gym.make", "shield_params", "only for a shield given by name")
        return make_pipeline(shield, self.spec_robot, **params)

    def _obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.spec_robot.n_wheels if self.cfg.observe_wheels else 0
        hi = np.concatenate([np.ones(4), np.full(3 + n, 2.0), np.ones(3)])
        lo = -hi
        if self.cfg.observe_reserves:
            lo, hi = np.concatenate([lo, np.zeros(2)]), np.concatenate([hi, np.ones(2)])
        if self._with_obstacles:
            lo, hi = np.concatenate([lo, np.zeros(self.cfg.n_rays)]), np.concatenate([hi, np.ones(self.cfg.n_rays)])
        return lo.astype(np.float32), hi.astype(np.float32)

    @property
    def robot(self) -> RobotSpec:
        """The robot spec (``self.spec`` is Gymnasium's EnvSpec)."""
        return self.spec_robot

    @property
    def max_episode_steps(self) -> int:
        """Control steps until the env truncates by itself: ``time_limit / control_dt``, rounded up."""
        return math.ceil(self.cfg.time_limit / self.cfg.sim.control_dt - 1e-9)

    # Gymnasium registers the ids without max_episode_steps (the env truncates at its own
    # time_limit); gym.make then sets this spec, and it reports the env's own step count.
    @property  # type: ignore[override]
    def spec(self) -> EnvSpec | None:
        """Gymnasium's EnvSpec of this env, with ``max_episode_steps`` the env's own (:attr:`max_episode_steps`)."""
        spec = self.__dict__.get("_env_spec")
        if spec is None or spec.max_episode_steps is not None:
            return spec
        return dataclasses.replace(spec, max_episode_steps=self.max_episode_steps)

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self.__dict__["_env_spec"] = value

    # ------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode: a new start, goal (and layout), the simulator rebuilt."""
        options = check_reset(
            seed, options, ("start", "goal", "obstacles") if self._with_obstacles else ("start", "goal")
        )
        super().reset(seed=seed)
        start, goal = self._draw_scenario(options)
        self._goal_xy = (float(goal[0]), float(goal[1]))
        self.goal = np.array(self._goal_xy)
        if self._with_obstacles:
            obs_opt = options.get("obstacles")
            self.obstacles = tuple(obs_opt) if obs_opt is not None else self._draw_obstacles(start, goal)
        self._report = self.sim.reset(pose=start, obstacles=self.obstacles)
        reset_shield = getattr(self.shield, "reset", None)
        if reset_shield is not None:
            # A shield with memory (its state estimator) starts each episode afresh, knowing
            # what the drives hold: the robot starts at rest, its setpoints are zero.
            reset_shield(np.zeros(self.spec_robot.n_wheels))
        self._arm_faults()
        self._prev_action = [0.0, 0.0, 0.0]
        self._last = {"lam": math.inf, "sigma": math.inf}
        self._distance = self._goal_distance()
        self._trail: list[tuple[float, float]] = [(start[0], start[1])]
        return self._observation(), self._info(None, False, self._distance)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Shield the action, simulate one control period, score it."""
        result = self._apply_action(action)
        report = self._simulate(result.wheel_setpoints)
        distance = self._goal_distance()
        success = self._succeeded(report, distance)
        reward = self._reward(report, success, self._distance, distance)
        self._distance = distance
        terminated = success or report.tipped or report.collided
        truncated = report.time >= self.cfg.time_limit - 1e-9 and not terminated
        info = self._info(result, success, distance)
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, terminated, truncated, info

    # -------------------------------------------------------- step pieces
    def _apply_action(self, action: np.ndarray) -> Any:
        a = checked_action(action)
        self._prev_action = a
        self._current()  # raises ResetNeeded before the first reset
        twist, wheels = self._sensed
        if self._guard is not None:  # this period's ranges, walls and obstacles, from the body origin
            self._guard.sense(self._guard_ranges(self._guard))
        m = self._axis_max_f
        command = np.array([a[0] * m[0], a[1] * m[1], a[2] * m[2]])
        result = self.shield.filter(twist, wheels, command, self.cfg.sim.control_dt)
        report = result.report
        self._last = {"lam": float(report.lam), "sigma": float(report.sigma)}
        return result

    def _guard_ranges(self, guard: StopGuard) -> np.ndarray:
        """The guard's readings at the current pose: the last observation's rays when they are the same rays."""
        angles = guard.ray_angles
        if self._rays is not None and (angles is self._guard_angles or np.array_equal(angles, self._ray_angles)):
            self._guard_angles = angles
            return self._rays
        return self.sim.ray_cast(guard.ray_angles, self.cfg.ray_range)

    def _simulate(self, setpoints: np.ndarray) -> StepReport:
        f = self.cfg.faults
        if f.command_delay:
            self._pending.append(setpoints)
            setpoints = self._pending.pop(0)
        if 0 <= f.payload_time <= self.sim.time and not self._payload_added:
            spec = self.sim.spec
            self.sim.set_payload(
                mass=spec.mass * f.payload_mass_scale,
                yaw_inertia=spec.yaw_inertia * f.payload_mass_scale,
                cog_height=spec.cog_height * f.payload_cog_height_scale,
            )
            self._payload_added = True
        self._report = self.sim.step(setpoints)
        self._sense()
        self._trail.append((self._pose[0], self._pose[1]))
        return self._report

    def _arm_faults(self) -> None:
        """Faults that last an episode: set after every sim reset (the sim clears robot faults)."""
        f = self.cfg.faults
        self.sim.set_grip_patches(f.grip_patches)
        if f.weak_wheel >= 0:
            self.sim.set_motor_scale(f.weak_wheel, f.weak_torque_scale)
        self._payload_added = False
        self._pending = [np.zeros(self.spec_robot.n_wheels)] * f.command_delay
        self._sense()

    def _sense(self) -> None:
        """What the robot's encoders report (with the encoder-noise fault), and the odometry twist.

        Also the report's pose, planar speed and slid wheels as Python floats and
        bools, which the reward, the observation and the info read.
        """
        rep = self._current()
        self._pose = rep.pose.tolist()
        twist = rep.twist.tolist()
        self._speed = math.hypot(twist[0], twist[1])
        self._slid = rep.sliding.tolist()
        noise = self.cfg.faults.encoder_noise
        if noise <= 0:
            self._sensed = (rep.odom_twist, rep.wheel_speeds)
            return
        wheels = rep.wheel_speeds + self.np_random.normal(0.0, noise, size=rep.wheel_speeds.shape)
        self._sensed = (twist_from_wheel_speeds(self.spec_robot, wheels), wheels)

    def _current(self) -> StepReport:
        """The latest step report; before the first reset there is none."""
        if self._report is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        return self._report

    def _goal_distance(self) -> float:
        self._current()
        return math.hypot(self._goal_xy[0] - self._pose[0], self._goal_xy[1] - self._pose[1])

    def _succeeded(self, report: StepReport, distance: float) -> bool:
        return distance < self.cfg.goal_tolerance and self._speed < self.cfg.stop_speed and not report.tipped

    def _reward(self, report: StepReport, success: bool, d_prev: float, d_now: float) -> float:
        """The step's reward from its outcome and the goal distance before and after it (no state changes)."""
        w = self.cfg.reward
        r = w.progress * (d_prev - d_now) + w.time
        r += w.slip * float(sum(self._slid))  # how many wheels slid
        if success:
            r += w.success
        if report.tipped:
            r += w.tipover
        if report.collided:
            r += w.collision
        return float(r)

    def _observation(self) -> np.ndarray:
        """The observation table's entries as floats, then one array: the numpy steps on the same doubles."""
        self._current()
        x, y, th = self._pose
        c, s = math.cos(th), math.sin(th)
        dx, dy = self._goal_xy[0] - x, self._goal_xy[1] - y
        diag, max_speed = self._diag, self.spec_robot.motor.max_speed
        twist, wheels = self._sensed
        values = [(c * dx + s * dy) / diag, (-s * dx + c * dy) / diag, c, s]
        values += [v / m for v, m in zip(twist.tolist(), self._axis_max_f, strict=True)]
        if self.cfg.observe_wheels:
            values += [v / max_speed for v in wheels.tolist()]
        values += self._prev_action
        if self.cfg.observe_reserves:
            values += [clip01(self._last["lam"]), clip01(self._last["sigma"])]
        if self._with_obstacles:
            rr = self.cfg.ray_range
            self._rays = self.sim.ray_cast(self._ray_angles, rr)
            values += [v / rr for v in self._rays.tolist()]
            # With the rays numpy's own clip is cheaper than clip_float32's loop (which is its floats).
            return np.array(values).clip(*self._obs_box_arrays).astype(np.float32)
        return clip_float32(values, *self._obs_box)

    def _info(self, result: Any, success: bool, distance: float) -> dict[str, Any]:
        rep = self._current()
        violation = any(self._slid) or rep.tipped or rep.collided
        x, y = self._pose[0], self._pose[1]
        ox, oy, _ = rep.odom_pose.tolist()
        shield = result.report if result else None
        info: dict[str, Any] = {
            "cost": 1.0 if violation else 0.0,
            "lambda": self._last["lam"],
            "sigma": self._last["sigma"],
            "shield_intervened": bool(shield.intervened) if shield else False,
            "correction": float(shield.correction) if shield else 0.0,
            "binding": BINDING_NAMES[int(shield.binding)] if shield else "none",
            "binding_wheel": int(shield.binding_wheel) if shield else -1,
            "slipping": rep.sliding.copy(),
            "normal_loads": rep.loads.copy(),
            "tipped": bool(rep.tipped),
            "collided": bool(rep.collided),
            "collided_with": rep.collided_with,
            "is_success": bool(success),
            "odometry_error": math.hypot(ox - x, oy - y),
            "time": float(rep.time),
            "distance": distance,
            "speed": self._speed,
        }
        return info

    # ------------------------------------------------------------ scenarios
    def _margin(self) -> float:
        return self.sim.chassis_radius + _WALL_CLEARANCE

    def _draw_scenario(self, options: Mapping[str, Any]) -> Scenario:
        """The episode's start and goal: the options' (checked), else drawn from ``self.np_random``."""
        w, h = self.cfg.sim.arena_size
        reach = (w / 2 - self.sim.chassis_radius, h / 2 - self.sim.chassis_radius)
        start = checked_point(options, "start", 3, reach) if "start" in options else None
        goal = checked_point(options, "goal", 2, reach) if "goal" in options else None
        return draw_scenario(
            self.np_random, (start, goal), self.cfg.goal_distance, self.cfg.sim.arena_size, self._margin()
        )

    def _draw_obstacles(self, start: tuple[float, float, float], goal: tuple[float, float]) -> tuple[Obstacle, ...]:
        return random_layout(
            self.np_random,
            self.cfg.sim.arena_size,
            (start[0], start[1]),
            goal,
            self.sim.chassis_radius,
            count=self.cfg.obstacles,
        )

    # ------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """Draw the arena, robot (sliding wheels in red, loads as bars), goal, trail and λ/σ gauges."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from kiwi_env.render import Renderer, RenderFrame  # pygame only when rendering

        if self._renderer is None:
            self._renderer = Renderer(
                self.spec_robot,
                self.cfg.sim.arena_size,
                self.obstacles,
                chassis_radius=self.sim.chassis_radius,
                render_mode=self.render_mode,
                fps=self.metadata["render_fps"],
                goal_tolerance=self.cfg.goal_tolerance,
            )
        self._renderer.obstacles = self.obstacles
        rep = self._current()
        frame = RenderFrame(
            pose=tuple(float(v) for v in rep.pose),  # type: ignore[arg-type]
            goal=(float(self.goal[0]), float(self.goal[1])),
            trail=self._trail,
            sliding=[bool(s) for s in rep.sliding],
            loads=[float(v) for v in rep.loads],
            nominal_load=self.spec_robot.weight / self.spec_robot.n_wheels,
            lam=self._last["lam"],
            sigma=self._last["sigma"],
            time=float(rep.time),
            odom_pose=tuple(float(v) for v in rep.odom_pose),  # type: ignore[arg-type]
            text=f"{self.spec_robot.name} | shield: {getattr(self.shield, 'name', type(self.shield).__name__)}",
        )
        return self._renderer.render(frame)

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class KiwiDriveObstaclesEnv(KiwiDriveEnv):
    """``KiwiDrive-v0`` with a seeded random layout of static obstacles and a ring of range readings.

    Each reset draws ``obstacles`` (min, max) circles and boxes from
    ``self.np_random`` that never cover the start or goal and always leave an
    A* path for the robot (:func:`kiwi_env.layout.random_layout`). The
    observation gains ``n_rays`` range readings (pymunk segment queries from
    the chassis centre, evenly spaced in the body frame from straight ahead,
    counter-clockwise), each divided by ``ray_range``. The default shield is
    ``reserve+stop``: the stop guard in front of the reserve shield, which
    slows the command so the robot can stop before what the rays see. See
    :class:`KiwiDriveEnv` for everything else.
    """

    _with_obstacles = True
    default_shield = "reserve+stop"
