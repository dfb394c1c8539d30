"""Alias of :mod:`kiwi_model.config` (the robot model layer), kept so ``kiwi_env.config`` imports still work."""

from kiwi_model.config import (
    ConfigError,
    FieldError,
    build,
    config_dir,
    load_yaml,
    replace,
    require,
    resolve_config,
)

__all__ = ["ConfigError", "FieldError", "build", "config_dir", "load_yaml", "replace", "require", "resolve_config"]
