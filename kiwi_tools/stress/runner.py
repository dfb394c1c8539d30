"""Running a ``kiwi stress`` config: its robots, every rollout through :func:`~kiwi_tools.executor.run_tasks`.

With a :class:`~kiwi_tools.runfolder.RunFolder` (:func:`open_folder`) each
finished rollout's row is streamed to ``rollouts.jsonl`` in ``--out``, and
the rollouts already there (``--resume``) are not run again; rows are put
back in task order either way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tqdm import tqdm

from kiwi_env.sim import drive_gain_scale
from kiwi_model.config import ConfigError
from kiwi_model.generate import random_robots
from kiwi_model.spec import RobotSpec, load_robot
from kiwi_tools.executor import run_tasks
from kiwi_tools.runfolder import RunFolder
from kiwi_tools.stress.config import StressConfig
from kiwi_tools.stress.results import StressResult, StressRow, summarize, with_speed_ratios
from kiwi_tools.stress.rollout import RolloutTask, run_rollout
from shields import make_pipeline

__all__ = ["STREAM", "open_folder", "run_stress", "task_key"]

#: The streamed rows' file in ``--out``.
STREAM = "rollouts.jsonl"


def _robots(config: StressConfig) -> list[RobotSpec]:
    return [load_robot(r) for r in config.robots] + random_robots(config.seed, config.generated)


def _tasks(config: StressConfig, robots: Sequence[RobotSpec]) -> list[RolloutTask]:
    tasks: list[RolloutTask] = []
    for i, robot in enumerate(robots):
        gain = drive_gain_scale(robot) if config.tune_drives else 1.0
        for switch in config.switch_every:
            for sensing in config.sensing:
                for shield in config.shields:
                    params = config.shield_params.get(shield, {})
                    tasks.append(
                        RolloutTask(
                            len(tasks),
                            i,
                            robot,
                            shield,
                            switch,
                            sensing,
                            config.steps,
                            config.seed,
                            params,
                            gain,
                            config.env,
                        )
                    )
    return tasks


def _check_shields(config: StressConfig, robot: RobotSpec) -> None:
    """Build each shield once here, so a bad parameter fails before any process starts."""
    for name in config.shields:
        try:
            make_pipeline(name, robot, **config.shield_params.get(name, {}))
        except TypeError as exc:  # a factory's unexpected keyword argument
            raise ConfigError("kiwi stress", f"shield_params.{name}", str(exc)) from None


def _prepared(config: StressConfig) -> tuple[list[RobotSpec], list[RolloutTask]]:
    robots = _robots(config)
    names = [r.name for r in robots]
    if len(set(names)) != len(names):
        raise ConfigError("kiwi stress", "robots", f"two robots share a name: {names}")
    _check_shields(config, robots[0])
    return robots, _tasks(config, robots)


def task_key(task: RolloutTask) -> str:
    """A rollout's identity in the stream: robot name, shield, action period and sensing."""
    return f"{task.robot.name}|{task.shield}|{task.switch_every}|{task.sensing}"


def open_folder(config: StressConfig, out: Path, resume: bool = False) -> RunFolder:
    """Lock ``out`` and open its rollout stream (checked first: nothing is written for a bad config).

    The stream is tied to the config apart from ``workers``, which does not change a result.
    """
    _, tasks = _prepared(config)
    identity: dict[str, Any] = {k: v for k, v in asdict(config).items() if k != "workers"}
    return RunFolder(out, STREAM, identity, [task_key(t) for t in tasks], "kiwi stress", resume, what="rollouts")


def run_stress(
    config: StressConfig,
    progress: bool = True,
    *,
    backend: str = "local",
    address: str | None = None,
    folder: RunFolder | None = None,
) -> StressResult:
    """Run every rollout of ``config`` not yet in ``folder`` (in ``config.workers`` processes or on Ray).

    Args:
        config: the run.
        progress: show a progress bar.
        backend, address: see :func:`kiwi_tools.executor.run_tasks`.
        folder: stream each row there, and skip the rollouts it holds.

    Raises:
        ConfigError: an unknown robot preset or a bad shield parameter.
    """
    robots, tasks = _prepared(config)
    done: dict[int, StressRow] = {}
    if folder is not None:
        done = {i: StressRow(**r) for i, r in folder.done.items()}
    todo = [t for t in tasks if t.index not in done]
    bar = tqdm(total=len(tasks), initial=len(done), desc="stress", unit="rollout", disable=not progress)

    def save(i: int, row: StressRow) -> None:
        if folder is not None:
            folder.append(todo[i].index, asdict(row))
        bar.update()

    try:
        fresh = run_tasks(
            run_rollout,
            todo,
            workers=config.workers,
            backend=backend,
            address=address,
            on_result=save,
            source="kiwi stress",
        )
    finally:
        bar.close()  # also on an error, so the CLI's one-line message starts a line of its own
    done.update((t.index, r) for t, r in zip(todo, fresh, strict=True))
    rows = with_speed_ratios([done[t.index] for t in tasks])
    return StressResult(config, tuple(robots), tuple(rows), tuple(summarize(rows, config.shields)))
