"""An env reset many times (its simulator keeps the world and the robot's body) gives exactly what a new env gives.

Episode after episode, the reused env and a freshly made one are reset with the
same seed and driven with the same actions; every observation, reward, flag and
info must be the same bits. The runs include wall contacts, tipovers and a
payload fault, so a reset meets every state an episode can leave behind.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_model import load_robot

#: kiwi_tall with its centre of gravity raised to 0.4 m: its wheels' grip can tip it (kiwi_tall's only just cannot).
TALLER = dataclasses.replace(load_robot("kiwi_tall"), cog_height=0.4)


def _bits(info: dict) -> list:
    return [(k, v.tobytes() if isinstance(v, np.ndarray) else repr(v)) for k, v in info.items()]


def _episode(env: gym.Env, seed: int, steps: int) -> tuple[list, dict[str, int]]:
    """Reset with ``seed``, drive with actions drawn from ``seed`` until the episode ends; exact values and counts.

    The actions scatter around one heading drawn for the episode, so the robot
    gets somewhere (a wall, if nothing stops it first).
    """
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-1.0, 1.0, 3)
    out: list[Any] = [(obs.tobytes(), _bits(info))]
    counts = {"tipped": 0, "collided": 0}
    for _ in range(steps):
        action = np.clip(heading + rng.normal(0.0, 0.5, 3), -1.0, 1.0).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        out.append((obs.tobytes(), repr(reward), terminated, truncated, _bits(info)))
        counts["tipped"] += info["tipped"]
        counts["collided"] += info["collided"]
        if terminated or truncated:
            break
    return out, counts


@pytest.mark.parametrize(
    ("env_id", "make"),
    [
        ("KiwiDrive-v0", {"robot": TALLER, "shield": "none"}),  # tips over in every episode
        ("KiwiDrive-v0", {"robot": "kiwi", "shield": "reserve", "arena_size": (2.0, 2.0), "goal_distance": (0.3, 0.8)}),
        ("KiwiDrive-v0", {"robot": "kiwi", "shield": "reserve", "faults": {"payload_time": 0.1}}),
        ("KiwiDriveObstacles-v0", {"robot": "kiwi", "shield": "none"}),
    ],
    ids=["tipping", "walls", "payload", "obstacles"],
)
def test_a_reused_env_gives_what_a_new_env_gives(env_id, make):
    reused = gym.make(env_id, **make)
    totals = {"tipped": 0, "collided": 0}
    for episode in range(25):
        got, counts = _episode(reused, 100 + episode, 150)
        fresh = gym.make(env_id, **make)
        expected, _ = _episode(fresh, 100 + episode, 150)
        fresh.close()
        assert got == expected, f"episode {episode}"
        totals = {k: totals[k] + counts[k] for k in totals}
    reused.close()
    if make["robot"] is TALLER:
        assert totals["tipped"] >= 20
    elif "arena_size" in make:
        assert totals["collided"] >= 5
