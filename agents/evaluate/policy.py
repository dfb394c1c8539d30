"""Evaluate a saved PPO policy: the shield and robot it was trained with, and its seeded episodes."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.choices import check_choices, require_cli
from agents.policy_io import load_policy, policy_path, trained_with
from agents.train.episodes import evaluate_policy, make_env
from kiwi_model.config import ConfigError

__all__ = ["EvaluationChunk", "evaluate_chunk", "evaluate_model", "format_result", "merge_results", "trained_with"]


#: ``map_tasks(fn, tasks, workers=, backend=, address=)``: ``[fn(t) for t in tasks]`` in order, on some executor
MapTasks = Callable[..., list[Any]]


@dataclass(frozen=True)
class EvaluationChunk:
    """Episodes ``seed .. seed + episodes - 1`` of one policy on one env: one task of a parallel evaluation.

    Attributes:
        path: the policy (a folder or file :func:`agents.policy_io.load_policy` reads).
        robot, shield, env_id: what it runs on.
        shield_params: the shield's parameters.
        observation: the env options that shape the observation (as trained).
        episodes: how many episodes.
        seed: the first episode's reset seed.
        trust_pickle: load an SB3 zip that holds pickles.
    """

    path: str
    robot: str
    shield: str
    env_id: str
    shield_params: dict[str, Any]
    observation: dict[str, Any]
    episodes: int
    seed: int
    trust_pickle: bool = False


def evaluate_chunk(chunk: EvaluationChunk) -> dict[str, Any]:
    """:func:`agents.train.evaluate_policy` of ``chunk`` (a module-level function: worker processes import it)."""
    import torch

    torch.set_num_threads(1)
    policy = load_policy(chunk.path, "kiwi evaluate", "MODEL", chunk.trust_pickle)
    env = make_env(chunk.robot, chunk.shield, chunk.env_id, shield_params=chunk.shield_params, **chunk.observation)
    try:
        return evaluate_policy(policy, env, chunk.episodes, chunk.seed)
    finally:
        env.close()


def merge_results(parts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Chunks of consecutive episodes, in order, as one :func:`agents.train.evaluate_policy` result.

    The successful episodes' times are joined in episode order, so the mean and
    median are those of one process running every episode.
    """
    times = [t for part in parts for t in part["times"]]
    episodes = sum(part["episodes"] for part in parts)
    return {
        "episodes": episodes,
        "seed": parts[0]["seed"],
        "success_rate": len(times) / episodes,
        "time_to_goal_mean": float(np.mean(times)) if times else math.nan,
        "time_to_goal_median": float(np.median(times)) if times else math.nan,
        "times": times,
        **{key: sum(part[key] for part in parts) for key in ("tipovers", "slip_steps", "collisions")},
    }


def split_episodes(episodes: int, seed: int, parts: int) -> list[tuple[int, int]]:
    """(episodes, first seed) of ``parts`` runs of consecutive episodes covering ``seed .. seed + episodes - 1``."""
    parts = max(1, min(parts, episodes))
    sizes = [episodes // parts + (k < episodes % parts) for k in range(parts)]
    firsts = [seed + sum(sizes[:k]) for k in range(parts)]
    return list(zip(sizes, firsts, strict=True))


def evaluate_model(
    model: str | Path,
    episodes: int = 100,
    robot: str | None = None,
    shield: str | None = None,
    env_id: str | None = None,
    seed: int = 0,
    trust_pickle: bool = False,
    *,
    workers: int = 1,
    map_tasks: MapTasks | None = None,
    backend: str = "local",
    address: str | None = None,
) -> dict[str, Any]:
    """Load a policy (:func:`agents.policy_io.load_policy`) and evaluate it (see :func:`agents.train.evaluate_policy`).

    Args:
        model: a policy folder, its ``policy.safetensors`` or ``model.zip``, or another SB3 zip.
        episodes: seeded episodes, episode i reset with seed ``seed + i``.
        robot, shield, env_id: default: as trained (the config.yaml beside the model).
        seed: seed of the first episode.
        trust_pickle: load an SB3 zip that holds pickles (``--trust-pickle``); refused otherwise.
        workers: split the episodes into this many runs of consecutive seeds, handed to
            ``map_tasks`` (``kiwi evaluate`` passes :func:`kiwi_tools.executor.run_tasks`'s
            backends); the result is the same for any number.
        map_tasks: the executor for ``workers`` > 1 or another backend; None runs here.
        backend, address: passed to ``map_tasks``.
    """
    import torch

    path = policy_path(model, "kiwi evaluate", "MODEL")
    require_cli(episodes > 0, "--episodes", f"must be > 0, got {episodes}", "kiwi evaluate")
    require_cli(seed >= 0, "--seed", f"must be >= 0 (episode i resets with seed + i), got {seed}", "kiwi evaluate")
    require_cli(workers >= 1, "--workers", f"must be >= 1, got {workers}", "kiwi evaluate")
    require_cli(
        map_tasks is not None or (workers == 1 and backend == "local" and address is None),
        "--workers",
        "episodes run in parallel or on Ray only through the kiwi command (kiwi evaluate)",
        "kiwi evaluate",
    )
    meta = trained_with(path)
    robot = robot or meta.get("robot", "kiwi_tall")
    # the shield's parameters (margins) belong to the shield it was trained with
    params = meta.get("shield_params", {}) if shield in (None, meta.get("shield")) else {}
    shield = shield or meta.get("shield", "reserve")
    env_id = env_id or meta.get("env", "KiwiDrive-v0")
    check_choices(shield, env_id, robot, "kiwi evaluate")
    torch.set_num_threads(1)
    policy = load_policy(path, "kiwi evaluate", "MODEL", trust_pickle)
    observation = dict(meta.get("observation", {}))
    env = make_env(robot, shield, env_id, shield_params=params, **observation)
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
    if map_tasks is None:  # here, with the policy and env already built
        try:
            result = evaluate_policy(policy, env, episodes, seed)
        finally:
            env.close()
    else:
        env.close()
        chunks = [
            EvaluationChunk(str(path), robot, shield, env_id, dict(params), observation, n, first, trust_pickle)
            for n, first in split_episodes(episodes, seed, workers)
        ]
        result = merge_results(map_tasks(evaluate_chunk, chunks, workers=workers, backend=backend, address=address))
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
