"""What the envs check and map at their edges: gym.make's keywords, the action, a reserve in the observation."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from kiwi_env.env_config import EnvConfig
from kiwi_model.config import ConfigError

__all__ = ["Scenario", "check_option_names", "checked_action", "clip01"]


class Scenario(NamedTuple):
    """An episode's start and goal, world frame."""

    start: tuple[float, float, float]  # (x, y, θ) of the body origin [m, m, rad]
    goal: tuple[float, float]  # [m]


def check_option_names(options: Mapping[str, Any]) -> None:
    """A typo among gym.make's keywords: list the env's own arguments too, not only the options."""
    unknown = sorted(set(options) - set(EnvConfig.option_names()))
    if unknown:
        keys = sorted({"config", "render_mode", "robot", "shield", "shield_params", *EnvConfig.option_names()})
        raise ConfigError("gym.make", unknown[0], f"unknown key; valid keys are: {', '.join(keys)}")


def checked_action(action: np.ndarray) -> list[float]:
    """The action as three finite floats clipped to [-1, 1] (what np.clip gives); ValueError otherwise."""
    if isinstance(action, np.ndarray) and action.dtype.kind == "f" and action.shape == (3,):
        values = action.tolist()  # a float array's entries, exactly, as Python floats
    else:
        try:
            a = np.asarray(action)
            if a.dtype.kind not in "biufO":  # complex would lose its imaginary part silently; text never converts
                raise TypeError
            a = a.astype(float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be real numbers of shape (3,), got {action!r}") from None
        if a.shape != (3,):
            raise ValueError(f"action must have shape (3,), got {a.shape}")
        values = a.tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"action must be finite, got {values} (NaN or inf)")
    return [1.0 if v > 1.0 else (-1.0 if v < -1.0 else v) for v in values]


def clip01(x: float, top: float = 10.0) -> float:
    """A reserve (0..inf) mapped to [0, 1] for the observation."""
    if not math.isfinite(x):
        return 1.0 if x > 0 else 0.0
    return min(max(x, 0.0), top) / top
