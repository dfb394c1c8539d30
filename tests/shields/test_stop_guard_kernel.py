"""The stop guard's compiled kernels against their specifications, bit for bit.

The free distance against its numpy reference, CPython's hypot, the readings'
sanitising, and the whole decision (current motion, command, both braking
models) against ``StopGuard._guarded_reference`` on presets and generated robots.
"""

from __future__ import annotations

import hashlib
import math
import struct
import sys
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_model import load_robot
from kiwi_model.generate import random_robots
from shields import make_pipeline, make_shield, velocity_reserve

pytest.importorskip("numba")
from shields import hypot2 as hypot2_module
from shields import sigma_numba, stop_guard_numba, stopping_numba  # (needs numba)
from shields.hypot2 import hypot2
from shields.stop_guard_numba import free_distance_kernel, py_hypot, sanitized


@pytest.fixture(autouse=True)
def _kernels_chosen_by_default(monkeypatch):
    """These tests compare the kernels with the references: they start from the default choice, whatever
    KIWI_KERNELS the suite runs under (a test that wants the references sets it)."""
    monkeypatch.delenv("KIWI_KERNELS", raising=False)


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


def _grazing(guard, rng: np.random.Generator, d: np.ndarray, curvature: float) -> np.ndarray:
    """Readings whose disk just grazes the circular path: |D − R| − width within ±1 mm of 0 (or none)."""
    unit, half_gap, base = guard._unit, guard._half_gap, guard.radius + guard.clearance
    centre, radius = np.array([-d[1], d[0]]) / curvature, 1.0 / abs(curvature)
    side = rng.choice([-1.0, 1.0], len(unit))  # the disk outside the circle, or inside it
    eps = rng.choice([-1.0, 1.0], len(unit)) * 10.0 ** rng.uniform(-12.0, -3.0, len(unit))

    def miss(r: np.ndarray) -> np.ndarray:
        gap = np.hypot(r * unit[:, 0] - centre[0], r * unit[:, 1] - centre[1]) - radius
        return side * gap - (base + r * half_gap) - eps

    lo, hi = np.full(len(unit), 1e-6), np.full(len(unit), 8.0)
    root = np.sign(miss(lo)) != np.sign(miss(hi))
    for _ in range(80):  # bisection to the float
        mid = 0.5 * (lo + hi)
        left = np.sign(miss(mid)) == np.sign(miss(lo))
        lo, hi = np.where(left, mid, lo), np.where(left, hi, mid)
    return np.where(root, lo, rng.uniform(0.5, 6.0, len(unit)))


def test_kernel_skips_only_what_never_meets_the_path():
    """Readings a hair inside and outside the band the disk sweeps: the skipped ones never touch a sample."""
    guard = make_shield("reserve+stop", "kiwi")
    rng = np.random.default_rng(19)
    contacts = 0
    for _ in range(1500):
        a = rng.uniform(-math.pi, math.pi)
        d = np.array([math.cos(a), math.sin(a)])
        curvature = float(rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-0.5, 1.0))
        guard.sense(_grazing(guard, rng, d, curvature))
        reach = float(rng.choice([math.inf, rng.uniform(0.5, 6.0)]))
        ref = guard._free_distance_numpy(guard._ranges, d, curvature, reach)
        got = free_distance_kernel(*guard._kernel_inputs(guard._ranges, d, curvature, reach))
        assert got == ref, (guard._ranges.tolist(), d, curvature, reach)
        contacts += 0 < ref < math.inf
    assert contacts > 300


def test_the_guard_uses_the_kernel_unless_told_otherwise(monkeypatch):
    guard = make_shield("reserve+stop", "kiwi_tall")
    guard.sense(np.full(len(guard.ray_angles), 0.8))
    d = np.array([1.0, 0.0])
    compiled = guard.free_distance(d, 0.7, 3.0)
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    ref_guard = make_shield("reserve+stop", "kiwi_tall")
    ref_guard.sense(np.full(len(ref_guard.ray_angles), 0.8))
    assert ref_guard.free_distance(d, 0.7, 3.0) == compiled
    assert guard._compiled().free_distance_kernel is free_distance_kernel
    assert ref_guard._compiled() is False


# ---------------------------------------------------------------- Python's hypot, the readings
def _pairs(rng: np.random.Generator, count: int) -> tuple[list[float], list[float]]:
    """Pairs over every magnitude (subnormal to near overflow), with zeros, signs, inf and NaN among them."""
    x = rng.standard_normal(count) * 10.0 ** rng.integers(-12, 6, count)
    y = x * rng.uniform(-3.0, 3.0, count) * 10.0 ** rng.integers(-4, 4, count)
    x[:50] = rng.uniform(-1.0, 1.0, 50) * 1e-310  # subnormals
    y[:50] = rng.uniform(-1.0, 1.0, 50) * 1e-312
    x[50:100], y[50:100] = rng.uniform(-1.0, 1.0, 50) * 1e308, rng.uniform(-1.0, 1.0, 50) * 1e308
    x[100:110] = [0.0, -0.0, np.inf, -np.inf, np.nan, 0.0, np.nan, np.inf, 1.0, -0.0]
    y[100:110] = [0.0, 0.0, np.nan, 1.0, np.inf, -3.0, 2.0, -np.inf, np.nan, -0.0]
    return x.tolist(), y.tolist()


def _bits(x: float) -> bytes | str:
    """A float's bits (every NaN alike)."""
    return "nan" if math.isnan(x) else struct.pack("<d", x)


def test_the_compiled_hypot_is_the_plain_one():
    xs, ys = _pairs(np.random.default_rng(3), 200_000)
    want = [hypot2(x, y) for x, y in zip(xs, ys, strict=True)]
    assert [_bits(py_hypot(x, y)) for x, y in zip(xs, ys, strict=True)] == [_bits(v) for v in want]
    # The C library's hypot differs on some of these pairs: the draw tells the two apart.
    libm = np.hypot(np.array(xs), np.array(ys)).tolist()
    assert any(_bits(a) != _bits(b) for a, b in zip(libm, want, strict=True))


@pytest.mark.skipif(sys.version_info[:2] != (3, 11), reason="hypot2 is CPython 3.11's math.hypot")
def test_hypot2_is_python_3_11s_math_hypot():
    xs, ys = _pairs(np.random.default_rng(5), 200_000)
    want = [math.hypot(x, y) for x, y in zip(xs, ys, strict=True)]
    assert [_bits(hypot2(x, y)) for x, y in zip(xs, ys, strict=True)] == [_bits(v) for v in want]


def test_sanitized_readings_are_the_numpy_rule():
    rng = np.random.default_rng(4)
    r = rng.uniform(-1.0, 5.0, 4000)
    r[rng.integers(0, 4000, 200)] = np.nan
    r[rng.integers(0, 4000, 100)] = np.inf
    r[rng.integers(0, 4000, 100)] = -np.inf
    r[rng.integers(0, 4000, 100)] = -0.0
    got = sanitized(r)
    want = np.where(np.isfinite(r) & (r >= 0), r, 0.0)
    assert got.view(np.int64).tolist() == want.view(np.int64).tolist()
    assert got is not r


# ---------------------------------------------------------------- the whole decision
SPECS = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + random_robots(23, 5)
SPEC_IDS = ["kiwi", "kiwi_tall", "omni4"] + [f"generated-{k}" for k in range(5)]


def _guards(spec):
    return [
        make_pipeline("reserve+stop", spec),
        make_pipeline("reserve+stop", spec, command_delay=1, stop_clearance=0.1),
        make_pipeline("reserve+stop-const", spec),
        make_pipeline("reserve+stop-const", spec, stop_decel=0.35, stop_reaction=0.07),
        make_pipeline("none+stop", spec),  # no margins: the exact model boundary
    ]


def _twist(rng: np.random.Generator, spec, scale: float) -> np.ndarray:
    """A twist of about ``scale`` times the wheel-speed limit in a random direction (a few past it)."""
    q = rng.normal(size=3)
    q *= min(1.0, velocity_reserve(spec, q)) * scale
    return q


def _decision(guard, twist, command, dt):
    out = guard._guarded(twist, command, dt)
    return (None if out is None else out.view(np.int64).tolist()), struct.pack("<d", guard.last_scale)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_decision_kernel_gives_the_reference_floats(spec):
    rng = np.random.default_rng(29)
    branches: Counter[str] = Counter()
    for guard in _guards(spec):
        assert guard._compiled(), "numba is importable here: the guard must run its kernel"
        for _ in range(400):
            guard.sense(_ring(rng, len(guard.ray_angles)))
            q = _twist(rng, spec, float(rng.choice([0.0, 0.01, 0.3, 1.0, 1.3])))
            c = _twist(rng, spec, float(rng.choice([0.0, 0.2, 1.0, 2.5])))
            if rng.random() < 0.2:
                c = q * rng.uniform(0.5, 1.2)  # keep going: the motion and the command agree
            if rng.random() < 0.1:
                q = (np.array([np.nan, 0.0, 0.0]), np.zeros(2), q + 1e-3)[rng.integers(0, 3)]  # not checked, or odd
            dt = float(rng.choice([0.02, 0.05]))
            got = _decision(guard, q, c, dt)
            want = (
                None if (ref := guard._guarded_reference(q, c, dt)) is None else ref.view(np.int64).tolist(),
                struct.pack("<d", guard.last_scale),
            )
            assert got == want, (guard.name, q, c, dt)
            kind = "pass" if got[0] is None else "motion" if guard.last_scale == 0.0 else "scaled"
            branches[f"{guard.model} {kind}"] += 1
    assert set(branches) == {f"{m} {k}" for m in ("reserve", "constant") for k in ("pass", "motion", "scaled")}, (
        branches
    )


def test_env_states_give_the_reference_decisions():
    """Along a KiwiDriveObstacles-v0 run (its sensed ranges, odometry and commands): kernel and reference agree."""
    env = gym.make("KiwiDriveObstacles-v0")
    env.reset(seed=3)
    env.action_space.seed(3)
    guard = env.unwrapped.shield
    seen, filter_ = [], guard.filter

    def record(twist, wheels, command, dt):
        seen.append((guard._ranges.copy(), np.array(twist, dtype=float), np.array(command, dtype=float), dt))
        return filter_(twist, wheels, command, dt)

    guard.filter = record
    for _ in range(600):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    env.close()
    kinds: Counter[str] = Counter()
    for ranges, q, c, dt in seen:
        guard._ranges = ranges
        got = _decision(guard, q, c, dt)
        ref = guard._guarded_reference(q, c, dt)
        assert got == ((None if ref is None else ref.view(np.int64).tolist()), struct.pack("<d", guard.last_scale))
        kinds["pass" if ref is None else "guarded"] += 1
    assert kinds["pass"] and kinds["guarded"], kinds


def test_filter_gives_the_reference_result(monkeypatch):
    """The whole filter (report included) with the kernels and with the references: the same floats."""
    rng = np.random.default_rng(31)
    compiled = make_pipeline("reserve+stop", "kiwi_tall")
    compiled.sense(np.ones(len(compiled.ray_angles)))
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    reference = make_pipeline("reserve+stop", "kiwi_tall")
    reference.sense(np.ones(len(reference.ray_angles)))
    assert compiled._compiled() and reference._compiled() is False
    spec = compiled.spec
    guarded = 0
    for _ in range(300):
        ranges = _ring(rng, len(compiled.ray_angles))
        q, c = _twist(rng, spec, float(rng.uniform(0.0, 1.2))), _twist(rng, spec, float(rng.uniform(0.0, 2.0)))
        results = []
        for guard in (compiled, reference):
            guard.sense(ranges)
            res = guard.filter(q, None, c, 0.02)
            rep = res.report
            floats = (res.twist, res.wheel_setpoints, [guard.last_scale, rep.lam, rep.sigma, rep.correction])
            flags = (bool(rep.intervened), int(rep.binding), int(rep.binding_wheel), bool(rep.state_infeasible))
            results.append((*(np.asarray(f, dtype=float).tobytes() for f in floats), *flags))
        assert results[0] == results[1]
        guarded += results[0][3]
    assert guarded > 30


def test_kernel_module_records_the_helpers_it_compiles_in():
    """numba's cache checks only the kernel's own file: both helper files' hashes are recorded here."""
    assert sigma_numba.helpers_sha256() == stop_guard_numba.SIGMA_NUMBA_SHA256
    assert stopping_numba.profile_helpers_sha256() == stop_guard_numba.STOPPING_NUMBA_SHA256
    assert hashlib.sha256(Path(hypot2_module.__file__).read_bytes()).hexdigest() == stop_guard_numba.HYPOT2_SHA256
    with pytest.raises(RuntimeError, match=r"set STOPPING_NUMBA_SHA256 = '[0-9a-f]{64}' in shields/x_numba.py"):
        stopping_numba.check_profile_helpers("0" * 64, "shields/x_numba.py")
