"""The robot spec: a frozen, validated description of an omniwheel base.

Loaded from YAML (``configs/robots/*.yaml``) exactly as the physics contract
(MODEL.md) lists the fields. Derived matrices (wheel Jacobian, the
pseudo-inverses that solve traction forces and normal loads) are cached
properties, never second fields that could disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from kiwi_model.config import ConfigError, FieldError, build, load_yaml, require, resolve_config

__all__ = [
    "MAX_WHEELS",
    "GroundSpec",
    "MotorSpec",
    "RobotSpec",
    "Wheel",
    "convex_hull",
    "load_robot",
    "load_solver",
    "robot_presets",
]

#: The most wheels a spec may have: every simulator step and shield call grows with the
#: wheel count, so a typo'd list of hundreds would crawl instead of failing, and no
#: omniwheel base comes near it (kiwi drives have 3, square bases 4).
MAX_WHEELS = 12


@dataclass(frozen=True)
class MotorSpec:
    """Wheel motor, all values at the wheel shaft.

    Attributes:
        max_speed: highest wheel-speed setpoint Ω_max [rad/s].
        no_load_speed: Ω_0, where the torque–speed line reaches zero [rad/s].
        stall_torque: τ_s, torque–speed line at zero speed [N m].
        peak_torque: τ_p, current limit [N m].
    """

    max_speed: float
    no_load_speed: float
    stall_torque: float
    peak_torque: float

    def __post_init__(self) -> None:
        require(self.max_speed > 0, "max_speed", f"must be > 0 rad/s, got {self.max_speed}")
        require(
            self.no_load_speed >= self.max_speed,
            "no_load_speed",
            f"must be >= max_speed ({self.max_speed} rad/s), got {self.no_load_speed}",
        )
        require(self.stall_torque > 0, "stall_torque", f"must be > 0 N m, got {self.stall_torque}")
        require(self.peak_torque > 0, "peak_torque", f"must be > 0 N m, got {self.peak_torque}")


@dataclass(frozen=True)
class GroundSpec:
    """Wheel–floor Coulomb friction.

    Attributes:
        mu_static: μ_s, the most the contact can hold before it slides (> 0).
        mu_kinetic: μ_k, once sliding (0 < μ_k <= μ_s).
    """

    mu_static: float
    mu_kinetic: float

    def __post_init__(self) -> None:
        require(self.mu_static > 0, "mu_static", f"must be > 0, got {self.mu_static}")
        require(
            0 < self.mu_kinetic <= self.mu_static,
            "mu_kinetic",
            f"must satisfy 0 < mu_kinetic <= mu_static ({self.mu_static}), got {self.mu_kinetic}",
        )


@dataclass(frozen=True)
class Wheel:
    """One omniwheel.

    Attributes:
        position: contact point p_i in the body frame [m].
        drive_angle_deg: β, the drive direction d_i = (cos β, sin β) [deg]: the
            way the rim pushes the robot when the wheel spins positive.
    """

    position: tuple[float, float]
    drive_angle_deg: float

    @property
    def direction(self) -> tuple[float, float]:
        """Unit drive direction d_i in the body frame."""
        b = math.radians(self.drive_angle_deg)
        return (math.cos(b), math.sin(b))


def _kiwi_wheels(data: dict[str, Any], source: str) -> tuple[Wheel, ...]:
    """Expand the ``{layout: kiwi, distance: L, first_angle_deg: θ0}`` shortcut."""
    allowed = {"layout", "distance", "first_angle_deg"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(source, f"wheels.{unknown[0]}", f"unknown key; valid keys are: {', '.join(sorted(allowed))}")
    if data.get("layout") != "kiwi":
        raise ConfigError(source, "wheels.layout", f"got {data.get('layout')!r}; the only layout is: kiwi")
    if "distance" not in data:
        raise ConfigError(source, "wheels.distance", "required key is missing")
    dist, theta0 = data["distance"], data.get("first_angle_deg", 0.0)
    for name, v in (("distance", dist), ("first_angle_deg", theta0)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ConfigError(source, f"wheels.{name}", f"expected a finite number, got {v!r}")
    if dist <= 0:
        raise ConfigError(source, "wheels.distance", f"must be > 0 m, got {dist}")
    wheels = []
    for i in range(3):
        th = math.radians(theta0 + 120.0 * i)
        # d_i = (-sin θ_i, cos θ_i) is the direction at θ_i + 90°.
        wheels.append(Wheel((dist * math.cos(th), dist * math.sin(th)), theta0 + 120.0 * i + 90.0))
    return tuple(wheels)


def _parse_wheels(raw: Any, source: str) -> tuple[Wheel, ...]:
    if isinstance(raw, dict):
        return _kiwi_wheels(raw, source)
    if not isinstance(raw, list | tuple):
        raise ConfigError(source, "wheels", "expected a list of wheels or {layout: kiwi, distance, first_angle_deg}")
    wheels = []
    for i, w in enumerate(raw):
        if isinstance(w, Wheel):
            wheels.append(w)
        else:
            wheels.append(build(Wheel, w, source, prefix=f"wheels[{i}]."))
    return tuple(wheels)


def convex_hull(points: np.ndarray) -> list[tuple[float, float]]:
    """Counter-clockwise convex hull (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in points})

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    upper: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _strictly_inside_hull(points: np.ndarray, c: np.ndarray) -> bool:
    """True when ``c`` lies strictly inside the convex hull of ``points`` (2-D)."""
    hull = convex_hull(points)
    if len(hull) < 3:
        return False
    for k, a in enumerate(hull):
        b = hull[(k + 1) % len(hull)]
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if cross / max(math.hypot(b[0] - a[0], b[1] - a[1]), 1e-12) <= 1e-9:
            return False
    return True


def load_solver(positions: np.ndarray, cog: np.ndarray) -> np.ndarray:
    """Minimum-norm solver of MODEL.md's load-transfer equations, shape (n, 3).

    Columns multiply (m g, −h m a_x, −h m a_y): N = P (m g, −h m a_x, −h m a_y).
    """
    rel = np.asarray(positions) - np.asarray(cog)
    return np.linalg.pinv(np.vstack([np.ones(len(rel)), rel[:, 0], rel[:, 1]]))


@dataclass(frozen=True)
class RobotSpec:
    """An omniwheel robot, as MODEL.md's table defines it (SI units).

    Attributes:
        mass: total mass m [kg].
        yaw_inertia: I_z about the CoG [kg m^2].
        wheel_radius: r [m].
        wheel_inertia: J_w, wheel plus reflected rotor about the axle [kg m^2].
        wheels: contact points and drive directions (3 <= n <= MAX_WHEELS).
        motor: the wheel motors (all identical).
        ground: wheel–floor friction.
        cog: CoG (c_x, c_y) in the body frame [m].
        cog_height: h, CoG height above the floor [m].
        gravity: g [m/s^2].
        name: preset name or file stem, for reports: a label, never a path (where it
            names a file, :func:`kiwi_model.config.file_label` makes it safe).
    """

    mass: float
    yaw_inertia: float
    wheel_radius: float
    wheel_inertia: float
    wheels: tuple[Wheel, ...]
    motor: MotorSpec
    ground: GroundSpec
    cog: tuple[float, float] = (0.0, 0.0)
    cog_height: float = 0.0
    gravity: float = 9.81
    name: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        require(self.mass > 0, "mass", f"must be > 0 kg, got {self.mass}")
        require(self.yaw_inertia > 0, "yaw_inertia", f"must be > 0 kg m^2, got {self.yaw_inertia}")
        require(self.cog_height >= 0, "cog_height", f"must be >= 0 m, got {self.cog_height}")
        require(self.gravity > 0, "gravity", f"must be > 0 m/s^2, got {self.gravity}")
        require(self.wheel_radius > 0, "wheel_radius", f"must be > 0 m, got {self.wheel_radius}")
        require(self.wheel_inertia >= 0, "wheel_inertia", f"must be >= 0 kg m^2, got {self.wheel_inertia}")
        require(len(self.wheels) >= 3, "wheels", f"need at least 3 wheels, got {len(self.wheels)}")
        require(len(self.wheels) <= MAX_WHEELS, "wheels", f"at most {MAX_WHEELS} wheels, got {len(self.wheels)}")
        require(self.name.isprintable(), "name", f"must be printable text (a label), got {self.name!r}")
        # Each value may be finite while the model's products are not (mass 1e308 weighs inf N).
        require(
            math.isfinite(self.weight),
            "mass",
            f"mass × gravity = {self.mass:g} kg × {self.gravity:g} m/s^2 overflows a float; give a realistic mass",
        )
        require(
            math.isfinite(self.motor.peak_torque / self.wheel_radius),
            "wheel_radius",
            f"peak_torque / wheel_radius = {self.motor.peak_torque:g} N m / {self.wheel_radius:g} m overflows a float",
        )
        rank = np.linalg.matrix_rank(self.jacobian, tol=1e-9)
        require(
            rank == 3,
            "wheels",
            f"wheel Jacobian has rank {rank}, needs 3: these drive directions cannot produce every twist",
        )
        require(
            _strictly_inside_hull(self.positions, np.asarray(self.cog)),
            "cog",
            f"CoG {self.cog} must lie strictly inside the wheels' support polygon (the robot would fall over)",
        )

    # ------------------------------------------------------------------ derived
    @property
    def n_wheels(self) -> int:
        """Number of wheels n."""
        return len(self.wheels)

    @cached_property
    def positions(self) -> np.ndarray:
        """Contact points p_i, shape (n, 2) [m]."""
        return np.array([w.position for w in self.wheels], dtype=float)

    @cached_property
    def directions(self) -> np.ndarray:
        """Unit drive directions d_i, shape (n, 2)."""
        return np.array([w.direction for w in self.wheels], dtype=float)

    @cached_property
    def jacobian(self) -> np.ndarray:
        """Wheel Jacobian J, shape (n, 3): rim speeds u = J q [m/s]."""
        p, d = self.positions, self.directions
        return np.column_stack([d[:, 0], d[:, 1], p[:, 0] * d[:, 1] - p[:, 1] * d[:, 0]])

    @cached_property
    def jacobian_pinv(self) -> np.ndarray:
        """Least-squares inverse of J, shape (3, n): twist from rim speeds."""
        return np.linalg.pinv(self.jacobian)

    @cached_property
    def force_matrix(self) -> np.ndarray:
        """A, shape (3, n): Σ F_i d_i and Σ ((p_i − c) × d_i) F_i."""
        p = self.positions - np.asarray(self.cog)
        d = self.directions
        return np.vstack([d[:, 0], d[:, 1], p[:, 0] * d[:, 1] - p[:, 1] * d[:, 0]])

    @cached_property
    def force_pinv(self) -> np.ndarray:
        """Minimum-norm solver of A F = (m a_x, m a_y, I_z α), shape (n, 3)."""
        return np.linalg.pinv(self.force_matrix)

    @cached_property
    def load_pinv(self) -> np.ndarray:
        """Minimum-norm solver of the load-transfer equations, shape (n, 3).

        Columns multiply (m g, −h m a_x, −h m a_y).
        """
        return load_solver(self.positions, np.asarray(self.cog))

    @property
    def weight(self) -> float:
        """m g [N]."""
        return self.mass * self.gravity

    # -------------------------------------------------------------- loading
    @classmethod
    def from_mapping(cls, data: dict[str, Any], source: str = "", name: str = "") -> RobotSpec:
        """Build a spec from a YAML-style mapping, strictly.

        Raises:
            ConfigError: naming ``source`` and the field.
        """
        if not isinstance(data, dict):
            raise ConfigError(source, "", f"expected a mapping, got {type(data).__name__}")
        data = dict(data)
        if "wheels" not in data:
            raise ConfigError(source, "wheels", "required key is missing")
        data["wheels"] = _parse_wheels(data["wheels"], source)
        data.setdefault("name", name)
        try:
            return build(cls, data, source)
        except FieldError as exc:  # pragma: no cover - build converts these
            raise ConfigError(source, exc.field, exc.problem) from None


def robot_presets() -> list[str]:
    """Names of the robot presets shipped in ``configs/robots/``."""
    from kiwi_model.config import config_dir

    return sorted(p.stem for p in (config_dir() / "robots").glob("*.yaml"))


def load_robot(robot: str | Path | RobotSpec) -> RobotSpec:
    """Load a robot spec from a preset name, a YAML path, or pass a spec through.

    Examples:
        >>> load_robot("kiwi_tall").mass
        20.0

    Raises:
        ConfigError: unknown preset (the message lists them), missing file, bad YAML
            or an invalid field (the message names file and field).
    """
    if isinstance(robot, RobotSpec):
        return robot
    if not isinstance(robot, str | Path):
        raise ConfigError("robot", "", f"expected a preset name, a path or a RobotSpec, got {robot!r}")
    path = resolve_config("robots", robot)
    return RobotSpec.from_mapping(load_yaml(path), source=str(path), name=path.stem)
