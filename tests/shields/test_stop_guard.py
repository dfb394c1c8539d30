"""The stopping distance and the stop guard, on their own (the env's closed loop is tested with the env)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kiwi_model.config import ConfigError
from shields import StopGuard, make_pipeline, make_shield, shield_margins, stopping_distance
from shields.stopping import braking_profile, constant_decel_distance

DT = 0.02


def _dirs(n: int = 36) -> np.ndarray:
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=-1)


def test_braking_distance_depends_on_direction(kiwi_tall):
    d = np.asarray(stopping_distance(kiwi_tall, 1.0 * _dirs(), shield_margins(kiwi_tall)).distance)
    assert np.all(np.isfinite(d)) and np.all(d > 0)
    assert d.max() / d.min() > 1.4  # the tall robot's load transfer: weak and strong braking sides


def test_single_equals_batch_and_grows_with_speed(kiwi):
    qs = np.array([[0.2, 0.1, 0.5], [0.6, -0.3, 1.0], [1.0, 0.2, -2.0]])
    batch = stopping_distance(kiwi, qs, reaction_time=0.04)
    for k, q in enumerate(qs):
        one = stopping_distance(kiwi, q, reaction_time=0.04)
        assert one.distance == batch.distance[k] and one.time == batch.time[k]
    slow = np.asarray(stopping_distance(kiwi, 0.5 * qs).distance)
    assert np.all(slow < np.asarray(stopping_distance(kiwi, qs).distance))
    assert stopping_distance(kiwi, np.zeros(3)).distance == 0.0
    spin = stopping_distance(kiwi, np.array([0.0, 0.0, 3.0]))
    assert spin.distance == 0.0 and spin.time > 0  # no translation, but it takes time to stop spinning


def test_reaction_time_adds_its_distance(kiwi):
    q = np.array([0.8, 0.0, 0.0])
    base = stopping_distance(kiwi, q).distance
    assert stopping_distance(kiwi, q, reaction_time=0.1).distance == pytest.approx(base + 0.08, rel=1e-12)
    with pytest.raises(ValueError, match="reaction_time"):
        stopping_distance(kiwi, q, reaction_time=-1.0)


@pytest.mark.parametrize("robot", ["kiwi", "kiwi_tall"])
def test_the_shield_brakes_within_the_estimate(robot, request):
    # Brake with the reserve shield itself (a fine period): the distance is never longer than estimated.
    spec = request.getfixturevalue(robot)
    shield = make_shield("reserve", spec)
    dt = 0.002
    for q0 in 0.9 * _dirs(12) + np.array([0.0, 0.0, 0.5]):
        estimate = stopping_distance(spec, q0, shield.margins).distance
        q, travelled = q0.copy(), 0.0
        for _ in range(5000):
            nxt = shield.filter(q, None, np.zeros(3), dt).twist
            travelled += 0.5 * (math.hypot(q[0], q[1]) + math.hypot(nxt[0], nxt[1])) * dt
            q = nxt
            if not np.any(q):
                break
        assert not np.any(q)
        assert travelled <= estimate * 1.001 + 1e-6, (q0, travelled, estimate)
        assert travelled >= 0.8 * estimate  # and the estimate is not a wild overshoot


def test_profile_is_monotone(kiwi_tall):
    prof = braking_profile(kiwi_tall, np.array([1.0, -0.5, 2.0]), shield_margins(kiwi_tall))
    assert prof.distance[0] == 0.0 and np.all(np.diff(prof.distance) >= 0) and np.all(np.diff(prof.time) > 0)


def _guard(spec, model="reserve", ranges=None, **kw):
    g = StopGuard(make_shield("reserve", spec), model=model, **kw)
    g.sense(np.full(24, 3.0) if ranges is None else ranges)
    return g


def test_guard_slows_toward_a_wall_and_not_along_it(kiwi_tall):
    ranges = np.full(24, 3.0)
    ranges[0] = 0.5  # a reading straight ahead (+x)
    g = _guard(kiwi_tall, ranges=ranges)
    fast = np.array([1.5, 0.0, 0.0])
    assert g.scale(fast, DT) < 0.5
    assert g.scale(np.array([0.0, 1.5, 0.0]), DT) == 1.0
    assert g.scale(-fast, DT) == 1.0  # away from it
    assert g.scale(np.array([0.0, 0.0, 5.0]), DT) == 1.0  # spinning in place
    # Closer means slower.
    scales = []
    for r in (1.5, 1.0, 0.6, 0.4):
        ranges[0] = r
        g.sense(ranges)
        scales.append(g.scale(fast, DT))
    assert scales == sorted(scales, reverse=True) and scales[-1] < scales[0]


def test_guarded_command_stops_within_the_free_distance(kiwi_tall):
    ranges = np.full(24, 3.0)
    ranges[6] = 0.9  # ahead along +y
    g = _guard(kiwi_tall, ranges=ranges)
    c = np.array([0.0, 2.0, 0.0])
    beta = g.scale(c, DT)
    room = g.free_distance(np.array([0.0, 1.0]))
    need = stopping_distance(kiwi_tall, beta * c, g.margins, reaction_time=2 * DT).distance
    assert need <= room * (1 + 1e-9)
    assert need >= 0.9 * room  # the guard uses the room, it does not waste it


def test_reserve_model_is_faster_where_braking_is_strong(kiwi_tall):
    # The same free distance in every direction: the constant model allows one speed, the reserve model more
    # wherever the robot brakes better than in its weakest direction.
    ranges = np.full(24, 0.8)
    res, const = _guard(kiwi_tall, ranges=ranges), _guard(kiwi_tall, "constant", ranges=ranges)
    gains = [res.scale(2.0 * d, DT) / const.scale(2.0 * d, DT) for d in _dirs(12)]
    assert max(gains) > 1.1


def test_constant_model_matches_its_formula(kiwi):
    ranges = np.full(24, 3.0)
    ranges[0] = 1.0
    g = _guard(kiwi, "constant", ranges=ranges, max_decel=-1.5, reaction_time=0.05)  # Nav2 writes decel < 0
    assert g.max_decel == 1.5
    c = np.array([1.7, 0.0, 0.0])
    v = g.scale(c, DT) * 1.7
    assert v < 1.7
    room = g.free_distance(np.array([1.0, 0.0]))
    assert float(constant_decel_distance(v, 1.5, 0.05)) == pytest.approx(room, rel=1e-9)


def test_bad_readings_fail_safe(kiwi):
    g = _guard(kiwi)
    ranges = np.full(24, 3.0)
    ranges[0] = np.nan
    ranges[12] = -1.0
    g.sense(ranges)
    assert g.scale(np.array([1.0, 0.0, 0.0]), DT) == 0.0  # toward the NaN reading: stop
    assert g.scale(np.array([-1.0, 0.0, 0.0]), DT) == 0.0  # toward the negative one
    assert g.scale(np.array([0.0, 1.0, 0.0]), DT) > 0.5  # sideways stays free
    with pytest.raises(ValueError, match="shape"):
        g.sense(np.ones(5))
    fresh = StopGuard(make_shield("reserve", kiwi))
    with pytest.raises(RuntimeError, match="sense"):
        fresh.filter(np.zeros(3), None, np.ones(3), DT)
    with pytest.raises(ValueError, match="one robot"):
        g.filter(np.zeros((2, 3)), None, np.ones((2, 3)), DT)
    out = g.filter(np.zeros(3), None, np.array([np.nan, 0.0, 0.0]), DT)
    assert np.all(np.isfinite(out.twist))


def test_report_names_the_guard(kiwi_tall):
    ranges = np.full(24, 3.0)
    ranges[0] = 0.5
    g = _guard(kiwi_tall, ranges=ranges)
    c = np.array([1.0, 0.0, 0.0])
    beta = g.scale(c, DT)
    assert 0 < beta < 1
    rep = g.filter(0.99 * beta * c, None, c, DT).report  # near the guard's speed: only the guard binds
    assert rep.intervened and rep.binding_name == "stop"
    assert rep.correction == pytest.approx(1.0 - beta)


def test_names_and_parameters(kiwi):
    assert make_shield("reserve+stop", kiwi).name == "reserve+stop"
    assert make_shield("reserve", kiwi, stop_guard=True).name == "reserve+stop"
    assert make_shield("constant-safe+stop-const", kiwi).name == "constant-safe+stop-const"
    pipe = make_pipeline("reserve+stop", kiwi, command_delay=2, stop_clearance=0.1)
    assert isinstance(pipe, StopGuard) and pipe.clearance == 0.1 and pipe.estimator.config.command_delay == 2
    assert pipe._reaction(DT) == pytest.approx(4 * DT)
    for bad, field in (
        ({"stop_clearance": -1}, "stop_clearance"),
        ({"stop_clearance": float("nan")}, "stop_clearance"),
        ({"stop_rays": 2}, "stop_rays"),
        ({"stop_decel": 1.0}, "stop_decel"),  # the reserve model has no constant deceleration
        ({"stop_guard": "fast"}, "stop_model"),
    ):
        with pytest.raises(ConfigError, match=field):
            make_pipeline("reserve+stop" if "stop_guard" not in bad else "reserve", kiwi, **bad)
    with pytest.raises(ConfigError, match="stop_clearance"):
        make_shield("reserve", kiwi, stop_clearance=0.1)  # a guard option without a guard


def test_current_motion_toward_a_reading_brakes_and_rest_at_a_wall_is_free(kiwi_tall):
    ranges = np.full(24, 3.0)
    ranges[0] = 0.45  # a wall just ahead (+x)
    g = _guard(kiwi_tall, ranges=ranges)
    fast_in = np.array([1.0, 0.0, 0.0])
    away = np.array([-0.5, 0.3, 0.0])
    # Heading in too fast while the command turns away: the guard brakes along the motion instead.
    res = g.filter(fast_in, None, away, DT)
    assert res.report.intervened and 0 < res.twist[0] < fast_in[0] and abs(res.twist[1]) < 1e-9
    # Resting against the wall with odometry jitter toward it: driving away is not blocked.
    ranges[0] = 0.0
    g.sense(ranges)
    res = g.filter(np.array([1e-4, 0.0, 0.0]), None, away, DT)
    assert res.twist[0] < 0 and res.report.binding_name != "stop"
