"""The constant-limit baselines: the safe box never violates, the datasheet box does on a tall robot."""

from __future__ import annotations

import numpy as np
import pytest

from shields import (
    ConstantLimitShield,
    LimitBox,
    NoShield,
    acceleration_reserve,
    datasheet_box,
    safe_box,
    velocity_reserve,
)
from shields.constant import axis_maxima

DT = 0.02


@pytest.mark.parametrize("robot", ["kiwi", "kiwi_tall", "omni4"])
def test_safe_box_never_violates(robot, request):
    spec = request.getfixturevalue(robot)
    box = safe_box(spec)
    rng = np.random.default_rng(3)
    v = np.asarray(box.max_velocity)
    a = np.asarray(box.max_accel)
    q = rng.uniform(-1, 1, size=(20000, 3)) * v
    xi = rng.uniform(-1, 1, size=(20000, 3)) * a
    assert np.min(velocity_reserve(spec, q)) >= 1.0
    assert np.min(acceleration_reserve(spec, q, xi)) >= 1.0


def test_safe_box_is_kept_by_the_robots_fields():
    # Every env loads its robot anew: a box is kept by the robot's fields, so an equal robot gets it at once,
    # and a robot that differs in any field gets its own.
    import dataclasses

    from kiwi_model.spec import load_robot

    safe_box.cache_clear()
    first = safe_box(load_robot("kiwi_tall"))
    assert safe_box(load_robot("kiwi_tall")) is first
    higher = dataclasses.replace(load_robot("kiwi_tall"), cog_height=0.3)
    assert safe_box(higher) != first and safe_box(higher).max_accel[0] < first.max_accel[0]
    safe_box.cache_clear()
    assert safe_box(load_robot("kiwi_tall")) == first  # computed afresh: the same box


def test_safe_shield_outputs_stay_feasible(kiwi_tall):
    shield = ConstantLimitShield(kiwi_tall, safe_box(kiwi_tall))
    rng = np.random.default_rng(4)
    q = np.zeros(3)
    for _ in range(300):
        res = shield.filter(q, None, rng.uniform(-3, 3, size=3), DT)
        assert acceleration_reserve(kiwi_tall, q, (res.twist - q) / DT) >= 1.0
        q = res.twist


def test_datasheet_box_violates_on_tall(kiwi_tall):
    box = datasheet_box(kiwi_tall)
    # Accelerating away from wheel 0 at the data-sheet rate slips: σ < 1.
    assert acceleration_reserve(kiwi_tall, np.zeros(3), np.array([-box.max_accel[0], 0, 0])) < 1.0
    assert box.max_velocity[0] == pytest.approx(axis_maxima(kiwi_tall)[0])


def test_nav2_semantics(kiwi):
    box = LimitBox((1.0, 1.0, 2.0), (1.0, 2.0, 4.0), (3.0, 3.0, 6.0))
    sh = ConstantLimitShield(kiwi, box)
    res = sh.filter(np.zeros(3), None, np.array([5.0, -5.0, 0.0]), 0.1)
    assert res.twist == pytest.approx([0.1, -0.2, 0.0])  # each axis: its own accel
    res = sh.filter(np.array([0.5, 0.0, 0.0]), None, np.zeros(3), 0.1)
    assert res.twist == pytest.approx([0.2, 0.0, 0.0])  # decel limit 3 m/s²
    assert res.report.binding_name == "box"
    scaled = ConstantLimitShield(kiwi, box, scale_velocities=True)
    res = scaled.filter(np.zeros(3), None, np.array([2.0, 1.0, 0.0]), 0.1)
    assert res.twist[0] / res.twist[1] == pytest.approx(2.0)  # direction kept


def test_no_shield_clips_wheels(kiwi_tall):
    res = NoShield(kiwi_tall).filter(np.zeros(3), None, np.array([5.0, 0, 0]), DT)
    assert np.max(np.abs(res.wheel_setpoints)) == pytest.approx(kiwi_tall.motor.max_speed)
    res = NoShield(kiwi_tall).filter(np.zeros(3), None, np.array([0.5, 0, 0]), DT)
    assert res.twist == pytest.approx([0.5, 0, 0]) and not res.report.intervened
