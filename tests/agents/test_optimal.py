"""The time-optimal references: feasibility, the closed form, and the cache."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from agents.optimal import (
    reference_time,
    scenario_key,
    straight_line_optimal,
    time_optimal,
)
from shields.reserve import acceleration_reserve, velocity_reserve

N_SMALL = 16  # collocation intervals: enough to check the constraints, fast


def _goal(deg: float, dist: float) -> tuple[float, float]:
    a = math.radians(deg)
    return (dist * math.cos(a), dist * math.sin(a))


def _flat(spec):
    """No load transfer and a torque line that never binds below Ω_max: constant limits."""
    motor = dataclasses.replace(spec.motor, stall_torque=1e3)
    return dataclasses.replace(spec, cog_height=0.0, motor=motor)


@pytest.fixture(scope="module")
def tall_move(kiwi_tall):
    """A 1 m move on the tall robot toward a weak direction, where turning pays."""
    goal = _goal(30.0, 1.0)
    return goal, time_optimal(kiwi_tall, goal, n_intervals=N_SMALL)


def test_collocation_nodes_are_feasible(kiwi_tall, tall_move):
    _, traj = tall_move
    assert traj.success, traj.solver_status
    q, xi = traj.twist, traj.accel
    assert np.all(np.asarray(velocity_reserve(kiwi_tall, q)) >= 1 - 1e-6)
    # Nodes where ξ ≈ 0 give σ = +inf, which passes as it should.
    assert np.all(np.asarray(acceleration_reserve(kiwi_tall, q, xi)) >= 1 - 1e-3)


def test_collocation_reaches_goal_at_rest(tall_move):
    goal, traj = tall_move
    assert traj.pose[0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert traj.pose[-1, :2] == pytest.approx(goal, abs=1e-6)
    assert traj.twist[0] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert traj.twist[-1] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    assert traj.t[-1] == pytest.approx(traj.time)
    assert traj.pose.shape == traj.twist.shape == traj.accel.shape == (N_SMALL + 1, 3)


def test_collocation_kinematics_are_consistent(tall_move):
    """Trapezoidal integration of ẋ = R(θ) v, θ̇ = ω, q̇ = ξ reproduces the states."""
    _, traj = tall_move
    h = np.diff(traj.t)[:, None]
    np.testing.assert_allclose(traj.twist[1:], traj.twist[:-1] + h / 2 * (traj.accel[:-1] + traj.accel[1:]), atol=1e-7)
    th, v = traj.pose[:, 2], traj.twist
    world = np.column_stack(
        [np.cos(th) * v[:, 0] - np.sin(th) * v[:, 1], np.sin(th) * v[:, 0] + np.cos(th) * v[:, 1], v[:, 2]]
    )
    np.testing.assert_allclose(traj.pose[1:], traj.pose[:-1] + h / 2 * (world[:-1] + world[1:]), atol=1e-7)


def test_collocation_not_slower_than_straight_line(kiwi_tall, tall_move):
    goal, traj = tall_move
    line = straight_line_optimal(kiwi_tall, goal)
    assert traj.time <= 1.01 * line.time
    # Toward this weak direction, turning on the way is clearly faster.
    assert traj.time < 0.95 * line.time


def test_pure_translation_matches_straight_line(kiwi):
    """Toward a wheel of a flat kiwi, the best direction already: turning cannot help."""
    spec = _flat(kiwi)
    goal = _goal(0.0, 1.0)
    line = straight_line_optimal(spec, goal)
    traj = time_optimal(spec, goal, n_intervals=N_SMALL)
    assert traj.success
    assert traj.time <= 1.01 * line.time
    assert traj.time == pytest.approx(line.time, rel=0.02)


@pytest.mark.parametrize("deg", [0.0, 30.0, 77.0])
def test_straight_line_closed_form_triangle(kiwi, deg):
    """Constant, symmetric acceleration a and no binding top speed: T = 2 √(d / a)."""
    spec = _flat(kiwi)
    dist = 0.05
    u_body = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0])
    a = float(acceleration_reserve(spec, np.zeros(3), u_body))
    assert float(acceleration_reserve(spec, np.zeros(3), -u_body)) == pytest.approx(a)
    assert math.sqrt(a * dist) < float(velocity_reserve(spec, u_body))  # the peak speed stays below the limit
    traj = straight_line_optimal(spec, _goal(deg, dist), ds=1e-5)
    assert traj.time == pytest.approx(2 * math.sqrt(dist / a), rel=1e-3)
    assert traj.twist[-1] == pytest.approx([0.0, 0.0, 0.0])


def test_straight_line_closed_form_trapezoid(kiwi):
    """With a cruise at the top speed v: T = d / v + v / a."""
    spec = _flat(kiwi)
    u_body = np.array([1.0, 0.0, 0.0])
    a = float(acceleration_reserve(spec, np.zeros(3), u_body))
    v = float(velocity_reserve(spec, u_body))
    dist = 3.0
    assert v * v / a < dist
    traj = straight_line_optimal(spec, (dist, 0.0), ds=1e-4)
    assert traj.time == pytest.approx(dist / v + v / a, rel=1e-3)


def test_straight_line_respects_limits(kiwi_tall):
    traj = straight_line_optimal(kiwi_tall, _goal(45.0, 3.0), heading=0.3, ds=1e-2)
    assert np.all(np.asarray(velocity_reserve(kiwi_tall, traj.twist)) >= 1 - 1e-9)
    # The accel on the segment from node k holds at both its ends.
    sig_start = np.asarray(acceleration_reserve(kiwi_tall, traj.twist[:-1], traj.accel[:-1]))
    sig_end = np.asarray(acceleration_reserve(kiwi_tall, traj.twist[1:], traj.accel[:-1]))
    assert np.all(sig_start >= 1 - 1e-9)
    assert np.all(sig_end >= 1 - 1e-9)
    assert traj.pose[-1, :2] == pytest.approx(_goal(45.0, 3.0))
    assert np.all(traj.pose[:, 2] == 0.3)


def test_cache_round_trip(tmp_path, kiwi):
    path = tmp_path / "cache.json"
    goal = _goal(45.0, 0.5)
    first = reference_time(kiwi, goal, 0.0, "collocation", N_SMALL, cache_path=path)
    entries = json.loads(path.read_text())["entries"]
    assert len(entries) == 1
    key = scenario_key(kiwi, goal, 0.0, "collocation", N_SMALL)
    assert entries[key]["time"] == first
    # A hit reads the file: a doctored value comes back unchanged.
    entries[key]["time"] = 123.0
    path.write_text(json.dumps({"format": 1, "entries": entries}))
    assert reference_time(kiwi, goal, 0.0, "collocation", N_SMALL, cache_path=path) == 123.0
    line = reference_time(kiwi, goal, 0.0, "straight_line", cache_path=path)
    assert len(json.loads(path.read_text())["entries"]) == 2
    assert first <= 1.01 * line
    assert not list(tmp_path.glob("*.tmp"))  # the atomic write leaves no temp file


def test_cache_key_follows_physics_not_name(kiwi):
    goal = (1.0, 0.0)
    base = scenario_key(kiwi, goal)
    assert scenario_key(dataclasses.replace(kiwi, name="renamed"), goal) == base
    assert scenario_key(dataclasses.replace(kiwi, mass=kiwi.mass + 0.1), goal) != base
    assert scenario_key(kiwi, (1.0, 0.00001)) == base  # rounded to 0.1 mm
    assert scenario_key(kiwi, (1.0, 0.001)) != base
    assert scenario_key(kiwi, goal, 0.5) != base
    assert scenario_key(kiwi, goal, method="straight_line") != base
    assert scenario_key(kiwi, goal, n_intervals=20) != base


def test_unknown_method_lists_choices(kiwi):
    with pytest.raises(ValueError, match="collocation, straight_line"):
        scenario_key(kiwi, (1.0, 0.0), method="rrt")


def test_new_reference_times_go_to_the_user_cache_never_the_package(tmp_path, monkeypatch, kiwi):
    from agents.optimal import default_cache_path, reference_time, user_cache_path
    from kiwi_model.config import replace

    monkeypatch.setenv("KIWI_CACHE_DIR", str(tmp_path))
    shipped = default_cache_path().read_bytes()
    heavier = replace(kiwi, mass=kiwi.mass * 1.1)  # a robot the committed cache does not hold
    t = reference_time(heavier, (1.0, 0.0), 0.0, method="straight_line")
    assert default_cache_path().read_bytes() == shipped
    assert user_cache_path() == tmp_path / "reference_cache.json" and user_cache_path().is_file()
    assert reference_time(heavier, (1.0, 0.0), 0.0, method="straight_line") == t  # read back from there
