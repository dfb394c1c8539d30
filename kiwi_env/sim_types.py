"""The simulator's settings and its per-step report (plain data, no pymunk)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from kiwi_model.config import ConfigError, build, require

__all__ = ["GripPatch", "SimConfig", "StepReport", "load_sim_config"]


@dataclass(frozen=True)
class SimConfig:
    """Simulator settings (SI units); validated on construction and by :func:`load_sim_config`.

    Attributes:
        control_dt: control period T [s] (50 Hz, like ``cmd_vel``).
        sim_dt: physics substep [s]; must divide ``control_dt`` a whole number of times.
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
        require(self.sim_dt > 0, "sim_dt", f"must be > 0 s, got {self.sim_dt}")
        ratio = self.control_dt / self.sim_dt
        # Relative: the division's rounding error grows with the ratio (0.3 / 0.1 is 2.9999999999999996).
        require(
            round(ratio) >= 1 and abs(ratio - round(ratio)) < 1e-9 * ratio,
            "sim_dt",
            f"must divide control_dt ({self.control_dt} s) a whole number of times, got {self.sim_dt} s "
            f"(ratio {ratio:.6g})",
        )
        w, h = self.arena_size
        require(w > 0 and h > 0, "arena_size", f"each side must be > 0 m, got {self.arena_size}")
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
        mu_scale: factor on μ_s and μ_k inside the patch, in [0, 1]: a patch only
            lowers the grip (the simulator takes the smallest scale under a wheel,
            starting from 1, so a larger one would be silently ignored).
    """

    x: float
    y: float
    radius: float
    mu_scale: float

    def __post_init__(self) -> None:
        require(self.radius > 0, "radius", f"must be > 0 m, got {self.radius}")
        require(0 <= self.mu_scale <= 1, "mu_scale", f"need 0 <= mu_scale <= 1 (a low-grip patch), got {self.mu_scale}")


@dataclass(slots=True)
class StepReport:
    """What happened over one control step (true state beside what the robot's sensors see).

    A plain slotted dataclass: one is built every step, and a frozen one takes several times longer to build.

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
