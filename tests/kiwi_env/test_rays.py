"""The compiled range readings (kiwi_env.rays_numba) against pymunk's segment query, bit for bit.

Every comparison asks pymunk (:func:`kiwi_env.rays.query_ranges`, the
specification) and the kernel the same rays in the same run, and requires
the same float64 bits; the kernel's flags are counted, so a draw that
stopped reaching a shape kind or the fall-back to pymunk fails.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env import rays, rays_numba
from kiwi_env.layout import BoxObstacle, CircleObstacle, random_layout
from kiwi_env.sim import _RAYS, _RAYS_C, SimConfig, Simulator
from kiwi_model.spec import load_robot

RING = np.linspace(0.0, 2 * math.pi, 24, endpoint=False)


def _sim(monkeypatch: pytest.MonkeyPatch) -> Simulator:
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    return Simulator(load_robot("kiwi_tall"), SimConfig())


def _pymunk(sim: Simulator, angles: np.ndarray, max_range: float) -> np.ndarray:
    body = sim._body
    origin = (body.position.x, body.position.y)
    ranges = rays.query_ranges(sim._space, _RAYS_C, sim._ray_hit, origin, body.angle, angles.tolist(), max_range)
    return np.array(ranges)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def test_random_layouts_bit_identical(monkeypatch):
    """Layouts as the env draws them, poses anywhere in the arena (inside obstacles too), rings and random angles."""
    sim = _sim(monkeypatch)
    rng = np.random.default_rng(11)
    w, h = sim.config.arena_size
    counts = np.zeros(6, dtype=int)
    for _ in range(40):
        start, goal = tuple(rng.uniform(-1, 1, 2)), tuple(rng.uniform(-1, 1, 2))
        sim.reset(obstacles=random_layout(rng, (w, h), start, goal, sim.chassis_radius))
        scene = sim._new_scene()[2]
        assert scene is not None
        for k in range(30):
            sim._body.position = (rng.uniform(-w / 2 + 0.01, w / 2 - 0.01), rng.uniform(-h / 2 + 0.01, h / 2 - 0.01))
            sim._body.angle = rng.uniform(-7, 7)
            angles = RING if k % 2 else rng.uniform(-7, 7, 24)
            max_range = float(rng.choice([0.3, 1.0, 3.0, 10.0]))
            assert _same_bits(sim.ray_cast(angles, max_range), _pymunk(sim, angles, max_range))
            body = sim._body
            _, flags, _ = scene.cast(rays_numba, tuple(body.position), body.angle, angles, max_range)
            counts += np.bincount(flags, minlength=6)
    # Misses, wall faces, circles, box faces, and poses inside an obstacle (pymunk's alpha 0).
    for kind in (rays.MISS, rays.SEGMENT_FACE, rays.CIRCLE, rays.POLY_FACE, rays.FALLBACK):
        assert counts[kind] > 0, kind
    assert counts[rays.FALLBACK] < 0.1 * counts.sum()


def _free_space(rng: np.random.Generator) -> pymunk.Space:
    """Static rounded and sharp segments, circles and convex polygons in any pose, plus a robot the rays skip."""
    space = pymunk.Space()
    static = space.static_body
    shapes: list[pymunk.Shape] = []
    for _ in range(4):
        a, b = rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)
        shapes.append(pymunk.Segment(static, tuple(a), tuple(b), float(rng.choice([0.0, rng.uniform(0.01, 0.3)]))))
    for _ in range(3):
        shapes.append(pymunk.Circle(static, float(rng.uniform(0.05, 0.5)), tuple(rng.uniform(-2, 2, 2))))
    for _ in range(3):
        centre, count = rng.uniform(-2, 2, 2), int(rng.integers(3, 8))
        radii, turns = rng.uniform(0.05, 0.6, count), rng.uniform(0, 7, count)
        pts = [(centre[0] + r * math.cos(t), centre[1] + r * math.sin(t)) for r, t in zip(radii, turns, strict=True)]
        shapes.append(pymunk.Poly(static, pts))
    for s in shapes:
        s.filter = pymunk.ShapeFilter(categories=0b01)
    robot = pymunk.Body(1.0, 1.0)
    chassis = pymunk.Circle(robot, 0.2)
    chassis.filter = pymunk.ShapeFilter(categories=0b10)
    space.add(*shapes, robot, chassis)
    return space


def test_free_shapes_bit_identical():
    """Segments with rounded ends (hit on their ends too), circles and general convex polygons from anywhere."""
    rng = np.random.default_rng(5)
    counts = np.zeros(6, dtype=int)
    hit = pymunk.ffi.new("cpSegmentQueryInfo *")
    for _ in range(60):
        space = _free_space(rng)
        scene = rays.RayScene.of(space, _RAYS)
        assert scene is not None
        for _ in range(40):
            origin = tuple(float(v) for v in rng.uniform(-3, 3, 2))
            heading, angles, max_range = float(rng.uniform(-4, 4)), rng.uniform(-4, 4, 16), float(rng.uniform(0.2, 8))
            got, flags, fallbacks = scene.cast(rays_numba, origin, heading, angles, max_range)
            want = np.array(rays.query_ranges(space, _RAYS_C, hit, origin, heading, angles.tolist(), max_range))
            answered = flags != rays.FALLBACK
            assert fallbacks == int((~answered).sum())
            assert got[answered].tobytes() == want[answered].tobytes()
            counts += np.bincount(flags, minlength=6)
    for kind in (rays.MISS, rays.SEGMENT_FACE, rays.SEGMENT_END, rays.CIRCLE, rays.POLY_FACE, rays.FALLBACK):
        assert counts[kind] > 0, kind


def test_a_ray_into_a_corner_falls_back_and_agrees(monkeypatch):
    """Two walls hit at the same alpha: the kernel leaves the ray to pymunk, whose answer is returned."""
    sim = _sim(monkeypatch)
    w, h = sim.config.arena_size
    sim.reset(pose=(0.0, 0.0, 0.0))
    corner = np.array([math.atan2(h / 2, w / 2), 0.0])
    body = sim._body
    _, flags, fallbacks = sim._new_scene()[2].cast(rays_numba, (0.0, 0.0), body.angle, corner, 10.0)
    assert flags[0] == rays.FALLBACK and flags[1] == rays.SEGMENT_FACE and fallbacks == 1
    assert _same_bits(sim.ray_cast(corner, 10.0), _pymunk(sim, corner, 10.0))
    assert sim.ray_cast(corner, 10.0)[0] == pytest.approx(math.hypot(w / 2, h / 2))


def test_origin_inside_an_obstacle_gives_pymunk_zero(monkeypatch):
    sim = _sim(monkeypatch)
    sim.reset(pose=(0.0, 0.0, 0.0), obstacles=[CircleObstacle(0.05, 0.0, 0.3)])
    out = sim.ray_cast(RING, 3.0)
    assert _same_bits(out, _pymunk(sim, RING, 3.0))
    assert np.all(out == 0.0)


def test_unknown_shapes_take_pymunk(monkeypatch):
    """A rounded polygon, or a dynamic shape the rays do not filter out, leaves the whole cast to pymunk."""
    sim = _sim(monkeypatch)
    sim.reset(pose=(0.0, 0.0, 0.0), obstacles=[BoxObstacle(1.0, 0.0, 0.4, 0.4)])
    assert sim._new_scene()[2] is not None
    for extra in (pymunk.Poly(sim._space.static_body, [(0, 1), (1, 1), (1, 2)], radius=0.1), pymunk.Circle(None, 0.1)):
        space = sim._space
        if extra.body is None:
            extra.body = pymunk.Body(1.0, 1.0)
            extra.body.position = (-1.0, 0.0)
            space.add(extra.body)
        space.add(extra)
        assert rays.RayScene.of(space, _RAYS) is None
        sim._obstacle_shapes = [*sim._obstacle_shapes]  # a new list: the next cast builds its scene again
        assert _same_bits(sim.ray_cast(RING, 3.0), _pymunk(sim, RING, 3.0))
        assert sim._ray_scene[0] is space and sim._ray_scene[2] is None
    assert sim.ray_cast(np.array([0.0, math.pi / 2, math.pi]), 3.0)[2] < 1.0  # the dynamic circle at (-1, 0)


def test_scene_follows_the_obstacles(monkeypatch):
    sim = _sim(monkeypatch)
    sim.reset(pose=(0.0, 0.0, 0.0), obstacles=[CircleObstacle(1.0, 0.0, 0.2)])
    assert sim.ray_cast(np.array([0.0]), 3.0)[0] == pytest.approx(0.8)
    assert sim._ray_scene[2] is not None
    sim.set_obstacles([BoxObstacle(0.6, 0.0, 0.2, 0.4)])
    assert sim.ray_cast(np.array([0.0]), 3.0)[0] == pytest.approx(0.5)
    sim.reset(pose=(0.0, 0.0, 0.0), obstacles=[])
    assert sim.ray_cast(np.array([0.0]), 10.0)[0] == pytest.approx(sim.config.arena_size[0] / 2)
    shaped = sim.ray_cast(RING.reshape(4, 6), 3.0)
    assert shaped.shape == (4, 6) and _same_bits(shaped.reshape(-1), _pymunk(sim, RING, 3.0))


# ------------------------------------------------------------------ the obstacle env, both paths
@pytest.mark.parametrize(("shield", "seed"), [("reserve+stop", 0), ("reserve+stop", 1), ("reserve", 2), ("none", 3)])
def test_obstacle_env_rollouts_bit_identical(shield, seed, exact_rollout):
    """Observations (the rays among them), rewards and infos of random-action rollouts, compiled and reference."""
    compiled = exact_rollout("KiwiDriveObstacles-v0", shield, seed, 1200, "numba")
    assert compiled == exact_rollout("KiwiDriveObstacles-v0", shield, seed, 1200, "reference")
