"""Free flight (kiwi_env.flight): a period in open space integrated without pymunk, to the same floats.

The reference is held to pymunk's own steps; the compiled twin to the reference;
and whole trajectories with flight on to the same trajectories with it off, in
an arena small enough that random driving hits walls and obstacles, so that
periods are refused as well as flown.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from kiwi_env import flight
from kiwi_env.sim import BoxObstacle, CircleObstacle, SimConfig, Simulator
from kiwi_model.generate import random_robots
from kiwi_model.spec import load_robot

_cp = pymunk.cp
ARENA = SimConfig(arena_size=(3.0, 3.0))
OBSTACLES = (CircleObstacle(0.8, 0.5, 0.3), BoxObstacle(-0.7, -0.6, 0.4, 0.3, 0.5))


def _compiled_sim(spec, config=ARENA, obstacles=OBSTACLES, monkeypatch=None) -> Simulator:
    pytest.importorskip("numba")
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    return Simulator(spec, config, obstacles=obstacles)


def _state(sim: Simulator) -> tuple[float, ...]:
    b = sim._body._body
    p, v, rot = _cp.cpBodyGetPosition(b), _cp.cpBodyGetVelocity(b), _cp.cpBodyGetRotation(b)
    return (p.x, p.y, _cp.cpBodyGetAngle(b), v.x, v.y, _cp.cpBodyGetAngularVelocity(b), rot.x, rot.y)


def _drive(sim: Simulator, steps: int, seed: int, fly: bool) -> tuple[list[bytes], dict[str, int]]:
    """Random setpoints (a new draw every step, up to 1.2 Ω_max) with resets; every report's bytes, and counts."""
    rng = np.random.default_rng(seed)
    lim, n = sim.spec.motor.max_speed, sim.spec.n_wheels
    out, counts = [], {"collided": 0, "periods": 0}

    def start() -> None:
        sim.reset(pose=(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)), twist=rng.uniform(-0.5, 0.5, 3))
        sim._can_fly = sim._can_fly and fly

    start()
    for _ in range(steps):
        rep = sim.step(rng.uniform(-1.2, 1.2, n) * lim)
        counts["periods"] += 1
        counts["collided"] += rep.collided
        out.append(b"".join(np.asarray(v).tobytes() for v in (rep.pose, rep.twist, rep.wheel_speeds, rep.loads)))
        out.append(bytes(np.array(_state(sim)).tobytes()))
        if rep.tipped or rep.collided or rng.random() < 0.01:
            start()
    return out, counts


def test_the_reference_is_what_pymunk_steps_reach():
    rng = np.random.default_rng(3)
    dt = 0.002
    for _ in range(300):
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        body = pymunk.Body(float(rng.uniform(1, 30)), float(rng.uniform(0.1, 3)))
        space.add(body, pymunk.Circle(body, 0.2))
        x, y, a = (float(v) for v in rng.uniform(-3, 3, 3))
        body.position, body.angle = (x, y), a
        vel = rng.uniform(-3, 3, 30).tolist()
        it = iter(vel)
        for vx, vy, w in zip(it, it, it, strict=True):
            _cp.cpBodySetVelocity(body._body, (vx, vy))
            _cp.cpBodySetAngularVelocity(body._body, w)
            _cp.cpSpaceStep(space._space, dt)
        p, v = _cp.cpBodyGetPosition(body._body), _cp.cpBodyGetVelocity(body._body)
        stepped = (p.x, p.y, _cp.cpBodyGetAngle(body._body), v.x, v.y, _cp.cpBodyGetAngularVelocity(body._body))
        flown = flight.flight_reference(vel, dt, x, y, a)
        assert flown[:6] == stepped
        path = np.cumsum(np.array(vel).reshape(-1, 3)[:, :2] * dt, axis=0)
        assert flown[6] == pytest.approx(float(np.max(np.hypot(path[:, 0], path[:, 1]))), rel=1e-9)


def test_the_compiled_flight_is_the_reference():
    pytest.importorskip("numba")
    from kiwi_env.flight_numba import flight as compiled

    rng = np.random.default_rng(4)
    for nsub in (1, 5, 10):
        for _ in range(200):
            kf = rng.normal(0.0, 2.0, 60)
            kf[rng.random(60) < 0.1] = -0.0  # signed zeros go through "+ 0.0" alike
            x, y = (float(v) for v in rng.uniform(-2, 2, 2))
            o_vel, a = 20, float(kf[3])
            vel = kf[o_vel : o_vel + 3 * nsub].tolist()
            want = flight.flight_reference(vel, 0.002, x, y, a)
            got = compiled(kf, o_vel, nsub, 0.002, x, y, a)
            assert np.array(got).tobytes() == np.array(want).tobytes()


@pytest.mark.parametrize("name", ["kiwi", "kiwi_tall", "omni4"])
def test_flying_changes_no_trajectory(name, monkeypatch):
    spec = load_robot(name)
    flown, counts = _drive(_compiled_sim(spec, monkeypatch=monkeypatch), 1500, 11, fly=True)
    sim = _compiled_sim(spec, monkeypatch=monkeypatch)
    stepped, _ = _drive(sim, 1500, 11, fly=False)
    assert sim._flights == 0
    assert flown == stepped
    assert counts["collided"] >= 3  # the comparison reached the walls and obstacles


def test_flight_is_taken_in_open_space_and_refused_near_shapes(monkeypatch):
    sim = _compiled_sim(load_robot("kiwi"), monkeypatch=monkeypatch)
    _, counts = _drive(sim, 1500, 12, fly=True)
    assert 0.3 * counts["periods"] < sim._flights < counts["periods"]


def test_an_off_centre_cog_never_flies(monkeypatch):
    spec = next(s for s in random_robots(5, 20) if math.hypot(*s.cog) > 1e-3)
    sim = _compiled_sim(spec, monkeypatch=monkeypatch)
    assert not sim._can_fly
    _drive(sim, 200, 1, fly=True)
    assert sim._flights == 0


def test_new_obstacles_void_the_measured_clearance(monkeypatch):
    """A box dropped in front of a robot that measured open space: it hits it, as without flight."""
    spec = load_robot("kiwi")
    config = SimConfig(arena_size=(8.0, 8.0))
    hits = []
    for fly in (True, False):
        sim = _compiled_sim(spec, config, obstacles=(), monkeypatch=monkeypatch)
        sim.reset(pose=(0.0, 0.1, 0.0), twist=(0.5, 0.0, 0.0))
        sim._can_fly = sim._can_fly and fly
        setpoints = sim._target(np.array(sim._set_prev))
        for _ in range(3):
            sim.step(np.array(setpoints))
        assert (sim._flights > 0) == fly
        sim.set_obstacles([BoxObstacle(sim.chassis_radius + 0.2, 0.1, 0.2, 1.0, 0.0)])
        steps = 0
        while not sim.step(np.array(setpoints)).collided:
            steps += 1
            assert steps < 100, "the robot drove through the new box"
        hits.append((steps, _state(sim)))
    assert hits[0] == hits[1]


def test_a_robot_against_a_wall_does_not_fly(monkeypatch):
    spec = load_robot("kiwi")
    sim = _compiled_sim(spec, SimConfig(arena_size=(3.0, 3.0)), obstacles=(), monkeypatch=monkeypatch)
    gap = 0.5 * flight.MARGIN
    sim.reset(pose=(1.5 - sim.chassis_radius - gap, 0.0, 0.0))
    hold = np.array(sim._set_prev)
    sim.step(hold)
    assert sim._flights == 0
    sim.reset(pose=(0.2, 0.3, 0.0))
    sim.step(hold)
    assert sim._flights == 1
