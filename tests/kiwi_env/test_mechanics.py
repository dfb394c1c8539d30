"""Mechanics against MODEL.md's closed forms, single and batched."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kiwi_model import mechanics as M


@pytest.mark.parametrize("robot", ["kiwi", "kiwi_tall"])
def test_loads_at_rest_closed_form(robot, request):
    spec = request.getfixturevalue(robot)
    m, g, h = spec.mass, spec.gravity, spec.cog_height
    L = float(np.hypot(*spec.positions[0]))
    rng = np.random.default_rng(0)
    for _ in range(10):
        a = rng.normal(size=2)
        loads = M.wheel_loads(spec, np.zeros(3), np.array([a[0], a[1], 0.0]))
        for i in range(3):
            u = spec.positions[i] / L
            assert loads[i] == pytest.approx(m * g / 3 - 2 * m * h / (3 * L) * u @ a)


def test_forces_balance_newton_euler(kiwi_tall, omni4):
    rng = np.random.default_rng(1)
    for spec in (kiwi_tall, omni4):
        q, xi = rng.normal(size=3), rng.normal(size=3)
        F = M.wheel_forces(spec, q, xi)
        a = M.cog_acceleration(spec, q, xi)
        assert F @ spec.directions == pytest.approx(spec.mass * a)
        lever = spec.positions - np.asarray(spec.cog)
        moment = np.sum((lever[:, 0] * spec.directions[:, 1] - lever[:, 1] * spec.directions[:, 0]) * F)
        assert moment == pytest.approx(spec.yaw_inertia * xi[2])


def test_cog_acceleration_with_offset(kiwi_tall):
    import dataclasses

    spec = dataclasses.replace(kiwi_tall, cog=(0.03, -0.02))
    q, xi = np.array([0.5, -0.2, 1.5]), np.array([0.3, 0.4, -2.0])
    cx, cy = spec.cog
    expect = np.array(
        [xi[0] - q[2] * q[1] - xi[2] * cy - q[2] ** 2 * cx, xi[1] + q[2] * q[0] + xi[2] * cx - q[2] ** 2 * cy]
    )
    assert M.cog_acceleration(spec, q, xi) == pytest.approx(expect)
    loads = M.wheel_loads(spec, q, xi)
    assert loads.sum() == pytest.approx(spec.weight)
    rel = spec.positions - np.asarray(spec.cog)
    a = M.cog_acceleration(spec, q, xi)
    assert loads @ rel[:, 0] == pytest.approx(-spec.cog_height * spec.mass * a[0])


def test_torque_includes_wheel_inertia(kiwi):
    q, xi = np.zeros(3), np.array([1.0, 0.0, 0.0])
    tau = M.wheel_torques(kiwi, q, xi)
    F = M.wheel_forces(kiwi, q, xi)
    wdot = kiwi.jacobian @ xi / kiwi.wheel_radius
    assert tau == pytest.approx(kiwi.wheel_radius * F + kiwi.wheel_inertia * wdot)


def test_wheel_speed_round_trip_and_batches(kiwi, omni4):
    rng = np.random.default_rng(2)
    for spec in (kiwi, omni4):
        q = rng.normal(size=(50, 3))
        w = M.wheel_speeds(spec, q)
        assert w.shape == (50, spec.n_wheels)
        assert M.twist_from_wheel_speeds(spec, w) == pytest.approx(q)
        xi = rng.normal(size=(50, 3))
        batched = M.wheel_loads(spec, q, xi)
        single = np.array([M.wheel_loads(spec, q[k], xi[k]) for k in range(50)])
        assert np.array_equal(batched, single)


def test_torque_bounds_envelope(kiwi_tall):
    mot = kiwi_tall.motor
    lo, hi = M.torque_bounds(kiwi_tall, np.array([0.0, 30.0, -30.0]))
    assert hi[0] == pytest.approx(mot.peak_torque) and lo[0] == pytest.approx(-mot.peak_torque)
    line = mot.stall_torque * (1 - 30 / mot.no_load_speed)
    assert hi[1] == pytest.approx(line) and lo[1] == pytest.approx(-mot.peak_torque)
    assert hi[2] == pytest.approx(mot.peak_torque) and lo[2] == pytest.approx(-line)
    assert math.isclose(
        M.torque_bounds(kiwi_tall, np.array([10.0]), k_tau=0.5)[1][0], 0.5 * min(4.0, 6 * (1 - 10 / 36))
    )
