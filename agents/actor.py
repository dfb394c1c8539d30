"""A trained policy's deterministic action for one observation, without SB3's per-call overhead.

``policy.predict(obs, deterministic=True)`` switches every module to eval
mode, builds a Normal distribution and takes its mode on every call: about
1 ms a step here, for a network whose forward pass is a small part of it.
For a Gaussian actor-critic policy with a box action space and no squashing,
the deterministic action is the action head's output clipped to the space;
:class:`DeterministicActor` runs those same modules on the same tensors, so
the floats are the same (it checks that against ``predict`` on random
observations when it is built, and otherwise, or for any other policy,
calls ``predict``). It calls each module's ``forward`` in turn, under
``torch.inference_mode``, instead of ``module(x)``: the hook machinery of
``nn.Module.__call__`` costs more than a 64-unit layer's arithmetic (a
policy with hooks registered takes ``predict``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["DeterministicActor"]

#: Random observations the lean path is checked on against ``predict`` when it is built.
_CHECKS = 8


class DeterministicActor:
    """``policy.predict(obs, deterministic=True)[0]``, computed the short way when that gives the same floats.

    Args:
        policy: an SB3 policy (or a model with ``.policy``), in eval mode.

    Attributes:
        lean: whether the short path runs (False: every call goes through ``predict``).
    """

    def __init__(self, policy: Any) -> None:
        self.policy = getattr(policy, "policy", policy)
        self._layers = _actor_layers(self.policy) if _supports_lean(self.policy) else None
        self.lean = self._layers is not None
        if self.lean:
            self.policy.set_training_mode(False)
            space = self.policy.observation_space
            rng = np.random.default_rng(0)
            for _ in range(_CHECKS):
                obs = rng.uniform(np.maximum(space.low, -10.0), np.minimum(space.high, 10.0)).astype(space.dtype)
                theirs, _ = self.policy.predict(obs, deterministic=True)
                if not np.array_equal(theirs, self._lean(obs)):
                    self.lean = False
                    break

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one observation (or a batch), as ``predict`` returns it."""
        if self.lean:
            return self._lean(obs)
        action, _ = self.policy.predict(obs, deterministic=True)
        return action

    def _lean(self, obs: np.ndarray) -> np.ndarray:
        import torch

        p = self.policy
        x = np.asarray(obs, dtype=np.float32)  # preprocess_obs's .float() for a Box space: the same rounding
        single = x.shape == p.observation_space.shape
        with torch.inference_mode():
            t = torch.from_numpy(x.reshape((-1, *p.observation_space.shape)))
            for forward in self._layers or ():
                t = forward(t)
            actions = t.numpy().reshape((-1, *p.action_space.shape))
        actions = np.minimum(np.maximum(actions, p.action_space.low), p.action_space.high)  # np.clip's floats
        return actions.squeeze(axis=0) if single else actions


def _actor_layers(policy: Any) -> list[Callable[..., Any]] | None:
    """The forward functions ``predict``'s mean action runs through, in order; None if not plain modules.

    Features extractor, the actor half of SB3's ``MlpExtractor`` (a Sequential,
    flattened), the action head. Anything else (a custom extractor
    class for the MLP, hooks on a module, a non-CPU device) returns None.
    """
    import torch
    from stable_baselines3.common.torch_layers import MlpExtractor

    if type(policy.mlp_extractor) is not MlpExtractor or str(policy.device) != "cpu":
        return None
    modules = [policy.pi_features_extractor]
    for part in (policy.mlp_extractor.policy_net, policy.action_net):
        modules += list(part) if isinstance(part, torch.nn.Sequential) else [part]
    hooked = any(m._forward_hooks or m._forward_pre_hooks for top in modules for m in top.modules())
    if hooked or torch.nn.modules.module._global_forward_hooks or torch.nn.modules.module._global_forward_pre_hooks:
        return None
    return [m.forward for m in modules]


def _supports_lean(policy: Any) -> bool:
    """An actor-critic policy with a diagonal Gaussian head, box spaces and no squashing."""
    try:
        from gymnasium import spaces
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.policies import ActorCriticPolicy
    except ImportError:  # pragma: no cover - the train extra is what gives a policy at all
        return False
    return (
        isinstance(policy, ActorCriticPolicy)
        and isinstance(policy.action_dist, DiagGaussianDistribution)
        and isinstance(policy.action_space, spaces.Box)
        and isinstance(policy.observation_space, spaces.Box)
        and not policy.squash_output
    )
