"""QPShield: a feasible projection onto the reserve shield's set (both ends of the period), and a working shield."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_model import mechanics
from kiwi_model.config import ConfigError
from kiwi_model.generate import random_robots
from kiwi_model.spec import load_robot
from kiwi_tools.stress import RolloutTask, run_rollout
from shields import (
    BINDING_NAMES,
    ReserveShield,
    acceleration_reserve,
    make_shield,
    shield_margins,
    velocity_reserve,
)
from shields.qp import QPShield
from shields.reserve import constraint_values

DT = 0.02
ROBOTS = ["kiwi", "kiwi_tall", "omni4"]
#: Generated robots (3-6 wheels, CoG offsets, torque- or grip-bound motors): the QP must hold on any spec.
RANDOM = random_robots(0, 6)


def _states(spec, rng, count, scale=0.5):
    """Twists inside the velocity polytope and commands of all sizes."""
    q = rng.normal(size=(count, 3)) * scale
    q *= np.minimum(1.0, np.asarray(velocity_reserve(spec, q)))[:, None] * rng.uniform(0.2, 1.0, (count, 1))
    qc = rng.normal(size=(count, 3)) * rng.choice([0.05, 0.5, 2.0], (count, 1))
    return q, qc


@pytest.mark.parametrize("robot", ROBOTS)
def test_output_is_feasible_and_no_larger_than_reserve(robot, request):
    spec = request.getfixturevalue(robot)
    qp, reserve = QPShield(spec), ReserveShield(spec)
    rng = np.random.default_rng(1)
    solved = 0
    for q, qc in zip(*_states(spec, rng, 150), strict=True):
        res = qp.filter(q, None, qc, DT)
        assert np.isfinite(res.twist).all()
        assert velocity_reserve(spec, res.twist) >= 1 - 1e-6
        if res.report.state_infeasible:
            continue
        solved += 1
        assert acceleration_reserve(spec, q, (res.twist - q) / DT, qp.margins) >= 1 - 1e-4
        ref = reserve.filter(q, None, qc, DT)
        # The minimum-norm projection never corrects more than the scaling does.
        assert res.report.correction <= ref.report.correction + 1e-6
    assert solved > 100
    assert qp.stats["solves"] > 50, "the QP itself must be exercised, not only the pass-through"


@pytest.mark.parametrize("robot", ROBOTS)
def test_feasible_command_passes_unchanged(robot, request):
    spec = request.getfixturevalue(robot)
    qp, reserve = QPShield(spec), ReserveShield(spec)
    rng = np.random.default_rng(2)
    for q, qc in zip(*_states(spec, rng, 60), strict=True):
        ref = reserve.filter(q, None, qc, DT)
        if ref.report.state_infeasible:
            continue
        # Part of the way to a feasible next twist is feasible (the set is convex and holds q).
        inside = q + 0.9 * (ref.twist - q)
        res = qp.filter(q, None, inside, DT)
        np.testing.assert_allclose(res.twist, inside, atol=1e-6)
        assert not res.report.intervened
        assert res.report.binding_name == "none"


def test_infeasible_command_is_projected_not_scaled(kiwi_tall):
    # A command whose acceleration is too large: the projection differs from the
    # reserve shield's scaling (it need not keep the direction) and is closer.
    qp, reserve = QPShield(kiwi_tall), ReserveShield(kiwi_tall)
    q, qc = np.array([0.2, 0.0, 0.0]), np.array([1.0, 0.8, 1.5])
    res, ref = qp.filter(q, None, qc, DT), reserve.filter(q, None, qc, DT)
    assert res.report.intervened and res.report.sigma < 1
    assert res.report.correction < ref.report.correction - 1e-4
    assert res.report.binding_name in ("slip", "tipover", "torque", "wheel_speed")
    assert 0 <= res.report.binding_wheel < kiwi_tall.n_wheels


def test_infeasible_state_falls_back_to_braking(kiwi):
    # Spinning past the motors' no-load speed: no feasible next twist exists.
    q = np.array([0.0, 0.0, 10.0])
    res = QPShield(kiwi).filter(q, None, np.array([1.0, 0.0, 10.0]), DT)
    ref = ReserveShield(kiwi).filter(q, None, np.array([1.0, 0.0, 10.0]), DT)
    assert res.report.state_infeasible
    np.testing.assert_array_equal(res.twist, ref.twist)
    assert np.linalg.norm(res.twist) <= np.linalg.norm(q)


def test_state_past_the_speed_limit_takes_the_reserve_pull_back_in(kiwi_tall):
    # An odometry reading outside the wheel-speed polytope: the reserve shield's pull back in, step for step.
    top = velocity_reserve(kiwi_tall, np.array([1.0, 0.0, 0.0]))
    q, qc = np.array([1.02 * top, 0.0, 0.0]), np.array([top, 0.3, 0.0])
    res, ref = QPShield(kiwi_tall).filter(q, None, qc, DT), ReserveShield(kiwi_tall).filter(q, None, qc, DT)
    np.testing.assert_array_equal(res.twist, ref.twist)
    assert velocity_reserve(kiwi_tall, res.twist) > velocity_reserve(kiwi_tall, q)


def test_non_finite_inputs_never_return_nan(kiwi_tall):
    qp = QPShield(kiwi_tall)
    for q, qc in [
        (np.array([np.nan, 0, 0]), np.ones(3)),
        (np.zeros(3), np.array([np.inf, 0, 0])),
        (np.array([np.inf, -np.inf, np.nan]), np.array([np.nan, np.nan, np.nan])),
    ]:
        res = qp.filter(q, None, qc, DT)
        assert np.isfinite(res.twist).all() and np.isfinite(res.wheel_setpoints).all()


def test_batch_matches_one_at_a_time(kiwi_tall):
    rng = np.random.default_rng(3)
    q, qc = _states(kiwi_tall, rng, 12)
    batch = QPShield(kiwi_tall).filter(q, None, qc, DT)
    one = QPShield(kiwi_tall)
    assert batch.twist.shape == (12, 3) and batch.wheel_setpoints.shape == (12, 3)
    for k in (*range(12), 3, 0):  # each robot's answer is its own alone, whatever was solved before
        r = one.filter(q[k], None, qc[k], DT)
        np.testing.assert_array_equal(r.twist, batch.twist[k])
        assert r.report.binding == batch.report.binding[k]


def test_another_period_updates_the_problem(kiwi_tall):
    qp = QPShield(kiwi_tall, dt=DT)
    q, qc = np.array([0.1, 0.0, 0.0]), np.array([1.2, -0.5, 0.5])
    for dt in (DT, 0.05, DT):
        res = qp.filter(q, None, qc, dt)
        assert acceleration_reserve(kiwi_tall, q, (res.twist - q) / dt, qp.margins) >= 1 - 1e-4
        assert res.report.intervened


def test_make_shield_and_errors(kiwi):
    assert make_shield("qp", kiwi).name == "qp"
    assert make_shield("qp", kiwi, dt=0.02).dt == 0.02
    with pytest.raises(ValueError, match="dt"):
        make_shield("qp", kiwi, dt=-1.0)


def test_env_steps_with_the_qp_shield():
    env = gym.make("KiwiDrive-v0", shield="qp")
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(30):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert math.isfinite(reward)
        assert info["binding"] in BINDING_NAMES
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()


def _worst_row(spec, margins, q, w, x, dt):
    """The largest of the reserve shield's rows for the step q -> x: at q with ξ, at x with ξ and with none."""
    xi = (x - q) / dt
    g0, g1 = constraint_values(spec, q, xi, margins, w)
    e0, e1 = constraint_values(spec, x, xi, margins, mechanics.wheel_speeds(spec, x))
    return float(max(np.max(g0 + g1), np.max(e0), np.max(e0 + e1)))


def _corner_commands(spec, rng, count):
    """What the env sends under random corner actions: each axis at ±its top speed (λ of the unit axis)."""
    top = np.array([velocity_reserve(spec, e) for e in np.eye(3)])
    return (rng.integers(0, 2, size=(count, 3)) * 2.0 - 1.0) * top * rng.choice([0.3, 1.0], (count, 1))


@pytest.mark.parametrize("spec", [pytest.param(s, id=s.name) for s in RANDOM])
def test_output_holds_the_reserve_rows_at_both_ends_of_the_period(spec):
    # The rows the reserve shield enforces, with the shield's margins: at the current twist with the
    # planned ξ, and at the next twist both with ξ applied and with none (docs/model.md).
    qp = QPShield(spec)
    assert qp.margins == shield_margins(spec)
    rng = np.random.default_rng(4)
    q, qc = _states(spec, rng, 120)
    qc[::2] = _corner_commands(spec, rng, 60)
    checked = 0
    for qk, qck in zip(q, qc, strict=True):
        res = qp.filter(qk, None, qck, DT)
        assert velocity_reserve(spec, res.twist) >= 1 - 1e-9
        if res.report.state_infeasible:
            continue  # the reserve shield's recovery: nothing is feasible from here
        checked += 1
        w = mechanics.wheel_speeds(spec, qk)
        assert _worst_row(spec, qp.margins, qk, w, res.twist, DT) <= 1e-7, (qk, qck, res.twist)
    assert checked > 60
    assert qp.stats["solves"] > 20


@pytest.mark.parametrize("robot", ROBOTS)
def test_spinning_plan_holds_at_the_end_of_the_period(robot, request):
    # Spinning with a corner command: the projection keeps most of the yaw rate, and the velocity
    # terms and the torque-speed line at the next twist are what a plan checked only at q breaks.
    spec = request.getfixturevalue(robot)
    qp = QPShield(spec)
    top = np.array([velocity_reserve(spec, e) for e in np.eye(3)])
    q = np.array([0.06, 0.0, -0.6 * top[2]])
    for sign in ([1, 1, 1], [-1, -1, -1], [-1, 1, 1], [1, -1, -1]):
        res = qp.filter(q, None, np.array(sign) * top, DT)
        assert _worst_row(spec, qp.margins, q, mechanics.wheel_speeds(spec, q), res.twist, DT) <= 1e-7


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_closed_loop_never_tips_or_slides_where_reserve_does_not(robot, request):
    # kiwi stress's protocol at a small size: corner actions redrawn every step through both shields
    # (the same action stream), clean encoders; sliding counted away from wall crashes.
    spec = request.getfixturevalue(robot)
    rows = {
        name: run_rollout(RolloutTask(0, ROBOTS.index(robot), spec, name, 1, "clean", 300, 0))
        for name in ("reserve", "qp")
    }
    assert rows["qp"].tipovers == 0
    assert rows["qp"].sliding_free_steps <= 2 * rows["reserve"].sliding_free_steps


def test_qp_takes_margins_in_the_reserve_shields_forms():
    """A mapping, the fields themselves, or a Margins; the fields not given keep the spec's defaults."""
    from shields import Margins

    spec = load_robot("kiwi")
    default = shield_margins(spec)
    for params in ({"margins": {"k_mu": 0.7}}, {"k_mu": 0.7}):
        assert make_shield("qp", spec, **params).margins == dataclasses.replace(default, k_mu=0.7)
    assert make_shield("qp", spec, margins=Margins()).margins == Margins()
    with pytest.raises(ConfigError, match=r"k_mu: give margins either as Margins or as"):
        make_shield("qp", spec, margins=Margins(), k_mu=0.7)
