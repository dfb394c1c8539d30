"""Evaluate a saved PPO policy: the shield and robot it was trained with, and its seeded episodes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from agents.choices import check_choices, require_cli
from agents.train.episodes import evaluate_policy, make_env
from kiwi_model.config import ConfigError, parse_yaml

__all__ = ["evaluate_model", "format_result", "trained_with"]


def trained_with(model: str | Path) -> dict[str, Any]:
    """The ``run`` block (robot, shield, env, seed) and ``shield_params`` of the config.yaml beside ``model``, or {}."""
    cfg = Path(model).with_name("config.yaml")
    if not cfg.is_file():
        return {}
    data = parse_yaml(cfg.read_text(), str(cfg)) or {}
    if not isinstance(data, dict):
        return {}
    run = data.get("run")
    meta = dict(run) if isinstance(run, dict) else {}
    meta["shield_params"] = data.get("shield_params") or {}
    return meta


def evaluate_model(
    model: str | Path,
    episodes: int = 100,
    robot: str | None = None,
    shield: str | None = None,
    env_id: str | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Load a PPO zip and evaluate it (see :func:`agents.train.evaluate_policy`)."""
    import torch
    from stable_baselines3 import PPO

    path = Path(model)
    require_cli(path.is_file(), "MODEL", f"{path} not found; give a model.zip written by kiwi train", "kiwi evaluate")
    require_cli(episodes > 0, "--episodes", f"must be > 0, got {episodes}", "kiwi evaluate")
    meta = trained_with(path)
    robot = robot or meta.get("robot", "kiwi_tall")
    # the shield's parameters (margins) belong to the shield it was trained with
    params = meta.get("shield_params", {}) if shield in (None, meta.get("shield")) else {}
    shield = shield or meta.get("shield", "reserve")
    env_id = env_id or meta.get("env", "KiwiDrive-v0")
    check_choices(shield, env_id, robot, "kiwi evaluate")
    torch.set_num_threads(1)
    policy = PPO.load(path, device="cpu")
    env = make_env(robot, shield, env_id, shield_params=params)
    want, got = policy.observation_space.shape, env.observation_space.shape
    if want != got:
        env.close()
        raise ConfigError(
            "kiwi evaluate",
            "--robot",
            f"the policy reads observations of shape {want}, but {robot!r} on {env_id} gives {got} "
            "(the observation holds one speed per wheel: evaluate on a robot with the wheel count it was trained on)",
        )
    try:
        result = evaluate_policy(policy, env, episodes, seed)
    finally:
        env.close()
    return {"model": str(path), "robot": robot, "shield": shield, "env": env_id, **result}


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
