"""Evaluate a saved PPO policy: the shield and robot it was trained with, and its seeded episodes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.choices import check_choices, require_cli
from agents.policy_io import load_policy, policy_path, trained_with
from agents.train.episodes import evaluate_policy, make_env
from kiwi_model.config import ConfigError

__all__ = ["evaluate_model", "format_result", "trained_with"]


def evaluate_model(
    model: str | Path,
    episodes: int = 100,
    robot: str | None = None,
    shield: str | None = None,
    env_id: str | None = None,
    seed: int = 0,
    trust_pickle: bool = False,
) -> dict[str, Any]:
    """Load a policy (:func:`agents.policy_io.load_policy`) and evaluate it (see :func:`agents.train.evaluate_policy`).

    Args:
        model: a policy folder, its ``policy.safetensors`` or ``model.zip``, or another SB3 zip.
        episodes: seeded episodes, episode i reset with seed ``seed + i``.
        robot, shield, env_id: default: as trained (the config.yaml beside the model).
        seed: seed of the first episode.
        trust_pickle: load an SB3 zip that holds pickles (``--trust-pickle``); refused otherwise.
    """
    import torch

    path = policy_path(model, "kiwi evaluate", "MODEL")
    require_cli(episodes > 0, "--episodes", f"must be > 0, got {episodes}", "kiwi evaluate")
    require_cli(seed >= 0, "--seed", f"must be >= 0 (episode i resets with seed + i), got {seed}", "kiwi evaluate")
    meta = trained_with(path)
    robot = robot or meta.get("robot", "kiwi_tall")
    # the shield's parameters (margins) belong to the shield it was trained with
    params = meta.get("shield_params", {}) if shield in (None, meta.get("shield")) else {}
    shield = shield or meta.get("shield", "reserve")
    env_id = env_id or meta.get("env", "KiwiDrive-v0")
    check_choices(shield, env_id, robot, "kiwi evaluate")
    torch.set_num_threads(1)
    policy = load_policy(path, "kiwi evaluate", "MODEL", trust_pickle)
    env = make_env(robot, shield, env_id, shield_params=params, **meta.get("observation", {}))
    want, got = policy.observation_space.shape, env.observation_space.shape
    if want != got:
        env.close()
        raise ConfigError(
            "kiwi evaluate",
            "--robot",
            f"the policy reads observations of shape {want}, but {robot!r} on {env_id} gives {got} "
            "(the observation holds one speed per wheel: evaluate on a robot with the wheel count it was trained on, "
            "or train with env_options {observe_wheels: false})",
        )
    try:
        result = evaluate_policy(policy, env, episodes, seed)
    finally:
        env.close()
    return {"model": str(Path(model)), "robot": robot, "shield": shield, "env": env_id, **result}


def format_result(r: dict[str, Any]) -> str:
    """A few human-readable lines."""
    v = r["tipovers"] + r["slip_steps"] + r["collisions"]
    return "\n".join(
        [
            f"{r['model']}: {r['robot']}, shield {r['shield']}, {r['episodes']} episodes from seed {r['seed']}",
            f"  success rate      {r['success_rate']:.1%}",
            f"  time-to-goal [s]  mean {r['time_to_goal_mean']:.3f}, median {r['time_to_goal_median']:.3f}",
            f"  violations        {v}: {r['tipovers']} tipovers, {r['slip_steps']} sliding-wheel steps, "
            f"{r['collisions']} collisions",
        ]
    )
