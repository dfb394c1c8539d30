"""The env's edge helpers: the reset's draws are ``rng.uniform``'s numbers, the observation numpy's clip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kiwi_env.env_inputs import clip_float32, draw_scenario, uniform


def test_uniform_is_the_generators_uniform():
    """The same number and sign as ``Generator.uniform``, and the generators stay in step."""
    a, b, bounds = np.random.default_rng(123), np.random.default_rng(123), np.random.default_rng(9)
    for k in range(20_000):
        lo = float(bounds.normal()) * 10.0 ** int(bounds.integers(-3, 4))
        hi = lo if k % 7 == 0 else lo + abs(float(bounds.normal())) * 10.0 ** int(bounds.integers(-3, 4))
        if k % 3 == 0:
            lo, hi = -math.pi, math.pi
        x, y = float(a.uniform(lo, hi)), uniform(b, lo, hi)
        assert (x, math.copysign(1.0, x)) == (y, math.copysign(1.0, y))
    assert a.random() == b.random()


def _draw_with_uniform(rng, goal_distance, arena, margin):
    """draw_scenario's recipe with ``rng.uniform`` itself (no start or goal given, the common case)."""
    bx, by = arena[0] / 2 - margin, arena[1] / 2 - margin
    sx, sy, sth = rng.uniform(-bx, bx), rng.uniform(-by, by), rng.uniform(-math.pi, math.pi)
    lo, hi = goal_distance[0], min(goal_distance[1], math.hypot(arena[0] - 2 * margin, arena[1] - 2 * margin))
    while True:
        d, a = rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)
        gx, gy = sx + d * math.cos(a), sy + d * math.sin(a)
        if abs(gx) <= bx and abs(gy) <= by:
            return (sx, sy, sth), (gx, gy)


@pytest.mark.parametrize(("goal_distance", "arena"), [((0.5, 4.0), (6.0, 6.0)), ((2.0, 9.0), (5.0, 3.0))])
def test_draw_scenario_draws_what_uniform_draws(goal_distance, arena):
    a, b = np.random.default_rng(4), np.random.default_rng(4)
    for _ in range(2000):
        start, goal = draw_scenario(a, (None, None), goal_distance, arena, 0.45)
        assert (start, goal) == _draw_with_uniform(b, goal_distance, arena, 0.45)
    assert a.random() == b.random()


@pytest.mark.parametrize("size", [13, 15, 39, 64])
def test_clip_float32_is_numpys_clip_then_float32(size):
    """Signed zeros, NaN, infinities and values on the bounds included, at observation sizes."""
    rng = np.random.default_rng(size)
    low = np.where(np.arange(size) % 3 == 0, 0.0, -2.0).astype(np.float32)
    high = np.where(np.arange(size) % 2 == 0, 1.0, 2.0).astype(np.float32)
    special = [0.0, -0.0, 1.0, -1.0, 2.0, -2.0, math.nan, math.inf, -math.inf, 5e-324, -5e-324, 1.0000001]
    for _ in range(3000):
        values = [float(rng.choice(special)) if rng.random() < 0.5 else float(rng.normal() * 2) for _ in range(size)]
        expected = np.array(values).clip(low, high).astype(np.float32)
        got = clip_float32(values, low.tolist(), high.tolist())
        assert got.dtype == np.float32 and got.tobytes() == expected.tobytes()
