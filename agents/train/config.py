"""The training config: PPO's hyper-parameters and the loop's, strictly from YAML (``configs/train/*.yaml``)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from kiwi_model.config import build, load_yaml, require, resolve_config

__all__ = ["PolicyKwargs", "TrainConfig", "load_train_config"]


@dataclass(frozen=True)
class PolicyKwargs:
    """The policy network (rl-zoo3's ``policy_kwargs``, as a mapping, never an eval'd string).

    Attributes:
        net_arch: hidden layer sizes, shared by the actor and the critic's separate nets.
        activation_fn: ``tanh`` or ``relu``.
        log_std_init: initial log standard deviation of the Gaussian actions.
        ortho_init: orthogonal initialisation (SB3's default).
        goal_features: append :class:`GoalFeatures` (the goal vector at finer
            scales) so the 5 cm tolerance is visible to the network.
    """

    net_arch: tuple[int, ...] = (64, 64)
    activation_fn: Literal["tanh", "relu"] = "tanh"
    log_std_init: float = -0.5
    ortho_init: bool = True
    goal_features: bool = True

    def __post_init__(self) -> None:
        require(len(self.net_arch) > 0 and all(n > 0 for n in self.net_arch), "net_arch", "need positive layer sizes")


@dataclass(frozen=True)
class TrainConfig:
    """PPO hyper-parameters and the training loop (``configs/train/*.yaml``).

    The defaults are the shipped ``configs/train/ppo.yaml`` (a test keeps them equal).

    Attributes:
        n_timesteps: default training length [env steps] (``--timesteps`` overrides).
        policy: SB3 policy name.
        n_envs: environments in the DummyVecEnv.
        n_steps: rollout length per env.
        batch_size: minibatch size.
        n_epochs: passes over each rollout.
        learning_rate: Adam step size (initial value if ``lr_schedule`` is linear).
        lr_schedule: ``constant`` or ``linear`` (to 0 at the end).
        gamma: discount per control step.
        gae_lambda: GAE λ.
        clip_range: PPO clip ε.
        ent_coef: entropy bonus.
        vf_coef: value loss weight.
        max_grad_norm: gradient clipping.
        target_kl: early stop of an update's epochs (null: off).
        policy_kwargs: the network.
        reward: :class:`kiwi_env.envs.RewardWeights` overrides for the training envs.
        env_options: other ``gym.make`` options for the training envs (not evaluation).
        shield_params: parameters for the shield (e.g. reserve margins).
        eval_freq: evaluate every this many env steps (0: only at the end).
        eval_episodes: seeded evaluation episodes each time.
        checkpoint_freq: save a checkpoint every this many env steps (0: off).
        torch_threads: ``torch.set_num_threads`` (1 is fastest for small MLPs on small machines).
    """

    n_timesteps: int = 300_000
    policy: str = "MlpPolicy"
    n_envs: int = 8
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    lr_schedule: Literal["constant", "linear"] = "linear"
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    policy_kwargs: PolicyKwargs = field(default_factory=PolicyKwargs)
    reward: dict[str, float] = field(default_factory=dict)
    env_options: dict[str, Any] = field(default_factory=dict)
    shield_params: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 50_000
    eval_episodes: int = 20
    checkpoint_freq: int = 100_000
    torch_threads: int = 1

    def __post_init__(self) -> None:
        for name in ("n_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs", "eval_episodes", "torch_threads"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        require(self.learning_rate > 0, "learning_rate", f"must be > 0, got {self.learning_rate}")
        require(0 < self.gamma <= 1, "gamma", f"must be in (0, 1], got {self.gamma}")
        require(0 < self.gae_lambda <= 1, "gae_lambda", f"must be in (0, 1], got {self.gae_lambda}")
        require(self.clip_range > 0, "clip_range", f"must be > 0, got {self.clip_range}")
        require(self.eval_freq >= 0, "eval_freq", f"must be >= 0, got {self.eval_freq}")
        require(self.checkpoint_freq >= 0, "checkpoint_freq", f"must be >= 0, got {self.checkpoint_freq}")
        require(
            (self.n_envs * self.n_steps) % self.batch_size == 0,
            "batch_size",
            f"must divide n_envs * n_steps = {self.n_envs * self.n_steps}, got {self.batch_size}",
        )
        from kiwi_env.envs import EnvConfig, RewardWeights

        for key in self.reward:
            require(
                key in RewardWeights.__dataclass_fields__,
                f"reward.{key}",
                f"unknown reward term; valid: {', '.join(RewardWeights.__dataclass_fields__)}",
            )
        for key in self.env_options:
            require(
                key in EnvConfig.option_names() and key != "reward",
                f"env_options.{key}",
                f"unknown env option; valid: {', '.join(k for k in EnvConfig.option_names() if k != 'reward')}",
            )

    @property
    def rollout_size(self) -> int:
        """Env steps per PPO update."""
        return self.n_envs * self.n_steps

    @classmethod
    def load(cls, path: str | Path | None = None) -> TrainConfig:
        """From a preset name or YAML path (default ``configs/train/ppo.yaml``)."""
        p = resolve_config("train", path or "ppo")
        return build(cls, load_yaml(p), str(p))

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists for tuples), for YAML/JSON."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


def load_train_config(path: str | Path | None) -> TrainConfig:
    """A :class:`TrainConfig` from a preset/YAML, tolerating the informational ``run`` block of a saved config."""
    p = resolve_config("train", path or "ppo")
    data = load_yaml(p)
    data.pop("run", None)
    return build(TrainConfig, data, str(p))
