"""The policy network's SB3 arguments and its goal features, built lazily so importing needs no torch.

Saved models refer to the features class as ``agents.train.GoalFeatures``
(SB3 pickles ``policy_kwargs`` by reference), so the class is built once and
carries that module name; :mod:`agents.train` hands out this same object.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym

from agents.train.config import PolicyKwargs

__all__ = ["PICKLED_MODULE", "goal_features_class", "sb3_policy_kwargs"]

#: the module saved models name for :class:`GoalFeatures` (the shipped policies' pickles).
PICKLED_MODULE = "agents.train"


@functools.cache
def goal_features_class() -> type:
    """Build :class:`GoalFeatures` on first use (torch is the train extra); later calls return the same class."""
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class _GoalFeatures(BaseFeaturesExtractor):
        """The observation plus tanh(k g) of the goal vector g at scales ``SCALES``.

        The goal arrives divided by the arena diagonal (8.5 m), so the 5 cm
        success radius is 0.006 of an input: too fine for a small MLP to see.
        tanh(50 g) resolves centimetres near the goal and saturates far away.
        """

        SCALES = (5.0, 50.0)

        def __init__(self, observation_space: gym.spaces.Box) -> None:
            n = int(observation_space.shape[0])
            super().__init__(observation_space, features_dim=n + 2 * len(self.SCALES))

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            g = obs[:, :2]
            return torch.cat([obs, *(torch.tanh(k * g) for k in self.SCALES)], dim=1)

    _GoalFeatures.__name__ = _GoalFeatures.__qualname__ = "GoalFeatures"
    _GoalFeatures.__module__ = PICKLED_MODULE
    return _GoalFeatures


def sb3_policy_kwargs(pk: PolicyKwargs) -> dict[str, Any]:
    """SB3's ``policy_kwargs`` for the network ``pk`` describes."""
    import torch

    kwargs: dict[str, Any] = {
        "net_arch": {"pi": list(pk.net_arch), "vf": list(pk.net_arch)},
        "activation_fn": {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk.activation_fn],
        "log_std_init": pk.log_std_init,
        "ortho_init": pk.ortho_init,
    }
    if pk.goal_features:
        kwargs["features_extractor_class"] = goal_features_class()
    return kwargs
