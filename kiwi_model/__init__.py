"""kiwi_model: the robot model layer (spec, mechanics, config loading), numpy and PyYAML only.

Everything above it (``shields``, ``kiwi_env``, ``agents``) builds on these
pure functions of (spec, state); nothing here knows about pymunk or
Gymnasium, so a real robot's controller can use the shields with only this
package and ``shields`` installed.
"""

from kiwi_model.config import ConfigError
from kiwi_model.spec import RobotSpec, load_robot, robot_presets

__all__ = ["ConfigError", "RobotSpec", "load_robot", "robot_presets"]
