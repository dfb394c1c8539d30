"""Scripted planners: goto reaches and stops without overshoot under every shield; the path planner avoids obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.planners import GotoPlanner, PathPlanner, make_planner
from kiwi_env.envs import KiwiDriveEnv, KiwiDriveObstaclesEnv


def _drive(env, planner, options=None, seed=0):
    obs, _ = env.reset(seed=seed, options=options)
    planner.reset()
    start = env.sim.pose[:2].copy()
    goal = env.goal.copy()
    u = (goal - start) / np.linalg.norm(goal - start)
    overshoot = 0.0
    while True:
        obs, _, term, trunc, info = env.step(planner(obs))
        overshoot = max(overshoot, float((env.sim.pose[:2] - goal) @ u))
        if term or trunc:
            return info, overshoot


@pytest.mark.parametrize("shield", ["reserve", "constant-safe"])
@pytest.mark.parametrize("deg", [0, 90, 200])
def test_goto_stops_at_goal_without_overshoot(shield, deg):
    env = KiwiDriveEnv(robot="kiwi_tall", shield=shield)
    a = math.radians(deg)
    opts = {"start": (-1.0 * math.cos(a), -1.0 * math.sin(a), 0.3), "goal": (math.cos(a), math.sin(a))}
    info, overshoot = _drive(env, GotoPlanner.from_env(env), opts)
    assert info["is_success"], info
    assert overshoot < env.cfg.goal_tolerance
    if shield == "reserve":
        assert not info["tipped"]


def test_datasheet_braking_overshoots_on_tall_robot():
    # The data-sheet deceleration is more than the floor can give: the robot slides past.
    env = KiwiDriveEnv(robot="kiwi_tall", shield="constant-datasheet")
    _, overshoot = _drive(env, GotoPlanner.from_env(env), {"start": (-1.0, 0.0, 0.0), "goal": (1.0, 0.0)})
    assert overshoot > env.cfg.goal_tolerance


def test_goto_braking_is_direction_aware(kiwi_tall):
    env = KiwiDriveEnv(robot="kiwi_tall", shield="reserve")
    p = GotoPlanner.from_env(env)
    toward, away = np.array([1.0, 0.0]), np.array([-1.0, 0.0])
    # Braking while moving toward wheel 0 is decelerating away from it: the weaker direction.
    assert p.decel(np.zeros(3), toward) < p.decel(np.zeros(3), away)
    box = GotoPlanner.from_env(KiwiDriveEnv(robot="kiwi_tall", shield="constant-safe"))
    assert box.decel(np.zeros(3), toward) == pytest.approx(box.box.max_decel[0])


def test_reserve_is_faster_than_safe_box():
    times = {}
    for shield in ("reserve", "constant-safe"):
        env = KiwiDriveEnv(robot="kiwi_tall", shield=shield)
        info, _ = _drive(env, GotoPlanner.from_env(env), {"start": (-1.5, 0.0, 0.0), "goal": (1.5, 0.0)})
        times[shield] = info["time"]
    assert times["reserve"] < 0.7 * times["constant-safe"]


@pytest.mark.parametrize("seed", [1000, 1001, 1002])
def test_path_planner_avoids_obstacles(seed):
    env = KiwiDriveObstaclesEnv(robot="kiwi_tall", shield="reserve")
    planner = PathPlanner.from_env(env)
    obs, _ = env.reset(seed=seed)
    planner.reset()
    assert planner.path is not None and len(planner.path) >= 2
    while True:
        obs, _, term, trunc, info = env.step(planner(obs))
        if term or trunc:
            break
    assert info["is_success"] and not info["collided"]


def test_a_kept_path_is_the_path_planned_afresh():
    # The planner keeps paths by layout and move; a layout met again gets the path A* gives it anew,
    # and another layout its own.
    from agents import planners
    from kiwi_env.layout import OccupancyGrid

    env = KiwiDriveObstaclesEnv(robot="kiwi_tall", shield="reserve")
    planner = PathPlanner.from_env(env)
    paths = {}
    for seed in (1000, 1001, 1000):
        env.reset(seed=seed)
        planner.reset()
        start, goal = tuple(planner.path[0]), tuple(planner.path[-1])
        grid = OccupancyGrid(env.cfg.arena_size, env.obstacles, env.sim.chassis_radius + planner.inflate_margin)
        fresh = [start, *grid.astar(start, goal)[1:-1], goal]
        assert planner.path.tolist() == [list(p) for p in fresh]
        paths.setdefault(seed, planner.path.tolist())
        assert planner.path.tolist() == paths[seed]
    assert paths[1000] != paths[1001]
    assert planners._grid_path.cache_info().hits >= 1


def test_make_planner_names():
    env = KiwiDriveEnv()
    assert isinstance(make_planner("goto", env), GotoPlanner)
    with pytest.raises(ValueError, match="choose one of: goto, path"):
        make_planner("dwa", env)


def _move(env, planner, deg, dist):
    a = math.radians(deg)
    opts = {
        "start": (-dist / 2 * math.cos(a), -dist / 2 * math.sin(a), 0.0),
        "goal": (dist / 2 * math.cos(a), dist / 2 * math.sin(a)),
    }
    info, _ = _drive(env, planner, opts)
    return info, float(env.sim.pose[2])


def test_goto_turns_to_its_fastest_direction_and_gains_time():
    # At 30° from wheel 0 the tall kiwi's top speed and braking are at their weakest;
    # turning the body by -30° crosses the floor at 60°, where braking toward a wheel is strongest.
    env = KiwiDriveEnv(robot="kiwi_tall", shield="reserve")
    turned, heading = _move(env, GotoPlanner.from_env(env), 30.0, 3.0)
    held, held_heading = _move(env, GotoPlanner.from_env(env, turn=False), 30.0, 3.0)
    assert turned["is_success"] and held["is_success"]
    assert not turned["tipped"] and not turned["slipping"].any()
    assert heading == pytest.approx(math.radians(-30.0), abs=math.radians(3.0))
    assert held_heading == pytest.approx(0.0, abs=math.radians(1.0))
    assert turned["time"] < 0.95 * held["time"]


def test_goto_keeps_the_heading_where_it_is_already_best():
    env = KiwiDriveEnv(robot="kiwi_tall", shield="reserve")
    planner = GotoPlanner.from_env(env)
    _, heading = _move(env, planner, 60.0, 3.0)
    assert heading == pytest.approx(0.0, abs=math.radians(1.0))


def test_path_planner_holds_its_heading():
    env = KiwiDriveObstaclesEnv(robot="kiwi_tall", shield="reserve")
    assert PathPlanner.from_env(env).turn is False


def test_box_planner_reads_the_box_around_the_robot():
    # A constant box's limits along a direction are the box's, whatever the speed.
    env = KiwiDriveEnv(robot="kiwi_tall", shield="constant-safe")
    planner = GotoPlanner.from_env(env)
    lim = planner.direction_limits()
    box = planner.box
    k = lim.index(math.radians(30.0))
    u = (math.cos(lim.angles[k]), math.sin(lim.angles[k]))
    along = min(box.max_decel[0] / abs(u[0]), box.max_decel[1] / abs(u[1]))
    assert np.allclose(lim.decel[k], along)
    assert lim.top_speed[k] == pytest.approx(min(box.max_velocity[0] / abs(u[0]), box.max_velocity[1] / abs(u[1])))
