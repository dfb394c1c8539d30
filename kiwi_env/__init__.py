"""kiwi_env: the pymunk simulator and the Gymnasium envs of omniwheel (kiwi-drive) robots.

The robot model (spec, mechanics, config loading) lives in :mod:`kiwi_model`;
``kiwi_env.spec``, ``kiwi_env.mechanics``, ``kiwi_env.config`` and
``kiwi_env.generate`` are aliases of its modules.
"""

from kiwi_model import ConfigError, RobotSpec, load_robot, robot_presets

__all__ = ["ConfigError", "RobotSpec", "load_robot", "robot_presets"]
__version__ = "0.1.0"

import gymnasium as _gym

# No fixed max_episode_steps: the env truncates at its own time_limit (a registered TimeLimit
# of 1000 steps cut gym.make(..., time_limit=60) or control_dt=0.01 short), and its
# env.spec.max_episode_steps reports time_limit / control_dt.
for _id, _cls in (("KiwiDrive-v0", "KiwiDriveEnv"), ("KiwiDriveObstacles-v0", "KiwiDriveObstaclesEnv")):
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point=f"kiwi_env.envs:{_cls}")
