"""One ``kiwi stress`` rollout: a robot behind a shield, driven with random corner actions, and what went wrong."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env.sim import SimConfig
from kiwi_model.spec import RobotSpec
from kiwi_tools.stress.config import SENSING_FAULTS
from kiwi_tools.stress.results import StressRow

__all__ = ["RolloutTask", "run_rollout"]


@dataclass(frozen=True)
class RolloutTask:
    """One rollout, everything a worker process needs.

    Attributes:
        index: position in the run (results are ordered by it).
        robot_index: position of the robot in the run; seeds the actions with ``seed``.
        robot: the spec.
        shield: shield name.
        switch_every: action period [steps].
        sensing: sensing mode.
        steps: control steps.
        seed: the run's seed.
        shield_params: ``gym.make``'s ``shield_params``.
        drive_gain: factor on the simulator's default speed_kp and speed_ki.
        env: the env id.
    """

    index: int
    robot_index: int
    robot: RobotSpec
    shield: str
    switch_every: int
    sensing: str
    steps: int
    seed: int
    shield_params: dict[str, Any] = field(default_factory=dict)
    drive_gain: float = 1.0
    env: str = "KiwiDrive-v0"


def _streams(seed: int, robot_index: int) -> tuple[np.random.Generator, int]:
    """The action generator and the first reset's seed: functions of (seed, robot) alone, never of the shield."""
    actions, reset = np.random.SeedSequence([seed, robot_index]).spawn(2)
    return np.random.default_rng(actions), int(reset.generate_state(1)[0])


def run_rollout(task: RolloutTask) -> StressRow:
    """Drive one robot through one shield with random corner actions and count what went wrong."""
    env = gym.make(
        task.env,
        robot=task.robot,
        shield=task.shield,
        shield_params=task.shield_params,
        faults=SENSING_FAULTS[task.sensing],
        speed_kp=SimConfig.speed_kp * task.drive_gain,
        speed_ki=SimConfig.speed_ki * task.drive_gain,
        time_limit=1e9,  # no truncation by time: the rollout length is `steps`
        max_episode_steps=task.steps + 1,  # the TimeLimit wrapper never fires either
    )
    rng, reset_seed = _streams(task.seed, task.robot_index)
    env.reset(seed=reset_seed)
    counts = dict.fromkeys(("sliding", "sliding_free", "tip", "tip_coll", "coll", "ends"), 0)
    speed, ended = 0.0, False
    action: np.ndarray = np.zeros(3)
    for k in range(task.steps):
        if k % task.switch_every == 0:
            action = rng.integers(0, 2, size=3) * 2.0 - 1.0
        _, _, terminated, truncated, info = env.step(action)
        sliding, collided, tipped = bool(info["slipping"].any()), info["collided"], info["tipped"]
        counts["sliding"] += sliding
        counts["sliding_free"] += sliding and not collided
        counts["tip"] += tipped and not collided
        counts["tip_coll"] += tipped and collided
        counts["coll"] += collided
        speed += info["speed"]
        ended = terminated or truncated
        if ended:
            counts["ends"] += 1
            env.reset()
    env.close()
    return StressRow(
        robot=task.robot.name,
        wheels=task.robot.n_wheels,
        shield=task.shield,
        switch_every=task.switch_every,
        sensing=task.sensing,
        steps=task.steps,
        episodes=counts["ends"] + (0 if ended else 1),
        sliding_steps=counts["sliding"],
        sliding_free_steps=counts["sliding_free"],
        tipovers=counts["tip"],
        tipovers_collision=counts["tip_coll"],
        collisions=counts["coll"],
        mean_speed=speed / task.steps,
    )
