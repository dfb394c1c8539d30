"""Seeded random robot specs: omniwheel bases nobody designed, for stress runs.

:func:`random_robot` draws one valid :class:`~kiwi_model.spec.RobotSpec` from a
numpy ``Generator`` (and nothing else, so the same generator state gives the
same robot); :func:`random_robots` draws ``count`` of them from one seed.
Every draw goes through :meth:`RobotSpec.from_mapping`, so a drawn robot
passes exactly the checks a YAML file does; a draw that fails them (a wheel
Jacobian of rank < 3, say) is drawn again.

What is drawn (uniformly unless said otherwise):

=================  ==============================================================
field              range
=================  ==============================================================
wheels             3 to 6; with 3, half are kiwi layouts (random first angle),
                   the rest irregular: contact points at random angles around
                   the centre, neighbours at least 40° apart (no gap over 150°,
                   so the centre stays well inside), each 0.15–0.35 m out,
                   drive directions tangential skewed by up to ±30°
mass               5–40 kg
yaw_inertia        m k L², k in 0.3–0.7, L the mean contact-point distance
cog                up to 35 % of the way from the centre to the support
                   polygon's edge, in a random direction
cog_height         0.05–0.35 m, capped so the robot at rest tips only above
                   0.4 g lateral acceleration (``kiwi_tall``: 0.52 g)
wheel_radius       0.03–0.08 m
wheel_inertia      1e-3 to 8e-3 kg m²
motor              max_speed 15–40 rad/s, no_load_speed 1.0–1.4 × max_speed,
                   peak force τ_p / r 0.3–1.5 × μ_s m g / n (below 1 the motors
                   bind before the grip, above it the grip binds first),
                   stall_torque 1.0–2.5 × peak_torque
ground             mu_static 0.3–1.0, mu_kinetic 0.6–1.0 × mu_static
=================  ==============================================================

:func:`spec_to_mapping` writes a spec back as a YAML-able mapping (wheels as an
explicit list) that :meth:`RobotSpec.from_mapping` turns into an equal spec.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from kiwi_model.config import ConfigError
from kiwi_model.spec import RobotSpec, convex_hull, load_solver

__all__ = ["random_robot", "random_robots", "spec_to_mapping"]

WHEEL_COUNTS = (3, 6)  # inclusive
MIN_GAP_DEG = 40.0  # [deg] between neighbouring contact points, seen from the centre
MAX_GAP_DEG = 150.0  # [deg] a gap of 180° would put the centre on the support polygon's edge
SKEW_DEG = 30.0  # [deg] largest deviation of a drive direction from the tangent
DISTANCE = (0.15, 0.35)  # [m] centre to contact point
MASS = (5.0, 40.0)  # [kg]
INERTIA_FACTOR = (0.3, 0.7)  # k in I_z = m k L^2
COG_FRACTION = 0.35  # of the way from the centre to the support polygon's edge
COG_HEIGHT = (0.05, 0.35)  # [m]
TIP_ACCEL_MIN = 0.4  # [g] lateral acceleration that tips the robot at rest, at the least
WHEEL_RADIUS = (0.03, 0.08)  # [m]
WHEEL_INERTIA = (1e-3, 8e-3)  # [kg m^2]
MAX_SPEED = (15.0, 40.0)  # [rad/s]
NO_LOAD_FACTOR = (1.0, 1.4)  # no_load_speed / max_speed
PEAK_FORCE_FACTOR = (0.3, 1.5)  # (peak_torque / r) / (mu_s m g / n)
STALL_FACTOR = (1.0, 2.5)  # stall_torque / peak_torque
MU_STATIC = (0.3, 1.0)
MU_KINETIC_FACTOR = (0.6, 1.0)  # mu_kinetic / mu_static
GRAVITY = 9.81  # [m/s^2]
_MAX_TRIES = 1000


def random_robot(rng: np.random.Generator, name: str = "") -> RobotSpec:
    """Draw one valid robot spec from ``rng`` (see the module docstring for the ranges).

    Args:
        rng: the only source of randomness; the same state gives the same spec.
        name: the spec's name (for reports).

    Raises:
        RuntimeError: no valid spec in 1000 draws (the ranges above make that practically impossible).
    """
    # Wheel count and layout kind first, once: redrawing them on a failed draw would favour the easy layouts.
    n = int(rng.integers(WHEEL_COUNTS[0], WHEEL_COUNTS[1] + 1))
    kiwi = n == 3 and bool(rng.random() < 0.5)
    for _ in range(_MAX_TRIES):
        data = _draw_mapping(rng, n, kiwi)
        if data is None:
            continue
        try:
            return RobotSpec.from_mapping(data, source="random_robot", name=name)
        except ConfigError:
            continue  # e.g. skewed drive directions with a Jacobian of rank < 3: draw again
    raise RuntimeError(f"random_robot: no valid spec in {_MAX_TRIES} draws")


def random_robots(seed: int, count: int) -> list[RobotSpec]:
    """``count`` random robots named ``rand-<seed>-<k>``.

    Robot k comes from its own stream (``SeedSequence([seed, k])``), so it is
    the same robot whatever ``count`` is.

    Args:
        seed: a non-negative integer.
        count: how many robots (>= 0).

    Raises:
        ValueError: a negative ``seed`` or ``count``.
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    return [random_robot(np.random.default_rng([seed, k]), name=f"rand-{seed}-{k}") for k in range(count)]


def spec_to_mapping(spec: RobotSpec) -> dict[str, Any]:
    """A YAML-able mapping (plain floats, lists) that :meth:`RobotSpec.from_mapping` turns into an equal spec.

    Wheels come out as an explicit list of ``{position, drive_angle_deg}``
    (a kiwi shortcut is expanded); ``name`` is included when the spec has one.
    """
    data = {f.name: _plain(getattr(spec, f.name)) for f in dataclasses.fields(spec) if f.name != "name"}
    if spec.name:
        data["name"] = spec.name
    return data


def _plain(value: Any) -> Any:
    """Dataclasses as dicts, tuples as lists, numpy scalars as Python numbers."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


# ------------------------------------------------------------------ drawing
def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


def _draw_wheels(rng: np.random.Generator, n: int, kiwi: bool) -> dict[str, Any] | list[dict[str, Any]] | None:
    """A kiwi shortcut or an explicit irregular list of ``n``; None for a layout to draw again."""
    if kiwi:
        return {"layout": "kiwi", "distance": _uniform(rng, DISTANCE), "first_angle_deg": float(rng.uniform(0, 360))}
    # Gaps of MIN_GAP plus a uniform share of the rest: uniform over the layouts that keep every gap.
    gaps = MIN_GAP_DEG + (360.0 - n * MIN_GAP_DEG) * rng.dirichlet(np.ones(n))
    if gaps.max() > MAX_GAP_DEG:
        return None
    angles = rng.uniform(0.0, 360.0) + np.cumsum(gaps) - gaps[0]
    dists = rng.uniform(*DISTANCE, size=n)
    skews = rng.uniform(-SKEW_DEG, SKEW_DEG, size=n)
    wheels = []
    for a, d, s in zip(angles, dists, skews, strict=True):
        th = math.radians(a)
        drive = (a + 90.0 + s + 180.0) % 360.0 - 180.0  # tangential (counter-clockwise), skewed
        wheels.append({"position": [float(d * math.cos(th)), float(d * math.sin(th))], "drive_angle_deg": float(drive)})
    return wheels


def _draw_mapping(rng: np.random.Generator, n: int, kiwi: bool) -> dict[str, Any] | None:
    """One candidate mapping, or None when the layout leaves no room for a CoG."""
    wheels = _draw_wheels(rng, n, kiwi)
    if wheels is None:
        return None
    mass = _uniform(rng, MASS)
    mu_s = _uniform(rng, MU_STATIC)
    radius = _uniform(rng, WHEEL_RADIUS)
    max_speed = _uniform(rng, MAX_SPEED)
    data: dict[str, Any] = {
        "mass": mass,
        "yaw_inertia": 1.0,  # set below, once the contact points are known
        "wheel_radius": radius,
        "wheel_inertia": _uniform(rng, WHEEL_INERTIA),
        "wheels": wheels,
        "motor": {"max_speed": max_speed, "no_load_speed": max_speed * _uniform(rng, NO_LOAD_FACTOR)},
        "ground": {"mu_static": mu_s, "mu_kinetic": mu_s * _uniform(rng, MU_KINETIC_FACTOR)},
        "gravity": GRAVITY,
    }
    k_inertia, k_force, k_stall = (_uniform(rng, b) for b in (INERTIA_FACTOR, PEAK_FORCE_FACTOR, STALL_FACTOR))
    cog_fraction, cog_dir, h_share = rng.uniform(0, COG_FRACTION), rng.uniform(0, 2 * math.pi), rng.random()
    # The expanded contact points (the kiwi shortcut included), from a first validation with the CoG at the centre.
    probe = {**data, "motor": {**data["motor"], "stall_torque": 1.0, "peak_torque": 1.0}}
    try:
        points = RobotSpec.from_mapping(probe, source="random_robot").positions
    except ConfigError:
        return None
    span = float(np.mean(np.hypot(points[:, 0], points[:, 1])))
    data["yaw_inertia"] = mass * k_inertia * span**2
    peak = k_force * mu_s * mass * GRAVITY / n * radius
    data["motor"].update(peak_torque=peak, stall_torque=peak * k_stall)
    u = np.array([math.cos(cog_dir), math.sin(cog_dir)])
    cog = cog_fraction * _ray_to_edge(points, u) * u
    tip = _tip_distance(points, cog)
    h_max = min(COG_HEIGHT[1], tip / TIP_ACCEL_MIN)
    if h_max < COG_HEIGHT[0]:
        return None
    data["cog"] = [float(cog[0]), float(cog[1])]
    data["cog_height"] = COG_HEIGHT[0] + h_share * (h_max - COG_HEIGHT[0])
    return data


def _ray_to_edge(points: np.ndarray, u: np.ndarray) -> float:
    """Distance from the centre (strictly inside the hull) to the hull's edge along the unit vector ``u``."""
    hull = convex_hull(points)  # counter-clockwise: the outward normal of a→b is (e_y, −e_x)
    normals, offsets = [], []
    for a, b in zip(hull, hull[1:] + hull[:1], strict=True):
        e = np.subtract(b, a)
        nrm = np.array([e[1], -e[0]]) / math.hypot(e[0], e[1])
        normals.append(nrm)
        offsets.append(float(nrm @ np.asarray(a)))
    along = np.array(normals) @ u
    return float(np.min(np.array(offsets)[along > 1e-12] / along[along > 1e-12]))


def _tip_distance(points: np.ndarray, cog: np.ndarray) -> float:
    """D [m] such that the robot at rest tips at a lateral acceleration of g D / h (MODEL.md's loads).

    N = P (m g, −h m a_x, −h m a_y) with P the minimum-norm solver; wheel i
    unloads first along its own row, at |a| = g P_i0 / (h |P_i,1:|). Negative
    when some wheel carries a negative static load (possible for n > 3).
    """
    P = load_solver(points, cog)
    return float(np.min(P[:, 0] / np.linalg.norm(P[:, 1:], axis=1)))
