"""A trained policy's deterministic action for one observation, without SB3's per-call overhead.

``policy.predict(obs, deterministic=True)`` switches every module to eval
mode, builds a Normal distribution and takes its mode on every call: about
1 ms a step here, for a network whose forward pass is a small part of it.
For a Gaussian actor-critic policy with a box action space and no squashing,
the deterministic action is the action head's output clipped to the space;
:class:`DeterministicActor` runs those same modules on the same tensors, so
the floats are the same (it checks that against ``predict`` on random
observations when it is built, and otherwise, or for any other policy,
calls ``predict``).
"""

from __future__ import annotations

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
        self.lean = _supports_lean(self.policy)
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
        from stable_baselines3.common.policies import BasePolicy

        p = self.policy
        x = np.array(obs)
        single = x.shape == p.observation_space.shape
        x = x.reshape((-1, *p.observation_space.shape))
        with torch.no_grad():
            features = BasePolicy.extract_features(p, torch.as_tensor(x, device=p.device), p.pi_features_extractor)
            mean = p.action_net(p.mlp_extractor.forward_actor(features))
        actions = mean.cpu().numpy().reshape((-1, *p.action_space.shape))
        actions = np.clip(actions, p.action_space.low, p.action_space.high)
        return actions.squeeze(axis=0) if single else actions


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
