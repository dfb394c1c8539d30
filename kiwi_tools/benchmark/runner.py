"""Running the suite: every episode in order, in one process or a pool, then the time-optimal reference."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Sequence
from typing import Any

from tqdm import tqdm

from agents.policy_io import load_policy
from kiwi_model.config import ConfigError
from kiwi_model.spec import load_robot
from kiwi_tools.benchmark.config import BenchmarkConfig
from kiwi_tools.benchmark.episode import run_episode
from kiwi_tools.benchmark.results import summarize
from kiwi_tools.benchmark.tasks import Task, policy_exists, ppo_path, tasks_for

__all__ = ["run_benchmark"]


def run_benchmark(
    cfg: BenchmarkConfig, workers: int = 1, progress: bool = True
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run every episode of ``cfg``; returns (records, summary rows)."""
    for robot in cfg.robots:
        load_robot(robot)  # fail early, with the config error, before any process starts
    for agent in cfg.agents:
        if agent.startswith("ppo:") and not policy_exists(ppo_path(agent)):
            raise ConfigError(
                "kiwi benchmark", "agents", f"{agent}: no such file; give a model.zip written by kiwi train"
            )
        if agent.startswith("ppo:"):
            # Refuse a pickled zip or tampered weights before any episode runs (no code is run to check).
            load_policy(ppo_path(agent), "kiwi benchmark", "agents", flag=None)
    tasks = tasks_for(cfg)
    bar = tqdm(total=len(tasks), desc="benchmark", unit="ep", disable=not progress)
    records: list[dict[str, Any]] = []
    try:
        if workers <= 1:
            for t in tasks:
                records.append(run_episode(t))
                bar.update()
        else:
            ctx = mp.get_context("spawn" if mp.get_start_method(allow_none=True) == "spawn" else "fork")
            with ctx.Pool(workers, initializer=_worker_init) as pool:
                for rec in pool.imap(run_episode, tasks, chunksize=4):
                    records.append(rec)
                    bar.update()
    finally:
        bar.close()  # also on an error, so the CLI's one-line message starts a line of its own
    if cfg.reference:
        _attach_reference(records, tasks, cfg)
    return records, summarize(records)


def _worker_init() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # training extra not installed: PPO agents unavailable anyway
        pass


def _attach_reference(records: list[dict[str, Any]], tasks: Sequence[Task], cfg: BenchmarkConfig) -> None:
    from agents.optimal import reference_time

    todo = [(r, t) for r, t in zip(records, tasks, strict=True) if t.suite == "open"]
    cache: dict[tuple, float] = {}
    for rec, task in tqdm(todo, desc="reference times", unit="ep", leave=False, disable=not todo):
        dx, dy = task.goal[0] - task.start[0], task.goal[1] - task.start[1]
        key = (task.robot, round(dx, 6), round(dy, 6), task.start[2])
        if key not in cache:
            cache[key] = reference_time(task.robot, (dx, dy), task.start[2], method=cfg.reference_method)
        rec["reference_time"] = cache[key]
        if rec["success"]:
            rec["ratio_to_reference"] = rec["time_to_goal"] / cache[key]
