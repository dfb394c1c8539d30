"""The training config: PPO's hyper-parameters and the loop's, strictly from YAML (``configs/train/*.yaml``).

:func:`rl_zoo3_yaml` writes the same config in rl-zoo3's own format
(``configs/train/rl_zoo3/ppo.yml``), so ``python -m rl_zoo3.train`` trains the
network ``kiwi train`` trains.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from agents.choices import ENV_IDS
from kiwi_model.config import build, file_label, load_yaml, require, resolve_config

__all__ = [
    "ZOO_CONVERTED",
    "ZOO_FLAGS",
    "ZOO_SAME_NAMES",
    "PolicyKwargs",
    "TrainConfig",
    "default_out",
    "load_train_config",
    "rl_zoo3_flags",
    "rl_zoo3_hyperparams",
    "rl_zoo3_yaml",
]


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


# rl-zoo3 (`python -m rl_zoo3.train`) reads a YAML of SB3 arguments keyed by env id; the
# loop settings are its command-line flags. Every TrainConfig field is in one of the three
# groups below (a test checks it), so a new field cannot be silently left out.

#: fields rl-zoo3 reads under the same name and meaning (SB3's PPO arguments, the run length).
ZOO_SAME_NAMES: tuple[str, ...] = (
    "n_timesteps",
    "policy",
    "n_envs",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "target_kl",
)
#: fields rl-zoo3 takes as ``rl_zoo3.train`` flags (0, "off" here, is -1 there).
ZOO_FLAGS: dict[str, str] = {
    "eval_freq": "--eval-freq",
    "eval_episodes": "--eval-episodes",
    "checkpoint_freq": "--save-freq",
    "torch_threads": "--num-threads",
}
#: fields converted to rl-zoo3's spelling: ``lin_`` learning rate, ``policy_kwargs`` string, ``env_kwargs``.
ZOO_CONVERTED: tuple[str, ...] = (
    "learning_rate",
    "lr_schedule",
    "policy_kwargs",
    "reward",
    "env_options",
    "shield_params",
)


def _zoo_policy_kwargs(pk: PolicyKwargs) -> str:
    # rl-zoo3 eval()s this string in rl_zoo3.exp_manager, where `nn` is torch.nn. The features
    # class is reached through the builtin __import__ (no name of rl-zoo3's own needed) under the
    # path saved models record, agents.train.GoalFeatures (see agents.train.features).
    arch = list(pk.net_arch)
    parts = [
        f"net_arch=dict(pi={arch}, vf={arch})",
        f"activation_fn=nn.{ {'tanh': 'Tanh', 'relu': 'ReLU'}[pk.activation_fn] }",
        f"log_std_init={pk.log_std_init!r}",
        f"ortho_init={pk.ortho_init!r}",
    ]
    if pk.goal_features:
        parts.append('features_extractor_class=__import__("agents.train").train.GoalFeatures')
    return f"dict({', '.join(parts)})"


def rl_zoo3_hyperparams(cfg: TrainConfig, env_ids: tuple[str, ...] = ("KiwiDrive-v0",)) -> dict[str, dict[str, Any]]:
    """``cfg`` as rl-zoo3's hyper-parameters: one block per env id, in rl-zoo3's names.

    A linear ``lr_schedule`` becomes ``learning_rate: lin_<initial>`` (rl-zoo3's
    schedule, the same ``initial * progress_remaining``); ``policy_kwargs`` the
    string rl-zoo3 evaluates; ``reward``, ``env_options`` and ``shield_params``
    its ``env_kwargs`` (there also for the evaluation env, unless
    ``--eval-env-kwargs``). No ``VecNormalize`` (``normalize: false``), as in
    ``kiwi train``. The loop settings are flags: :func:`rl_zoo3_flags`.

    Args:
        cfg: the training config.
        env_ids: the env ids to write a block for.
    """
    hp: dict[str, Any] = {k: getattr(cfg, k) for k in ZOO_SAME_NAMES if getattr(cfg, k) is not None}
    hp["learning_rate"] = f"lin_{cfg.learning_rate!r}" if cfg.lr_schedule == "linear" else cfg.learning_rate
    hp["policy_kwargs"] = _zoo_policy_kwargs(cfg.policy_kwargs)
    hp["normalize"] = False
    # rl-zoo3 eval()s a string here; a YAML list would not do (Monitor adds the keywords to a tuple)
    hp["monitor_kwargs"] = 'dict(info_keywords=("is_success",))'
    env_kwargs: dict[str, Any] = dict(cfg.env_options)
    if cfg.reward:
        env_kwargs["reward"] = dict(cfg.reward)
    if cfg.shield_params:
        env_kwargs["shield_params"] = dict(cfg.shield_params)
    if env_kwargs:
        hp["env_kwargs"] = env_kwargs
    return {env_id: json.loads(json.dumps(hp)) for env_id in env_ids}  # one copy each: no YAML anchors


def rl_zoo3_flags(cfg: TrainConfig) -> list[str]:
    """The ``rl_zoo3.train`` flags for ``cfg``'s loop settings, and ``--device cpu`` as ``kiwi train`` runs."""
    flags: list[str] = []
    for name, flag in ZOO_FLAGS.items():
        value = getattr(cfg, name)  # kiwi train's 0 (no evaluation, no checkpoints) is rl-zoo3's -1
        flags += [flag, str(value if value > 0 else -1)]
    return [*flags, "--device", "cpu"]


def rl_zoo3_yaml(cfg: TrainConfig) -> str:
    """The text of ``configs/train/rl_zoo3/ppo.yml`` from ``cfg`` (the shipped ``ppo.yaml``): each env id, the command.

    Args:
        cfg: the training config.
    """
    start = "python -m rl_zoo3.train --algo ppo --env KiwiDrive-v0 --gym-packages kiwi_env"
    command = " ".join([start, "-conf configs/train/rl_zoo3/ppo.yml", *rl_zoo3_flags(cfg), "--seed 0"])
    header = (
        "# rl-zoo3's hyper-parameters for PPO, generated from configs/train/ppo.yaml by\n"
        "# agents.train.config.rl_zoo3_yaml (do not edit: tests/agents/test_zoo.py fails when they differ).\n"
        "# The loop settings (evaluation, checkpoints, threads) are flags. Train with:\n"
        f"#   {command}\n"
        "# The shield is the env's default (KiwiDrive-v0: reserve; KiwiDriveObstacles-v0: reserve+stop);\n"
        "# another: --env-kwargs shield:\"'constant-safe'\"\n"
    )
    body = yaml.safe_dump(rl_zoo3_hyperparams(cfg, ENV_IDS), sort_keys=False, width=1000)
    return header + body


def default_out(robot: str | Path, shield: str, seed: int) -> Path:
    """``kiwi train``'s folder when ``--out`` is not given: ``runs/ROBOT-SHIELD-sSEED``.

    The robot's file stem and the shield's name are labels: :func:`kiwi_model.config.file_label`
    keeps a ``/`` or ``..`` in them (a ``nav2:PATH`` shield) from choosing another folder.
    """
    return Path("runs") / f"{file_label(Path(robot).stem, 'robot')}-{file_label(shield, 'shield')}-s{seed}"
