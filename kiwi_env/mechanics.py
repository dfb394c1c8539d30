"""Alias of :mod:`kiwi_model.mechanics` (the robot model layer), kept so ``kiwi_env.mechanics`` imports still work."""

from kiwi_model.mechanics import *  # noqa: F403 (an alias module: exactly the model module's public names)
from kiwi_model.mechanics import __all__  # noqa: F401
