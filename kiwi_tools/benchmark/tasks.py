"""The episodes of the suite: :class:`Task` and :func:`tasks_for`, and where a ``ppo:PATH`` policy lives."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from kiwi_model.config import ConfigError
from kiwi_tools.benchmark.config import BenchmarkConfig

__all__ = ["OpenScenario", "Task", "policy_exists", "ppo_path", "tasks_for"]


@dataclass(frozen=True)
class Task:
    """One episode to run."""

    index: int
    robot: str
    shield: str
    margins: str
    fault: str
    agent: str
    suite: str  # "open" or "obstacles"
    scenario: str
    direction_deg: float
    distance: float
    seed: int
    start: tuple[float, float, float]
    goal: tuple[float, float]
    trace: bool
    time_limit: float
    env_options: dict[str, Any]
    shield_params: dict[str, Any]


class OpenScenario(NamedTuple):
    """One open-arena move: its name, goal direction [deg] and distance [m], start pose and goal [m, m, rad]."""

    name: str
    direction_deg: float
    distance: float
    start: tuple[float, float, float]
    goal: tuple[float, float]


def _open_scenarios(cfg: BenchmarkConfig) -> list[OpenScenario]:
    out = []
    th = math.radians(cfg.heading_deg)
    for dist in cfg.distances:
        for k in range(cfg.directions):
            deg = 360.0 * k / cfg.directions
            # Direction in the body frame at the start heading; world = body rotated by θ.
            a = math.radians(deg) + th
            ux, uy = math.cos(a), math.sin(a)
            start = (-dist / 2 * ux, -dist / 2 * uy, th)
            goal = (dist / 2 * ux, dist / 2 * uy)
            out.append(OpenScenario(f"open/{dist:g}m/{deg:g}deg", deg, dist, start, goal))
    return out


def policy_exists(path: Path) -> bool:
    """SB3 loads ``PATH`` or ``PATH.zip``."""
    return path.is_file() or path.with_name(path.name + ".zip").is_file()


def ppo_path(agent: str) -> Path:
    """The policy file of a ``ppo:PATH`` agent: PATH as given, else beside the shipped configs.

    A source checkout keeps ``policies/`` next to ``configs/``; a wheel carries both
    inside ``kiwi_model``. So ``ppo:policies/kiwi_tall-reserve/model.zip`` works from
    any working directory.
    """
    from kiwi_model.config import config_dir

    path = Path(agent.split(":", 1)[1])
    if path.is_absolute() or policy_exists(path):
        return path
    rooted = config_dir().parent / path
    return rooted if policy_exists(rooted) else path


def _trained_on(agents: Sequence[str]) -> dict[str, tuple[str | None, str | None, dict[str, Any]]]:
    """(robot stem, shield, observation options) each ``ppo:PATH`` agent was trained with, from
    the ``config.yaml`` ``kiwi train`` writes beside the model; None where it does not say (the
    policy then runs with every robot or shield of the suite), {} for the default observation."""
    from agents.evaluate import trained_with

    out: dict[str, tuple[str | None, str | None, dict[str, Any]]] = {}
    for agent in agents:
        if agent.startswith("ppo:"):
            meta = trained_with(ppo_path(agent))
            robot = Path(str(meta["robot"])).stem if "robot" in meta else None
            out[agent] = (robot, meta.get("shield"), dict(meta.get("observation") or {}))
    return out


def tasks_for(cfg: BenchmarkConfig) -> list[Task]:
    """Every episode of the suite, in a fixed order."""
    tasks: list[Task] = []
    opens = _open_scenarios(cfg)
    faults = cfg.faults or {"none": {}}
    trained = _trained_on(cfg.agents)  # a ppo:PATH policy runs only with the robot and shield it was trained with
    for robot in cfg.robots:
        for fault, fault_opts in faults.items():
            env_options = {**cfg.env_options, "faults": fault_opts} if fault_opts else dict(cfg.env_options)
            for shield in cfg.shields:
                margin_sets = cfg.margins if (cfg.margins and shield == "reserve") else {"default": {}}
                for margins, params in margin_sets.items():
                    for agent in cfg.agents:
                        t_robot, t_shield, observed = trained.get(agent, (None, None, {}))
                        if t_robot not in (None, Path(robot).stem) or t_shield not in (None, shield):
                            continue
                        common: dict[str, Any] = {
                            "robot": robot,
                            "shield": shield,
                            "margins": margins,
                            "fault": fault,
                            "agent": agent,
                            "time_limit": cfg.time_limit,
                            "env_options": {**env_options, **observed} if observed else env_options,
                            "shield_params": {**cfg.shield_params.get(shield, {}), **params},
                        }
                        for name, deg, dist, start, goal in opens:
                            trace = (
                                Path(robot).stem == Path(cfg.trace_robot).stem
                                and fault == next(iter(faults))
                                and margins == next(iter(margin_sets))
                                and abs(deg - cfg.trace_scenario[0]) < 1e-9
                                and abs(dist - cfg.trace_scenario[1]) < 1e-9
                            )
                            tasks.append(
                                Task(
                                    index=len(tasks),
                                    suite="open",
                                    scenario=name,
                                    direction_deg=deg,
                                    distance=dist,
                                    seed=0,
                                    start=start,
                                    goal=goal,
                                    trace=trace,
                                    **common,
                                )
                            )
                        if agent.startswith("ppo:"):
                            continue  # policies trained on the open arena have no range sensors
                        for j in range(cfg.obstacle_layouts):
                            seed = cfg.obstacle_seed + j
                            tasks.append(
                                Task(
                                    index=len(tasks),
                                    suite="obstacles",
                                    scenario=f"obstacles/seed{seed}",
                                    direction_deg=math.nan,
                                    distance=math.nan,
                                    seed=seed,
                                    start=(0.0, 0.0, 0.0),
                                    goal=(0.0, 0.0),
                                    trace=False,
                                    **common,
                                )
                            )
    if not tasks:  # ppo:PATH agents whose robot or shield the suite does not run, or only the obstacles suite
        raise ConfigError(
            "kiwi benchmark",
            "agents",
            "no episode to run: a ppo:PATH agent runs only on the open arena, with the robot and shield it was "
            "trained with; add them to robots and shields, or add goto",
        )
    return tasks
