"""Alias of :mod:`kiwi_model.generate` (the robot model layer), kept so ``kiwi_env.generate`` imports still work."""

from kiwi_model.generate import *  # noqa: F403 (an alias module: exactly the model module's public names)
from kiwi_model.generate import __all__  # noqa: F401
