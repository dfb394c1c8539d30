"""Alias of :mod:`kiwi_model.config` (the robot model layer), kept so ``kiwi_env.config`` imports still work."""

from kiwi_model.config import *  # noqa: F403 (an alias module: exactly the model module's public names)
from kiwi_model.config import __all__  # noqa: F401
