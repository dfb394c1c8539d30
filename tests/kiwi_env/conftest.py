"""Fixtures of the simulator and env tests."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the envs)


def _bits(info: dict) -> list:
    """An info dict as exact values (arrays as bytes, floats by repr, which round-trips)."""
    return [(k, v.tobytes() if isinstance(v, np.ndarray) else repr(v)) for k, v in info.items()]


@pytest.fixture
def exact_rollout(monkeypatch) -> Callable[..., list]:
    """``rollout(env_id, shield, seed, steps, kernels)``: every observation, reward and info of a seeded
    random-action run as exact values, with ``KIWI_KERNELS=kernels`` (checked to take effect)."""

    def rollout(env_id: str, shield: str, seed: int, steps: int, kernels: str) -> list:
        monkeypatch.setenv("KIWI_KERNELS", kernels)
        env = gym.make(env_id, shield=shield)
        assert (env.unwrapped.sim._kernels is not None) == (kernels == "numba")
        obs, info = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [(obs.tobytes(), _bits(info))]
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            out.append((obs.tobytes(), repr(reward), terminated, truncated, _bits(info)))
            if terminated or truncated:
                obs, info = env.reset()
                out.append((obs.tobytes(), _bits(info)))
        env.close()
        return out

    return rollout
