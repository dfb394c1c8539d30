"""Evaluate a trained policy: ``kiwi evaluate MODEL``.

Runs ``--episodes`` deterministic episodes of ``KiwiDrive-v0`` (episode i
reset with seed ``--seed + i``, so every policy sees the same starts and
goals) and prints the success rate, the mean and median time-to-goal over the
successful episodes, and the violations: tipovers, sliding-wheel steps and
collisions.

The robot and shield default to the ones the policy was trained with (read
from the ``config.yaml`` beside the model, as ``kiwi train`` writes it), else
``kiwi_tall`` and ``reserve``; pass ``--shield`` to run a policy through
another shield.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import yaml

from agents.choices import check_choices, require_cli
from agents.jsonio import write_json
from agents.train import evaluate_policy, make_env
from kiwi_model.config import ConfigError

__all__ = ["add_parser", "evaluate_model", "trained_with"]


def trained_with(model: str | Path) -> dict[str, Any]:
    """The ``run`` block (robot, shield, env, seed) and ``shield_params`` of the config.yaml beside ``model``, or {}."""
    cfg = Path(model).with_name("config.yaml")
    if not cfg.is_file():
        return {}
    data = yaml.safe_load(cfg.read_text()) or {}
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


def add_parser(sub: Any) -> None:
    """Register ``kiwi evaluate``."""
    p = sub.add_parser(
        "evaluate",
        help="success rate, time-to-goal and violations of a trained policy",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", metavar="MODEL", help="a model.zip written by kiwi train")
    p.add_argument("--episodes", type=int, default=100, help="seeded episodes (default 100)")
    p.add_argument("--robot", default=None, help="robot preset or YAML path (default: as trained)")
    p.add_argument("--shield", default=None, help="shield (default: as trained)")
    p.add_argument("--env", default=None, help="environment id (default: as trained)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the result as JSON")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    r = evaluate_model(args.model, args.episodes, args.robot, args.shield, args.env, args.seed)
    print(format_result(r))
    if args.json:
        write_json(Path(args.json), r)
    return 0


if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(evaluate_model("policies/kiwi_tall-reserve/model.zip", 5), indent=1))
