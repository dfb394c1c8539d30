"""Alias of :mod:`kiwi_model.spec` (the robot model layer), kept so ``kiwi_env.spec`` imports still work."""

from kiwi_model.spec import (
    GroundSpec,
    MotorSpec,
    RobotSpec,
    Wheel,
    load_robot,
    robot_presets,
)

__all__ = ["GroundSpec", "MotorSpec", "RobotSpec", "Wheel", "load_robot", "robot_presets"]
