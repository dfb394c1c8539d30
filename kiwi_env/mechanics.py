"""Alias of :mod:`kiwi_model.mechanics` (the robot model layer), kept so ``kiwi_env.mechanics`` imports still work."""

from kiwi_model.mechanics import (
    AffineTerms,
    LinearMaps,
    affine_terms,
    cog_acceleration,
    linear_maps,
    matvec,
    torque_bounds,
    twist_from_wheel_speeds,
    velocity_accel,
    wheel_forces,
    wheel_loads,
    wheel_speeds,
    wheel_torques,
)

__all__ = [
    "AffineTerms",
    "LinearMaps",
    "affine_terms",
    "cog_acceleration",
    "linear_maps",
    "matvec",
    "torque_bounds",
    "twist_from_wheel_speeds",
    "velocity_accel",
    "wheel_forces",
    "wheel_loads",
    "wheel_speeds",
    "wheel_torques",
]
