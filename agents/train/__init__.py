"""PPO through a shield: ``kiwi train`` (what it writes: :mod:`agents.train.cli`, or ``kiwi train --help``).

Trains a stable-baselines3 PPO policy on ``KiwiDrive-v0`` with every action
passing through the chosen shield. By responsibility:

``config``
    :class:`TrainConfig` and :class:`PolicyKwargs`, loaded strictly from
    ``configs/train/*.yaml`` (:func:`load_train_config`).
``features``
    the network's SB3 arguments and ``GoalFeatures``, built lazily (no torch on import).
``episodes``
    :func:`make_env`, the :class:`SafetyRecord` counted from ``info``, and
    :func:`evaluate_policy` (seeded deterministic episodes).
``run``
    one run's state across resumes, its checkpoints (:func:`latest_checkpoint`)
    and the SB3 callbacks.
``ppo``
    :func:`train`: build or resume the model, learn, write the outputs.
``cli``
    the thin ``kiwi train`` parser.

Saved models (the shipped ``policies/*/model.zip``) refer to
``agents.train.GoalFeatures``: that name resolves here, to the one class
:func:`agents.train.features.goal_features_class` builds.
"""

from __future__ import annotations

from typing import Any

from agents.choices import ENV_IDS
from agents.train.cli import add_parser
from agents.train.config import PolicyKwargs, TrainConfig, load_train_config
from agents.train.episodes import SafetyRecord, evaluate_policy, make_env
from agents.train.features import goal_features_class
from agents.train.ppo import EVAL_SEED_OFFSET, TRAIN_SHIELDS, train
from agents.train.run import latest_checkpoint

__all__ = [
    "ENV_IDS",
    "EVAL_SEED_OFFSET",
    "TRAIN_SHIELDS",
    "PolicyKwargs",
    "SafetyRecord",
    "TrainConfig",
    "add_parser",
    "evaluate_policy",
    "latest_checkpoint",
    "load_train_config",
    "make_env",
    "train",
]


def __getattr__(name: str) -> Any:
    # Saved models refer to agents.train.GoalFeatures; built on first use (torch is the train extra).
    if name == "GoalFeatures":
        cls = goal_features_class()
        globals()["GoalFeatures"] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
