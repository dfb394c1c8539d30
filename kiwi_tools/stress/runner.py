"""Running a ``kiwi stress`` config: its robots, every rollout in task order (in one process or a pool), the summary."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Sequence

from tqdm import tqdm

from kiwi_env.sim import drive_gain_scale
from kiwi_model.config import ConfigError
from kiwi_model.generate import random_robots
from kiwi_model.spec import RobotSpec, load_robot
from kiwi_tools.stress.config import StressConfig
from kiwi_tools.stress.results import StressResult, StressRow, summarize, with_speed_ratios
from kiwi_tools.stress.rollout import RolloutTask, run_rollout
from shields import make_pipeline

__all__ = ["run_stress"]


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


def run_stress(config: StressConfig, progress: bool = True) -> StressResult:
    """Run every rollout of ``config`` (in a process pool when ``config.workers`` > 1).

    Raises:
        ConfigError: an unknown robot preset or a bad shield parameter.
    """
    robots = _robots(config)
    names = [r.name for r in robots]
    if len(set(names)) != len(names):
        raise ConfigError("kiwi stress", "robots", f"two robots share a name: {names}")
    _check_shields(config, robots[0])
    tasks = _tasks(config, robots)
    bar = tqdm(total=len(tasks), desc="stress", unit="rollout", disable=not progress)
    rows: list[StressRow] = []
    try:
        if config.workers <= 1:
            for t in tasks:
                rows.append(run_rollout(t))
                bar.update()
        else:
            ctx = mp.get_context("spawn" if mp.get_start_method(allow_none=True) == "spawn" else "fork")
            with ctx.Pool(config.workers) as pool:
                for row in pool.imap(run_rollout, tasks):  # imap keeps task order, whatever finishes first
                    rows.append(row)
                    bar.update()
    finally:
        bar.close()  # also on an error, so the CLI's one-line message starts a line of its own
    rows = with_speed_ratios(rows)
    return StressResult(config, tuple(robots), tuple(rows), tuple(summarize(rows, config.shields)))
