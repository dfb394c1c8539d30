"""The environments' options: the reward, the injected faults and the env itself, loaded strictly.

:class:`EnvConfig` holds the env's own options and, in its ``sim`` field, the
simulator's settings as one :class:`~kiwi_env.sim_types.SimConfig`, whose
defaults and checks are the only ones. ``gym.make`` keywords and the
``configs/envs`` YAML files name every option flat (``control_dt``,
``speed_kp``, ``goal_tolerance``, ...): :meth:`EnvConfig.load` sends the
simulator's to ``sim``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kiwi_env.sim_types import GripPatch, SimConfig
from kiwi_model.config import ConfigError, FieldError, build, load_yaml, require, resolve_config
from kiwi_model.spec import RobotSpec

__all__ = ["EnvConfig", "FaultConfig", "RewardWeights", "chassis_radius"]

#: The simulator's settings, given flat beside the env's own options.
SIM_OPTIONS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(SimConfig))
_NESTED = ("reward", "faults")  # dataclass options a mapping overrides key by key


@dataclass(frozen=True)
class RewardWeights:
    """Reward terms (see the env docstring's table).

    Attributes:
        progress: per metre of distance to the goal gained (potential-based).
        time: per control step (negative: a time penalty).
        success: once, on success.
        slip: per sliding wheel per step (negative).
        tipover: once, on tipover (negative).
        collision: once, on collision (negative).
    """

    progress: float = 1.0
    time: float = -0.01
    success: float = 10.0
    slip: float = -0.05
    tipover: float = -10.0
    collision: float = -10.0


@dataclass(frozen=True)
class FaultConfig:
    """Faults the simulator injects while the shield keeps its nominal spec (all off by default).

    Attributes:
        grip_patches: low-grip floor regions, each (x, y, radius [m], mu_scale),
            checked as :class:`~kiwi_env.sim_types.GripPatch` checks them.
        payload_time: when a payload is added [s]; negative = never.
        payload_mass_scale: mass (and yaw inertia) multiplier of the payload.
        payload_cog_height_scale: CoG height multiplier of the payload.
        weak_wheel: index of a weakened motor; -1 = none.
        weak_torque_scale: that motor's peak-torque multiplier.
        encoder_noise: std of Gaussian noise on the encoder wheel speeds the
            robot (shield, odometry twist, observation) sees [rad/s].
        command_delay: control steps between the shield's setpoints and the wheels.
    """

    grip_patches: tuple[tuple[float, float, float, float], ...] = ()
    payload_time: float = -1.0
    payload_mass_scale: float = 1.4
    payload_cog_height_scale: float = 1.3
    weak_wheel: int = -1
    weak_torque_scale: float = 0.6
    encoder_noise: float = 0.0
    command_delay: int = 0

    def __post_init__(self) -> None:
        for k, patch in enumerate(self.grip_patches):
            try:
                GripPatch(*patch)
            except FieldError as exc:
                raise FieldError(f"grip_patches[{k}].{exc.field}", exc.problem) from None
        require(self.payload_mass_scale > 0, "payload_mass_scale", f"must be > 0, got {self.payload_mass_scale}")
        require(
            self.payload_cog_height_scale >= 0,
            "payload_cog_height_scale",
            f"must be >= 0, got {self.payload_cog_height_scale}",
        )
        require(self.weak_wheel >= -1, "weak_wheel", f"must be a wheel index or -1, got {self.weak_wheel}")
        require(self.weak_torque_scale >= 0, "weak_torque_scale", f"must be >= 0, got {self.weak_torque_scale}")
        require(self.encoder_noise >= 0, "encoder_noise", f"must be >= 0 rad/s, got {self.encoder_noise}")
        require(0 <= self.command_delay <= 50, "command_delay", f"must be 0..50 steps, got {self.command_delay}")


#: The options that shape the observation: a policy runs only with the values it was trained with.
OBSERVATION_OPTIONS: tuple[str, ...] = ("observe_reserves", "observe_wheels")


def observation_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """The entries of ``options`` (``gym.make`` keywords) that shape the observation."""
    return {key: options[key] for key in OBSERVATION_OPTIONS if key in options}


@dataclass(frozen=True)
class EnvConfig:
    """Options of both environments (the keyword arguments of ``gym.make``, flat).

    The simulator's settings are one :class:`~kiwi_env.sim_types.SimConfig` in
    ``sim``; ``gym.make`` and the YAML files give them by their own names
    (``control_dt``, ``sim_dt``, ``arena_size``, ``chassis_radius``,
    ``roller_damping``, ``model_matching``, ``speed_kp``, ``speed_ki``,
    ``wall_friction``, ``bumper_stop``), and the same names read them back
    (``cfg.control_dt`` is ``cfg.sim.control_dt``). :meth:`option_names` lists
    every option.

    Attributes:
        goal_distance: (min, max) start-to-goal distance drawn each episode [m].
        goal_tolerance: success radius [m].
        stop_speed: success requires the speed below this [m/s].
        time_limit: truncation time [s].
        observe_reserves: append the shield's λ and σ to the observation.
        observe_wheels: the encoder wheel speeds in the observation (one per
            wheel); False leaves them out, so the observation's size does not
            depend on the wheel count and one policy can run on several robots.
        obstacles: (min, max) obstacle count (obstacles variant only).
        n_rays: range readings in the ring (obstacles variant only).
        ray_range: range sensor reach [m].
        reward: the reward weights.
        faults: injected faults (:class:`FaultConfig`), for robustness studies.
        sim: the simulator's settings, with SimConfig's defaults and checks.
    """

    goal_distance: tuple[float, float] = (0.5, 4.0)
    goal_tolerance: float = 0.05
    stop_speed: float = 0.1
    time_limit: float = 20.0
    observe_reserves: bool = False
    observe_wheels: bool = True
    obstacles: tuple[int, int] = (4, 8)
    n_rays: int = 24
    ray_range: float = 3.0
    reward: RewardWeights = field(default_factory=RewardWeights)
    faults: FaultConfig = field(default_factory=FaultConfig)
    sim: SimConfig = field(default_factory=SimConfig)

    def __post_init__(self) -> None:
        lo, hi = self.goal_distance
        require(0 < lo <= hi, "goal_distance", f"need 0 < min <= max, got {self.goal_distance}")
        require(self.goal_tolerance > 0, "goal_tolerance", f"must be > 0 m, got {self.goal_tolerance}")
        require(self.stop_speed > 0, "stop_speed", f"must be > 0 m/s, got {self.stop_speed}")
        require(self.time_limit > 0, "time_limit", f"must be > 0 s, got {self.time_limit}")
        require(0 <= self.obstacles[0] <= self.obstacles[1], "obstacles", f"need 0 <= min <= max, got {self.obstacles}")
        require(self.n_rays >= 1, "n_rays", f"must be >= 1, got {self.n_rays}")
        require(self.ray_range > 0, "ray_range", f"must be > 0 m, got {self.ray_range}")

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """Every option ``gym.make`` and the YAML files take, sorted: the env's own and the simulator's."""
        own = {f.name for f in dataclasses.fields(cls) if f.name != "sim"}
        return tuple(sorted(own | set(SIM_OPTIONS)))

    @classmethod
    def load(cls, config: EnvConfig | Mapping[str, Any] | str | Path | None, **overrides: Any) -> EnvConfig:
        """From an EnvConfig, a mapping, a preset name/YAML path (``configs/envs/``) or None, plus overrides.

        Mappings, files and overrides use the flat option names; ``reward`` and
        ``faults`` overrides change single terms of the config's.

        Raises:
            ConfigError: an unknown option or a bad value, naming the file (or ``gym.make``) and the field.
        """
        source, data = _source_data(config)
        return _build(_merged(data, overrides), source)

    # The simulator's settings read back by their flat names (read-only; they live in ``sim``).
    @property
    def control_dt(self) -> float:
        """``sim.control_dt``: the control period T [s]."""
        return self.sim.control_dt

    @property
    def sim_dt(self) -> float:
        """``sim.sim_dt``: the physics substep [s]."""
        return self.sim.sim_dt

    @property
    def arena_size(self) -> tuple[float, float]:
        """``sim.arena_size``: the walled arena (width, height) [m]."""
        return self.sim.arena_size

    @property
    def chassis_radius(self) -> float:
        """``sim.chassis_radius``: the collision circle's radius [m] (0 = derived from the robot)."""
        return self.sim.chassis_radius

    @property
    def roller_damping(self) -> float:
        """``sim.roller_damping``: viscous resistance across the rollers [N s/m]."""
        return self.sim.roller_damping

    @property
    def model_matching(self) -> bool:
        """``sim.model_matching``: the simulator's validation mode (μ_k = μ_s, no roller drag)."""
        return self.sim.model_matching

    @property
    def speed_kp(self) -> float:
        """``sim.speed_kp``: the wheel speed controller's proportional gain [N m s/rad]."""
        return self.sim.speed_kp

    @property
    def speed_ki(self) -> float:
        """``sim.speed_ki``: the wheel speed controller's integral gain [N m/rad]."""
        return self.sim.speed_ki

    @property
    def wall_friction(self) -> float:
        """``sim.wall_friction``: Coulomb friction of the bumper on walls and obstacles."""
        return self.sim.wall_friction

    @property
    def bumper_stop(self) -> bool:
        """``sim.bumper_stop``: a chassis contact cuts the drives until the next reset."""
        return self.sim.bumper_stop


def _flat(obj: Any) -> dict[str, Any]:
    """A config dataclass as the flat mapping of its options (the nested ones stay dataclasses)."""
    data = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, EnvConfig):
        del data["sim"]
        data.update(_flat(obj.sim))
    return data


def _source_data(config: EnvConfig | Mapping[str, Any] | str | Path | None) -> tuple[str, dict[str, Any]]:
    """Where the options come from (for error messages) and their flat mapping."""
    if config is None:
        return "gym.make", {}
    if isinstance(config, EnvConfig):
        return "gym.make", _flat(config)
    if isinstance(config, Mapping):
        return "gym.make", dict(config)
    if not isinstance(config, str | Path):
        raise ConfigError(
            "gym.make", "config", f"expected an EnvConfig, a mapping, a preset name or a YAML path, got {config!r}"
        )
    path = resolve_config("envs", config)
    return str(path), load_yaml(path)


def _merged(data: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``data`` with ``overrides`` on top; a ``reward`` or ``faults`` mapping changes single terms."""
    data, overrides = dict(data), dict(overrides)
    for key in _NESTED:
        if dataclasses.is_dataclass(data.get(key)):
            data[key] = _flat(data[key])
        over = overrides.pop(key, None)
        if dataclasses.is_dataclass(over):
            over = _flat(over)
        if not isinstance(over, Mapping) or not isinstance(data.get(key, {}), Mapping):
            if over is not None:
                data[key] = over  # not a mapping: build() names the field and the problem
            continue
        data[key] = {**(data.get(key) or {}), **over}
    data.update(overrides)
    return data


def _build(data: Mapping[str, Any], source: str) -> EnvConfig:
    """The EnvConfig of flat options: the simulator's built as a SimConfig (its own checks), the rest around it."""
    valid = EnvConfig.option_names()
    unknown = sorted(set(data) - set(valid))
    if unknown:
        raise ConfigError(source, str(unknown[0]), f"unknown key; valid keys are: {', '.join(valid)}")
    sim = build(SimConfig, {k: v for k, v in data.items() if k in SIM_OPTIONS}, source)
    own = {k: v for k, v in data.items() if k not in SIM_OPTIONS}
    return build(EnvConfig, {**own, "sim": sim}, source)


def chassis_radius(spec: RobotSpec, sim: SimConfig) -> float:
    """The collision circle's radius [m]: ``sim.chassis_radius``, or 0 = the largest wheel distance + 3 cm.

    What :class:`~kiwi_env.sim.Simulator` builds (a test keeps the two equal), for
    checks that need it without building a simulator (the benchmark's open moves).
    """
    return sim.chassis_radius or float(np.max(np.hypot(*spec.positions.T))) + 0.03
