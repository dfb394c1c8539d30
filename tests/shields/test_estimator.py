"""The state estimator in front of the shields: its three modes, the delay bookkeeping, reset, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kiwi_model import ConfigError
from kiwi_model.config import build
from shields import EstimatorConfig, StateEstimator, make_pipeline, make_shield
from shields.estimator import kalman_gain


def est(spec, **cfg) -> StateEstimator:
    e = StateEstimator(spec, build(EstimatorConfig, cfg, "test"))
    e.reset(np.zeros(spec.n_wheels))
    return e


def test_closed_loop_plans_from_the_reading(kiwi):
    e = est(kiwi, feedback="closed_loop")
    z = np.array([1.0, -2.0, 0.5])
    e.commit(np.array([3.0, 3.0, 3.0]))
    _, w = e.predict(z)
    assert w == pytest.approx(z)


def test_open_loop_plans_from_the_last_setpoint_whatever_the_reading(kiwi):
    e = est(kiwi, feedback="open_loop")
    u = np.array([3.0, -1.0, 2.0])
    e.commit(u)
    _, w = e.predict(np.array([9.0, 9.0, 9.0]))
    assert w == pytest.approx(u)


def test_estimator_compares_the_reading_with_the_setpoint_it_reflects(kiwi):
    # Delay 2: the reading at call k reflects the setpoint sent at k - 3; the prediction starts at k - 1's.
    e = est(kiwi, feedback="estimator", command_delay=2, deadband=0.0)  # clean encoders: gain 1
    sent = [np.full(3, float(k)) for k in range(1, 6)]
    for u in sent[:4]:
        e.predict(np.zeros(3))
        e.commit(u)
    _, w = e.predict(sent[1] + 0.25)  # the drives hold setpoint 2, 0.25 rad/s fast
    assert w == pytest.approx(sent[3] + 0.25)


def test_estimator_deadband_keeps_small_errors_out_of_the_plan(kiwi):
    e = est(kiwi, feedback="estimator", deadband=0.5)
    e.commit(np.ones(3))
    _, w = e.predict(np.ones(3) + np.array([0.3, -0.4, 0.9]))
    assert w == pytest.approx(np.ones(3) + np.array([0.0, 0.0, 0.4]))


def test_kalman_gain_limits():
    assert kalman_gain(0.1, 0.0) == 1.0
    assert 0 < kalman_gain(0.1, 0.3) < kalman_gain(0.1, 0.1) < 1
    assert kalman_gain(0.1, 1e6) < 1e-6


def test_reset_forgets_and_takes_what_the_drives_hold(kiwi):
    e = est(kiwi, feedback="open_loop")
    e.commit(np.full(3, 5.0))
    e.reset(np.zeros(3))
    _, w = e.predict(np.full(3, 0.3))  # a noisy first reading does not enter the plan
    assert w == pytest.approx(np.zeros(3))
    e.reset()
    _, w = e.predict(np.full(3, 0.3))  # without knowing the drives: the reading stands in
    assert w == pytest.approx(np.full(3, 0.3))


def test_non_finite_reading_passes_through_and_the_shield_stops(kiwi):
    pipe = make_pipeline("reserve", kiwi)
    pipe.reset(np.zeros(3))
    res = pipe.filter(np.full(3, math.nan), np.full(3, math.nan), np.array([1.0, 0, 0]), 0.02)
    assert np.all(res.twist == 0) and res.report.state_infeasible


def test_pipeline_open_loop_accelerates_from_its_own_setpoints(kiwi_tall):
    pipe = make_pipeline("reserve", kiwi_tall)
    pipe.reset(np.zeros(3))
    core = make_shield("reserve", kiwi_tall)
    q = np.zeros(3)
    for _ in range(3):  # the reading says rest every time; the plan goes on from the setpoints
        res = pipe.filter(np.zeros(3), np.zeros(3), np.array([2.0, 0, 0]), 0.02)
        q = core.filter(q, None, np.array([2.0, 0, 0]), 0.02).twist
    assert res.twist == pytest.approx(q)


@pytest.mark.parametrize(
    ("cfg", "words"),
    [
        ({"feedback": "closed"}, "feedback: unknown feedback mode 'closed'"),
        ({"command_delay": -1}, "command_delay: must be 0..50"),
        ({"encoder_noise": -0.1}, "encoder_noise: must be a finite number >= 0"),
        ({"deadband": math.inf}, "deadband"),
        ({"max_jerk": -1.0}, "max_jerk"),
    ],
)
def test_bad_options_name_the_field(kiwi, cfg, words):
    with pytest.raises(ConfigError, match=words):
        make_pipeline("reserve", kiwi, **cfg)


def test_make_shield_points_estimator_options_to_the_pipeline(kiwi):
    with pytest.raises(ConfigError, match="make_pipeline"):
        make_shield("reserve", kiwi, feedback="open_loop")
