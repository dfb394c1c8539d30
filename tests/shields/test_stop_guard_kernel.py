"""The stop guard's compiled free distance against its numpy specification, bit for bit."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from shields import make_shield

pytest.importorskip("numba")
from shields.stop_guard_numba import free_distance_kernel


def _ring(rng: np.random.Generator, n: int) -> np.ndarray:
    ranges = rng.uniform(0.0, 4.0, n)
    kind = rng.integers(0, 4)
    if kind == 1:
        ranges[rng.integers(0, n, 3)] = 0.0  # readings at the robot
    elif kind == 2:
        ranges = rng.uniform(0.2, 0.6, n)  # a crowded ring: contacts close by, some inside the disk
    elif kind == 3:
        ranges[:] = 1e6  # nothing in sight
    return ranges


@pytest.mark.parametrize("robot", ["kiwi", "kiwi_tall", "omni4"])
def test_kernel_gives_the_numpy_floats_on_every_branch(robot):
    guard = make_shield("reserve+stop", robot)
    rng = np.random.default_rng(17)
    branches: Counter[str] = Counter()
    for _ in range(3000):
        ranges = _ring(rng, len(guard.ray_angles))
        a = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.cos(a), math.sin(a)])
        curvature = float(rng.choice([0.0, 1e-6, -1e-4]) if rng.random() < 0.3 else rng.uniform(-8.0, 8.0))
        reach = float(rng.choice([math.inf, rng.uniform(0.0, 0.3), rng.uniform(0.0, 6.0)]))
        guard.sense(ranges)
        ref = guard._free_distance_numpy(guard._ranges, direction, curvature, reach)
        got = free_distance_kernel(*guard._kernel_inputs(guard._ranges, direction, curvature, reach))
        assert got == ref or (math.isnan(got) and math.isnan(ref)), (ranges, direction, curvature, reach)
        straight = abs(curvature) * min(reach, 2.0 * float(np.max(np.maximum(guard._ranges, 1e-9)))) < 1e-3
        end = " free" if math.isinf(ref) else " zero" if ref == 0 else ""
        branches[("straight" if straight else "arc") + end] += 1
    # (a straight path always meets the ray that points along it: no "straight free")
    assert set(branches) == {"straight", "straight zero", "arc", "arc free", "arc zero"}, branches


def test_the_guard_uses_the_kernel_unless_told_otherwise(monkeypatch):
    guard = make_shield("reserve+stop", "kiwi_tall")
    guard.sense(np.full(len(guard.ray_angles), 0.8))
    d = np.array([1.0, 0.0])
    compiled = guard.free_distance(d, 0.7, 3.0)
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    ref_guard = make_shield("reserve+stop", "kiwi_tall")
    ref_guard.sense(np.full(len(ref_guard.ray_angles), 0.8))
    assert ref_guard.free_distance(d, 0.7, 3.0) == compiled
    assert guard.__dict__["_free_kernel"] is free_distance_kernel
    assert ref_guard.__dict__["_free_kernel"] is False
