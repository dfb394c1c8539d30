"""The goto planner's heading choice: the move-time estimate and the turn it picks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.heading import DirectionLimits, best_turn, rest_to_rest_time
from agents.planners import GotoPlanner
from kiwi_env.envs import KiwiDriveEnv

SPEEDS = np.linspace(0.0, 2.0, 24)


def _const(x: float) -> np.ndarray:
    return np.full_like(SPEEDS, x)


def test_rest_to_rest_time_with_a_cruise_is_exact():
    a, b, top, dist = 2.0, 4.0, 1.5, 3.0
    expected = top / a + top / b + (dist - top**2 / (2 * a) - top**2 / (2 * b)) / top
    assert rest_to_rest_time(SPEEDS, _const(a), _const(b), top, dist) == pytest.approx(expected, rel=1e-12)


def test_rest_to_rest_time_without_a_cruise():
    a, b, dist = 2.0, 4.0, 0.3
    peak = math.sqrt(2 * dist * a * b / (a + b))  # below the top speed: no cruise
    expected = peak / a + peak / b
    assert rest_to_rest_time(SPEEDS, _const(a), _const(b), 1.9, dist) == pytest.approx(expected, rel=5e-3)


def test_rest_to_rest_time_is_slower_with_less_reserve():
    base = rest_to_rest_time(SPEEDS, _const(2.0), _const(2.0), 1.5, 1.0)
    assert rest_to_rest_time(SPEEDS, _const(1.0), _const(2.0), 1.5, 1.0) > base
    assert rest_to_rest_time(SPEEDS, _const(2.0), _const(1.0), 1.5, 1.0) > base
    assert rest_to_rest_time(SPEEDS, _const(2.0), _const(2.0), 1.0, 1.0) > base


def _two_directions(strong: int | None) -> DirectionLimits:
    """Eight directions, all alike but ``strong`` (if any), which brakes twice as hard."""
    angles = np.arange(8) * (math.pi / 4)
    decel = np.full((8, len(SPEEDS)), 2.0)
    if strong is not None:
        decel[strong] = 4.0
    return DirectionLimits(angles, SPEEDS, np.full(8, 1.5), np.full((8, len(SPEEDS)), 2.0), decel)


def test_best_turn_heads_for_the_strong_direction():
    # The goal at body 0 rad, the strong direction at +45°: turning the body by -45° puts the goal there.
    assert best_turn(_two_directions(1), 0.0, 2.0) == pytest.approx(math.radians(-45.0))
    assert best_turn(_two_directions(7), 0.0, 2.0) == pytest.approx(math.radians(45.0))


def test_best_turn_keeps_the_heading_when_nothing_is_gained():
    assert best_turn(_two_directions(None), math.radians(90.0), 2.0) == 0.0
    # The strong direction 135° away is out of reach (more than 90°): the nearest gain is none.
    assert best_turn(_two_directions(3), 0.0, 2.0) == 0.0


def test_reserve_limits_are_direction_aware_on_the_tall_kiwi():
    planner = GotoPlanner.from_env(KiwiDriveEnv(robot="kiwi_tall", shield="reserve"))
    lim = planner.direction_limits()
    at = {deg: lim.index(math.radians(deg)) for deg in (0, 30, 60)}
    # Braking while moving at 60° (toward a wheel's far side) is the strong direction, at 0° the weak one.
    assert lim.decel[at[60], 0] > 1.5 * lim.decel[at[0], 0]
    assert lim.top_speed[at[30]] < lim.top_speed[at[0]]
    assert lim.decel[at[0], 0] == pytest.approx(planner.decel(np.zeros(3), np.array([1.0, 0.0])))


def test_direction_limits_are_built_once_per_robot_margins_and_box():
    from agents import planners
    from agents.heading import direction_limits

    planners._DIRECTIONS.clear()
    first = GotoPlanner.from_env(KiwiDriveEnv(robot="kiwi_tall", shield="reserve")).direction_limits()
    again = GotoPlanner.from_env(KiwiDriveEnv(robot="kiwi_tall", shield="reserve")).direction_limits()
    assert again is first
    loose = GotoPlanner.from_env(KiwiDriveEnv(robot="kiwi_tall", shield="reserve", shield_params={"k_mu": 0.5}))
    box = GotoPlanner.from_env(KiwiDriveEnv(robot="kiwi_tall", shield="constant-safe"))
    other = GotoPlanner.from_env(KiwiDriveEnv(robot="kiwi", shield="reserve"))
    built = [p.direction_limits() for p in (loose, box, other)]
    assert all(b is not first for b in built) and len(planners._DIRECTIONS) == 4
    fresh = direction_limits(loose.top_speed, loose.accel, loose.decel)
    for field in ("top_speed", "accel", "decel"):
        np.testing.assert_array_equal(getattr(built[0], field), getattr(fresh, field))
    assert not np.array_equal(built[0].accel, first.accel)  # the margins are part of the key


def test_a_kept_turn_is_the_turn_computed_afresh(monkeypatch):
    from agents import heading

    env = KiwiDriveEnv(robot="kiwi_tall", shield="reserve")
    limits = GotoPlanner.from_env(env).direction_limits()
    rng = np.random.default_rng(5)
    asks = [(float(rng.uniform(-math.pi, math.pi)), float(rng.choice([0.4, 1.0, 3.0]))) for _ in range(40)]
    first = [best_turn(limits, a, d) for a, d in asks]
    assert first == [best_turn(limits, a, d) for a, d in asks]  # kept
    assert first == [heading._best_turn(limits, limits.index(a), d) for a, d in asks]  # and what a fresh search gives
    monkeypatch.setattr(heading, "_TURNS_KEPT", 8)  # bounded: the newest are kept
    limits.turns.clear()
    for a, d in asks:
        best_turn(limits, a, d + 1.0)
    assert len(limits.turns) == 8 and (limits.index(asks[-1][0]), asks[-1][1] + 1.0) in limits.turns
