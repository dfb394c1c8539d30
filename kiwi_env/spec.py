"""Alias of :mod:`kiwi_model.spec` (the robot model layer), kept so ``kiwi_env.spec`` imports still work."""

from kiwi_model.spec import *  # noqa: F403 (an alias module: exactly the model module's public names)
from kiwi_model.spec import __all__  # noqa: F401
