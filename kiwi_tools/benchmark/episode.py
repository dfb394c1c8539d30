"""One episode of the benchmark: the env and agent it runs (cached per worker process) and its record."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from kiwi_tools.benchmark.tasks import Task, ppo_path
from shields import shield_label

__all__ = ["load_agent", "run_episode"]

_ENVS: dict[tuple, Any] = {}
_AGENTS: dict[str, Any] = {}
_PLANNERS: dict[int, Any] = {}  # by id() of an env in _ENVS, which keeps it alive


def _env(task: Task) -> Any:
    from kiwi_env.envs import KiwiDriveEnv, KiwiDriveObstaclesEnv

    key = (task.robot, task.shield, task.suite, task.time_limit, json.dumps([task.env_options, task.shield_params]))
    env = _ENVS.get(key)
    if env is None:
        cls = KiwiDriveObstaclesEnv if task.suite == "obstacles" else KiwiDriveEnv
        env = cls(
            robot=task.robot,
            shield=task.shield,
            shield_params=task.shield_params,
            time_limit=task.time_limit,
            **task.env_options,
        )
        _ENVS[key] = env
    return env


class _PPOAgent:
    """A trained stable-baselines3 policy, acting deterministically.

    Loaded from its safe weights (:func:`agents.policy_io.load_policy`); an SB3 zip
    holding pickles is refused, and the benchmark has no flag to trust one: a
    ``ppo:PATH`` can come from a shared YAML, so convert a zip you trust first
    (``kiwi export-policy``).
    """

    def __init__(self, path: str) -> None:
        import torch

        from agents.actor import DeterministicActor
        from agents.policy_io import load_policy

        torch.set_num_threads(1)
        self.model = load_policy(path, "kiwi benchmark", "agents", trust_pickle=False, flag=None)
        self.act = DeterministicActor(self.model)

    def reset(self) -> None:
        """Policies are memoryless here."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)


def _agent(task: Task, env: Any) -> Any:
    from agents.planners import GotoPlanner, PathPlanner

    if task.agent == "goto":
        # One planner per env (the envs are cached): it depends on the env's robot, shield and arena
        # alone, and reset() clears what it keeps of an episode.
        planner = _PLANNERS.get(id(env))
        if planner is None:
            planner = PathPlanner.from_env(env) if task.suite == "obstacles" else GotoPlanner.from_env(env)
            _PLANNERS[id(env)] = planner
        return planner
    return load_agent(str(ppo_path(task.agent)))


def load_agent(path: str) -> Any:
    """The PPO agent of the policy at ``path``, loaded once per process (the loading raises its ConfigError).

    The benchmark loads every policy in the parent before its workers start, so
    that workers forked from it find them loaded (the policy's own torch
    threads set to one first: nothing multi-threaded is forked).
    """
    agent = _AGENTS.get(path)
    if agent is None:
        agent = _AGENTS[path] = _PPOAgent(path)
    return agent


def run_episode(task: Task) -> dict[str, Any]:
    """Run one episode and return its record (plus a trace when ``task.trace``)."""
    env = _env(task)
    if task.suite == "open":
        obs, info = env.reset(seed=task.index, options={"start": task.start, "goal": task.goal})
    else:
        obs, info = env.reset(seed=task.seed)
    agent = _agent(task, env)
    agent.reset()
    slip_steps = steps = interventions = 0
    lam_use = sig_use = 0.0
    trace: dict[str, list] = {"x": [], "y": [], "t": [], "lambda": [], "sigma": []}
    tipped = collided = success = False
    while True:
        obs, _, terminated, truncated, info = env.step(agent(obs))
        steps += 1
        slip_steps += int(info["slipping"].any())  # a bool array: the method is np.any without its dispatch
        interventions += int(info["shield_intervened"])
        lam, sig = info["lambda"], info["sigma"]
        lam_use += min(1.0, 1.0 / lam) if lam > 0 else 1.0
        sig_use += min(1.0, 1.0 / sig) if sig > 0 else 1.0
        tipped |= info["tipped"]
        collided |= info["collided"]
        success |= info["is_success"]
        if task.trace:
            pose = env.unwrapped.sim.pose
            trace["x"].append(float(pose[0]))
            trace["y"].append(float(pose[1]))
            trace["t"].append(info["time"])
            trace["lambda"].append(lam if math.isfinite(lam) else None)
            trace["sigma"].append(sig if math.isfinite(sig) else None)
        if terminated or truncated:
            break
    record: dict[str, Any] = {
        "robot": Path(task.robot).stem,
        "shield": shield_label(task.shield),
        "margins": task.margins,
        "fault": task.fault,
        "agent": task.agent,
        "suite": task.suite,
        "scenario": task.scenario,
        "direction_deg": task.direction_deg,
        "distance": task.distance,
        "seed": task.seed,
        "success": bool(success),
        "time_to_goal": info["time"] if success else math.nan,
        "episode_time": info["time"],
        "slip_steps": slip_steps,
        "tipped": bool(tipped),
        "collided": bool(collided),
        "odometry_error": info["odometry_error"],
        "lambda_use": lam_use / steps,
        "sigma_use": sig_use / steps,
        "intervention_rate": interventions / steps,
        "reference_time": math.nan,
        "ratio_to_reference": math.nan,
    }
    if task.trace:
        record["trace"] = trace
    return record
