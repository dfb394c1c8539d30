"""Per-axis saturation of the reserve shield: the same limits as the line step, a different direction."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_model.config import ConfigError
from kiwi_model.generate import random_robots
from kiwi_model.spec import load_robot
from shields import ReserveShield, make_shield, velocity_reserve
from shields.reserve import acceleration_reserve, constraint_values
from shields.saturation import axis_caps

DT = 0.02
ROBOTS = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + random_robots(7, 4)


def _states(spec, rng, n):
    """Twists inside the speed polytope and random commands, corners of the action box included."""
    q = rng.uniform(-1.0, 1.0, (n, 3)) * np.array([1.0, 1.0, 4.0])
    q *= np.minimum(1.0, np.asarray(velocity_reserve(spec, q)))[:, None] * rng.uniform(0.0, 1.0, (n, 1))
    command = rng.choice([-1.0, 1.0], (n, 3)) * np.array([2.0, 2.0, 8.0])
    return q, command


@pytest.mark.parametrize("spec", ROBOTS, ids=lambda s: s.name)
def test_axis_steps_keep_every_limit_and_never_overshoot(spec):
    rng = np.random.default_rng(3)
    line, axis = ReserveShield(spec), ReserveShield(spec, saturation="axis")
    q, command = _states(spec, rng, 300)
    feasible_at_rest = (constraint_values(spec, q, np.zeros_like(q), line.margins)[0] <= 0.0).all(axis=-1)
    q, command = q[feasible_at_rest], command[feasible_at_rest]
    changed = 0
    for qi, ci in zip(q, command, strict=True):
        a, b = axis.filter(qi, None, ci, DT), line.filter(qi, None, ci, DT)
        xi = (a.twist - qi) / DT
        g0, g1 = constraint_values(spec, qi, xi, axis.margins)
        assert (g0 + g1 <= 1e-9 * (1.0 + np.abs(g0))).all()
        target = ci * min(1.0, float(velocity_reserve(spec, ci)))
        assert (np.abs(xi) <= np.abs((target - qi) / DT) * (1 + 1e-9) + 1e-9).all()
        changed += not np.array_equal(a.twist, b.twist)
    assert changed > len(q) // 2  # corner commands saturate: the two modes really differ


@pytest.mark.parametrize("spec", ROBOTS[:3], ids=lambda s: s.name)
def test_a_feasible_request_is_the_line_step(spec):
    rng = np.random.default_rng(5)
    line, axis = ReserveShield(spec), ReserveShield(spec, saturation="axis")
    for _ in range(50):
        q = rng.uniform(-0.2, 0.2, 3)
        command = q + rng.uniform(-1.0, 1.0, 3) * DT * 0.1 * axis_caps(spec, line.margins)
        if acceleration_reserve(spec, q, (command - q) / DT, line.margins) < 1.0:
            continue
        assert np.array_equal(axis.filter(q, None, command, DT).twist, line.filter(q, None, command, DT).twist)


def test_batch_equals_one_robot_at_a_time():
    spec = load_robot("kiwi_tall")
    shield = ReserveShield(spec, saturation="axis")
    q, command = _states(spec, np.random.default_rng(11), 64)
    batch = shield.filter(q, None, command, DT).twist
    one = np.array([shield.filter(qi, None, ci, DT).twist for qi, ci in zip(q, command, strict=True)])
    np.testing.assert_allclose(batch, one, rtol=0, atol=1e-12)


def _mean_speed(saturation: str, steps: int = 400) -> float:
    env = gym.make("KiwiDrive-v0", robot="kiwi", shield="reserve", shield_params={"saturation": saturation})
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    speed = 0.0
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(rng.choice([-1.0, 1.0], 3))
        speed += info["speed"]
        if terminated or truncated:
            env.reset()
    env.close()
    return speed / steps


def test_axis_saturation_wanders_further_under_commands_that_jump_every_step():
    # The line step brakes toward rest on every jump (a leaky integrator); the axis step does not.
    assert _mean_speed("axis") > 1.3 * _mean_speed("line")


def test_unknown_saturation_is_one_line_error():
    with pytest.raises(ConfigError, match="saturation"):
        make_shield("reserve", "kiwi", saturation="diagonal")
