"""observe_wheels=False: an observation whose size does not depend on the wheel count, the same entries otherwise."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the env ids)
from kiwi_env.env_config import OBSERVATION_OPTIONS, observation_options


@pytest.mark.parametrize("env_id", ["KiwiDrive-v0", "KiwiDriveObstacles-v0"])
def test_without_wheels_the_observation_is_the_same_size_on_every_robot(env_id):
    shapes = set()
    for robot in ("kiwi", "kiwi_tall", "omni4"):
        env = gym.make(env_id, robot=robot, observe_wheels=False)
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        shapes.add(env.observation_space.shape)
        env.close()
    assert len(shapes) == 1
    with_wheels = {gym.make(env_id, robot=r).observation_space.shape for r in ("kiwi", "omni4")}
    assert len(with_wheels) == 2  # the default keeps one entry per wheel


def test_leaving_the_wheels_out_leaves_every_other_entry_alone():
    full, lean = gym.make("KiwiDrive-v0", robot="omni4"), gym.make("KiwiDrive-v0", robot="omni4", observe_wheels=False)
    a, _ = full.reset(seed=3)
    b, _ = lean.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert np.array_equal(np.delete(a, slice(7, 11)), b)
        action = rng.uniform(-1, 1, 3).astype(np.float32)
        a, *_ = full.step(action)
        b, *_ = lean.step(action)


def test_observation_options_pick_what_shapes_the_observation():
    options = {"observe_wheels": False, "time_limit": 5.0, "observe_reserves": True}
    assert observation_options(options) == {"observe_wheels": False, "observe_reserves": True}
    assert set(OBSERVATION_OPTIONS) == {"observe_wheels", "observe_reserves"}
