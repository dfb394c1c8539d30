"""Running the suite: every episode through :func:`kiwi_tools.executor.run_tasks`, then the time-optimal reference.

With a :class:`~kiwi_tools.runfolder.RunFolder` (:func:`open_folder`) each
finished episode's record is streamed to ``episodes.jsonl`` in ``--out`` as
it arrives, and the episodes already there (``--resume``) are not run again;
the records are put back in suite order either way, so the results do not
depend on the worker count, the backend, or how often the run was resumed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tqdm import tqdm

from kiwi_model.config import ConfigError
from kiwi_model.spec import load_robot
from kiwi_tools.benchmark.config import BenchmarkConfig
from kiwi_tools.benchmark.episode import load_agent, run_episode
from kiwi_tools.benchmark.results import record_from_stream, summarize
from kiwi_tools.benchmark.tasks import Task, policy_exists, ppo_path, tasks_for
from kiwi_tools.executor import run_tasks
from kiwi_tools.runfolder import RunFolder

__all__ = ["STREAM", "check_benchmark", "open_folder", "run_benchmark", "task_key"]

#: The streamed records' file in ``--out``.
STREAM = "episodes.jsonl"
_SOURCE = "kiwi benchmark"


def check_benchmark(cfg: BenchmarkConfig) -> list[Task]:
    """Every robot loads and every ``ppo:PATH`` is a policy that loads without unpickling; returns the tasks.

    Raises:
        ConfigError: the first robot or agent that does not.
    """
    for robot in cfg.robots:
        load_robot(robot)  # fail early, with the config error, before any process starts
    for agent in cfg.agents:
        if agent.startswith("ppo:") and not policy_exists(ppo_path(agent)):
            raise ConfigError(_SOURCE, "agents", f"{agent}: no such file; give a model.zip written by kiwi train")
        if agent.startswith("ppo:"):
            # Refuse a pickled zip or tampered weights before any episode runs (no code is run to check),
            # loaded for the episodes too: workers forked from here inherit it.
            load_agent(str(ppo_path(agent)))
    return tasks_for(cfg)


def task_key(task: Task) -> str:
    """An episode's identity in the stream: robot (as given), fault, shield, margins, agent and scenario."""
    return "|".join((task.robot, task.fault, task.shield, task.margins, task.agent, task.scenario))


def open_folder(cfg: BenchmarkConfig, out: Path, resume: bool = False) -> RunFolder:
    """Lock ``out`` and open its episode stream for ``cfg`` (checked first: nothing is written for a bad config)."""
    keys = [task_key(t) for t in check_benchmark(cfg)]
    return RunFolder(out, STREAM, asdict(cfg), keys, _SOURCE, resume, what="episodes")


def run_benchmark(
    cfg: BenchmarkConfig,
    workers: int = 1,
    progress: bool = True,
    *,
    backend: str = "local",
    address: str | None = None,
    folder: RunFolder | None = None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run every episode of ``cfg`` not yet in ``folder``; returns (records, summary rows), in suite order.

    Args:
        cfg: the suite.
        workers: worker processes (or the local Ray's CPUs).
        progress: show a progress bar.
        backend, address: see :func:`kiwi_tools.executor.run_tasks`.
        folder: stream each record there, and skip the episodes it holds (:func:`open_folder`
            has checked ``cfg`` already; without a folder it is checked here).
    """
    tasks = tasks_for(cfg) if folder is not None else check_benchmark(cfg)
    done: dict[int, dict[str, Any]] = {}
    if folder is not None:
        done = {i: record_from_stream(r) for i, r in folder.done.items()}
    todo = [t for t in tasks if t.index not in done]
    bar = tqdm(total=len(tasks), initial=len(done), desc="benchmark", unit="ep", disable=not progress)

    def save(i: int, record: dict[str, Any]) -> None:
        if folder is not None:
            folder.append(todo[i].index, record)
        bar.update()

    try:
        fresh = run_tasks(
            run_episode,
            todo,
            workers=workers,
            backend=backend,
            address=address,
            on_result=save,
            initializer=_worker_init,
            source=_SOURCE,
        )
    finally:
        bar.close()  # also on an error, so the CLI's one-line message starts a line of its own
    done.update((t.index, r) for t, r in zip(todo, fresh, strict=True))
    records = [done[t.index] for t in tasks]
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
    specs = {robot: load_robot(robot) for robot in {t.robot for _, t in todo}}  # a YAML parse each, not per move
    for rec, task in tqdm(todo, desc="reference times", unit="ep", leave=False, disable=not todo):
        dx, dy = task.goal[0] - task.start[0], task.goal[1] - task.start[1]
        key = (task.robot, round(dx, 6), round(dy, 6), task.start[2])
        if key not in cache:
            cache[key] = reference_time(specs[task.robot], (dx, dy), task.start[2], method=cfg.reference_method)
        rec["reference_time"] = cache[key]
        if rec["success"]:
            rec["ratio_to_reference"] = rec["time_to_goal"] / cache[key]
