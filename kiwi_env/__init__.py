"""kiwi_env: omniwheel (kiwi-drive) robot spec, mechanics, pymunk simulator and Gymnasium envs."""

from kiwi_env.config import ConfigError
from kiwi_env.spec import RobotSpec, load_robot, robot_presets

__all__ = ["ConfigError", "RobotSpec", "load_robot", "robot_presets"]
__version__ = "0.1.0"
