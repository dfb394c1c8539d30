"""kiwi_env: omniwheel (kiwi-drive) robot spec, mechanics, pymunk simulator and Gymnasium envs."""

from kiwi_env.config import ConfigError
from kiwi_env.spec import RobotSpec, load_robot, robot_presets

__all__ = ["ConfigError", "RobotSpec", "load_robot", "robot_presets"]
__version__ = "0.1.0"

import gymnasium as _gym

for _id, _cls in (("KiwiDrive-v0", "KiwiDriveEnv"), ("KiwiDriveObstacles-v0", "KiwiDriveObstaclesEnv")):
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point=f"kiwi_env.envs:{_cls}", max_episode_steps=1000)
