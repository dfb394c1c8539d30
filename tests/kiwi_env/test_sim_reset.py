"""A reset keeps the walls and obstacles and builds only a new robot: it must step exactly as a world built anew."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kiwi_env.layout import BoxObstacle, CircleObstacle
from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import load_robot

OBSTACLES = (CircleObstacle(0.9, 0.4, 0.3), BoxObstacle(-1.0, -0.8, 0.6, 0.4, 0.3))


def _report_bits(report: object) -> list[object]:
    """Every field of a StepReport, arrays as their bytes."""
    out = []
    for f in dataclasses.fields(report):  # type: ignore[arg-type]
        v = getattr(report, f.name)
        out.append(v.tobytes() if isinstance(v, np.ndarray) else v)
    return out


def _episodes(sim: Simulator, rebuild: bool, seed: int, episodes: int, steps: int) -> list[list[object]]:
    """Reset next to a wall or an obstacle, drive hard at random; every report of every episode."""
    rng = np.random.default_rng(seed)
    top = sim.spec.motor.max_speed
    seen = []
    for _ in range(episodes):
        if rebuild:
            sim.__dict__.pop("_scenery", None)  # forces the full build
        pose = (rng.uniform(-2.4, 2.4), rng.uniform(-2.4, 2.4), rng.uniform(-np.pi, np.pi))
        seen.append(_report_bits(sim.reset(pose=pose, twist=tuple(rng.normal(size=3) * 0.5))))
        for _ in range(steps):
            seen.append(_report_bits(sim.step(rng.uniform(-top, top, sim.spec.n_wheels))))
    return seen


@pytest.mark.parametrize("bumper_stop", [True, False])
@pytest.mark.parametrize("obstacles", [(), OBSTACLES], ids=["open", "obstacles"])
def test_a_reset_steps_as_a_rebuilt_world(bumper_stop, obstacles):
    spec = load_robot("kiwi")
    cfg = SimConfig(arena_size=(5.0, 5.0), bumper_stop=bumper_stop)
    kept, built = Simulator(spec, cfg, obstacles), Simulator(spec, cfg, obstacles)
    a = _episodes(kept, rebuild=False, seed=3, episodes=40, steps=30)
    b = _episodes(built, rebuild=True, seed=3, episodes=40, steps=30)
    contacts = sum(1 for report in a if report[11])  # the collided flag: the comparison must include contacts
    assert contacts > 40
    assert a == b


def test_the_world_is_rebuilt_when_the_obstacles_change():
    sim = Simulator(load_robot("kiwi"), SimConfig(), OBSTACLES)
    space, walls = sim._space, sim._obstacle_shapes
    sim.reset()
    assert sim._space is space and sim._obstacle_shapes == walls  # same scenery: kept
    body = sim._body
    sim.reset()
    assert sim._body is not body  # the robot is always new
    sim.set_obstacles(OBSTACLES[:1])
    sim.set_obstacles(OBSTACLES)  # back to the first set, but changed in place meanwhile
    space = sim._space
    sim.reset()
    assert sim._space is not space
    space = sim._space
    sim.reset(obstacles=OBSTACLES[1:])
    assert sim._space is not space and len(sim._obstacle_shapes) == 1
