"""A reset keeps the walls, the obstacles and the robot's body and shape: it must step as a world built anew."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kiwi_env.layout import BoxObstacle, CircleObstacle
from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import load_robot
from kiwi_model.generate import random_robots
from kiwi_model.spec import RobotSpec

OBSTACLES = (CircleObstacle(0.9, 0.4, 0.3), BoxObstacle(-1.0, -0.8, 0.6, 0.4, 0.3))


def _report_bits(report: object) -> list[object]:
    """Every field of a StepReport, arrays as their bytes."""
    out = []
    for f in dataclasses.fields(report):  # type: ignore[arg-type]
        v = getattr(report, f.name)
        out.append(v.tobytes() if isinstance(v, np.ndarray) else v)
    return out


def _episodes(sim: Simulator, rebuild: bool, seed: int, episodes: int, steps: int) -> list[list[object]]:
    """Reset anywhere (next to a wall or an obstacle too), drive hard at random, now and then a payload fault.

    Every report of every episode; an episode ends early on a contact or a tipover,
    as an env's does, so the next reset meets the state a contact leaves.
    """
    rng = np.random.default_rng(seed)
    top = sim.spec.motor.max_speed
    seen = []
    for _ in range(episodes):
        if rebuild:
            sim.__dict__.pop("_scenery", None)  # forces the full build, with a new body and shape
        pose = (rng.uniform(-2.4, 2.4), rng.uniform(-2.4, 2.4), rng.uniform(-np.pi, np.pi))
        seen.append(_report_bits(sim.reset(pose=pose, twist=tuple(rng.normal(size=3) * 0.5))))
        if rng.random() < 0.2:
            sim.set_payload(mass=sim.spec.mass * 1.4, cog=(0.02, -0.01))
        for _ in range(steps):
            report = sim.step(rng.uniform(-top, top, sim.spec.n_wheels) * rng.choice([0.5, 1.5]))
            seen.append(_report_bits(report))
            if (report.collided or report.tipped) and rng.random() < 0.7:
                break
    return seen


def _compare(spec: RobotSpec, cfg: SimConfig, obstacles: tuple, episodes: int = 40) -> list[list[object]]:
    kept, built = Simulator(spec, cfg, obstacles), Simulator(spec, cfg, obstacles)
    a = _episodes(kept, rebuild=False, seed=3, episodes=episodes, steps=30)
    b = _episodes(built, rebuild=True, seed=3, episodes=episodes, steps=30)
    assert a == b
    return a


@pytest.mark.parametrize("bumper_stop", [True, False])
@pytest.mark.parametrize("obstacles", [(), OBSTACLES], ids=["open", "obstacles"])
def test_a_reset_steps_as_a_rebuilt_world(bumper_stop, obstacles):
    cfg = SimConfig(arena_size=(5.0, 5.0), bumper_stop=bumper_stop)
    reports = _compare(load_robot("kiwi"), cfg, obstacles, episodes=80)
    contacts = sum(1 for report in reports if report[11])  # the collided flag: the comparison must include contacts
    assert contacts > 20


@pytest.mark.parametrize("k", [1, 3])
def test_a_reset_steps_as_a_rebuilt_world_off_centre(k):
    """A robot whose centre of gravity is off its origin (the body's transform then carries it), tipping too."""
    spec = random_robots(11, 8)[k]
    assert spec.cog != (0.0, 0.0)
    reports = _compare(spec, SimConfig(arena_size=(5.0, 5.0), bumper_stop=False), OBSTACLES)
    assert sum(1 for report in reports if report[11]) > 20


def test_a_reset_after_tipping_steps_as_a_rebuilt_world():
    taller = dataclasses.replace(load_robot("kiwi_tall"), cog_height=0.4)  # its grip can tip it; kiwi_tall's cannot
    reports = _compare(taller, SimConfig(arena_size=(5.0, 5.0)), (), episodes=60)
    assert sum(1 for report in reports if report[10]) > 20  # tipovers


def test_a_reset_keeps_the_robot_and_drops_its_contacts():
    """The same body and shape come back; nothing of the last episode's contacts stays in the space."""
    sim = Simulator(load_robot("kiwi"), SimConfig(arena_size=(3.0, 3.0), bumper_stop=False))
    body, shape = sim._body, sim._chassis_shape
    sim.reset(pose=(1.3, 0.0, 0.0))  # against the right wall
    for _ in range(5):
        report = sim.step(np.full(3, 0.0))
    touching: list[object] = []
    sim._body.each_arbiter(touching.append)
    assert report.collided and touching
    sim.reset()
    assert sim._body is body and sim._chassis_shape is shape
    left: list[object] = []
    sim._body.each_arbiter(left.append)
    assert left == [] and sim._body.velocity == (0.0, 0.0) and sim._body.force == (0.0, 0.0)
    assert len(sim._space.shapes) == 5 and len(sim._space.bodies) == 1  # four walls and the chassis; one body


def test_the_chassis_enters_the_broad_phase_as_a_new_one():
    """Right after a reset the shape's bounding box is the one it entered the space with: a new shape's."""
    spec = random_robots(11, 8)[3]  # centre of gravity off the origin
    kept = Simulator(spec, SimConfig(arena_size=(5.0, 5.0)), OBSTACLES)
    _episodes(kept, rebuild=False, seed=5, episodes=5, steps=20)
    fresh = Simulator(spec, SimConfig(arena_size=(5.0, 5.0)), OBSTACLES)
    kept.reset(pose=(1.5, -1.0, 2.0))
    fresh.reset(pose=(1.5, -1.0, 2.0))
    assert kept._chassis_shape.bb == fresh._chassis_shape.bb
    assert kept._chassis_shape.bb.center() == (0.0, 0.0)


def test_the_world_is_rebuilt_when_the_obstacles_change():
    sim = Simulator(load_robot("kiwi"), SimConfig(), OBSTACLES)
    space, walls = sim._space, sim._obstacle_shapes
    sim.reset()
    assert sim._space is space and sim._obstacle_shapes == walls  # same scenery: kept
    body = sim._body
    sim.reset()
    assert sim._body is body  # the robot too, put back as new
    sim.set_obstacles(OBSTACLES[:1])
    sim.set_obstacles(OBSTACLES)  # back to the first set, but changed in place meanwhile
    space = sim._space
    sim.reset()
    assert sim._space is not space and sim._body is not body
    space = sim._space
    sim.reset(obstacles=OBSTACLES[1:])
    assert sim._space is not space and len(sim._obstacle_shapes) == 1
