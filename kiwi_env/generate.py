"""Alias of :mod:`kiwi_model.generate` (the robot model layer), kept so ``kiwi_env.generate`` imports still work."""

from kiwi_model.generate import (
    random_robot,
    random_robots,
    spec_to_mapping,
)

__all__ = ["random_robot", "random_robots", "spec_to_mapping"]
