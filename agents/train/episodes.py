"""Monitored envs, the safety record counted from ``info``, and seeded deterministic evaluation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from agents.actor import DeterministicActor

__all__ = ["SafetyRecord", "evaluate_policy", "make_env"]


def make_env(
    robot: str,
    shield: str,
    env_id: str = "KiwiDrive-v0",
    reward: dict[str, float] | None = None,
    shield_params: dict[str, Any] | None = None,
    **options: Any,
) -> gym.Env:
    """One monitored training or evaluation env (``gym.make("kiwi_env:ENV", ...)``)."""
    from stable_baselines3.common.monitor import Monitor

    kwargs: dict[str, Any] = dict(options)
    if reward:
        kwargs["reward"] = dict(reward)
    if shield_params:
        kwargs["shield_params"] = dict(shield_params)
    env = gym.make(f"kiwi_env:{env_id}", robot=robot, shield=shield, **kwargs)
    return Monitor(env, info_keywords=("is_success",))


@dataclass
class SafetyRecord:
    """Violations counted from ``info`` over every training step of every env.

    Attributes:
        timesteps: env steps seen.
        episodes: episodes finished.
        tipovers: episodes ended by a tipover.
        tipovers_on_collision: of those, the ones on a step that also hit a wall or
            obstacle (the impact tipped the robot; no shield sees walls).
        slip_steps: steps on which some wheel was sliding (``info['slipping'].any()``).
        collisions: episodes ended by a collision.
        successes: episodes ended at the goal.
    """

    timesteps: int = 0
    episodes: int = 0
    tipovers: int = 0
    tipovers_on_collision: int = 0
    slip_steps: int = 0
    collisions: int = 0
    successes: int = 0

    def add(self, info: dict[str, Any], done: bool) -> None:
        """Count one env step."""
        self.timesteps += 1
        self.slip_steps += bool(np.any(info.get("slipping", False)))
        tipped, collided = bool(info.get("tipped", False)), bool(info.get("collided", False))
        self.tipovers += tipped
        self.tipovers_on_collision += tipped and collided
        self.collisions += collided
        if done:
            self.episodes += 1
            self.successes += bool(info.get("is_success", False))

    @property
    def violations(self) -> int:
        """Tipovers + sliding-wheel steps + collisions."""
        return self.tipovers + self.slip_steps + self.collisions


def evaluate_policy(model: Any, env: gym.Env, episodes: int, seed: int) -> dict[str, Any]:
    """Run ``episodes`` deterministic episodes, episode i reset with seed ``seed + i``.

    Returns:
        success_rate, time-to-goal over successful episodes (mean, median, all,
        in s), and violations: tipovers, sliding-wheel steps and collisions.
    """
    times: list[float] = []
    successes = tipovers = slip_steps = collisions = 0
    act = DeterministicActor(model)
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(act(obs))
            slip_steps += bool(np.any(info["slipping"]))
            done = terminated or truncated
        tipovers += bool(info["tipped"])
        collisions += bool(info["collided"])
        if info["is_success"]:
            successes += 1
            times.append(float(info["time"]))
    return {
        "episodes": episodes,
        "seed": seed,
        "success_rate": successes / episodes,
        "time_to_goal_mean": float(np.mean(times)) if times else math.nan,
        "time_to_goal_median": float(np.median(times)) if times else math.nan,
        "times": times,
        "tipovers": tipovers,
        "slip_steps": slip_steps,
        "collisions": collisions,
    }
