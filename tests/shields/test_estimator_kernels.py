"""The state estimator's compiled kernels against its numpy code, bit for bit.

Two estimators, one on the kernels and one on the reference, take the same
stream of readings and setpoints: every prediction (twist and wheel speeds)
must have the same bits (every NaN alike, the sign of zero included), and so
must the state each call leaves (last setpoints, tracking error, the ring of
setpoints in flight and its head). The stream reaches every branch: open
loop, closed loop and the estimator with and without a deadband, errors
inside and outside it, several delays, non-finite and huge readings and
setpoints, signed zeros, resets with and without setpoints, readings that
are not one robot's float64 vector (a list, integers, a strided view, a
batch); on the presets and on generated robots. The branches are counted.
"""

from __future__ import annotations

import sys
import warnings
from collections import Counter

import numpy as np
import pytest

from kiwi_model import load_robot
from kiwi_model.config import build
from kiwi_model.generate import random_robots
from shields import EstimatorConfig, StateEstimator, make_pipeline, numba_dispatch

pytest.importorskip("numba")
pytestmark = pytest.mark.filterwarnings(
    "ignore:invalid value encountered:RuntimeWarning", "ignore:overflow encountered:RuntimeWarning"
)

from shields import estimator_numba  # noqa: E402  (needs numba)

SPECS = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + random_robots(23, 6)
IDS = ["kiwi", "kiwi_tall", "omni4"] + [f"generated-{k}" for k in range(6)]
CONFIGS = [
    {"feedback": "open_loop"},
    {"feedback": "open_loop", "command_delay": 2},
    {"feedback": "closed_loop", "command_delay": 1},
    {"feedback": "estimator"},
    {"feedback": "estimator", "command_delay": 1, "encoder_noise": 0.3},
    {"feedback": "estimator", "command_delay": 3, "encoder_noise": 0.05, "deadband": 0.0},
]


def assert_same_array(a: object, b: object, what: str) -> None:
    """Same shape, dtype and bits (every NaN alike)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype, (what, a.shape, b.shape, a.dtype, b.dtype)
    nan = np.isnan(a)
    assert np.array_equal(nan, np.isnan(b)), what
    assert np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)), (what, a, b)


def assert_same_state(got: StateEstimator, ref: StateEstimator) -> None:
    assert (got._state is None) == (ref._state is None)
    if got._state is not None:
        assert_same_array(got._state, ref._state, "state")
    assert got._head == ref._head


def pair(spec, cfg: dict) -> tuple[StateEstimator, StateEstimator]:
    """(on the kernels, on the reference) with one configuration."""
    config = build(EstimatorConfig, cfg, "test")
    fast, ref = StateEstimator(spec, config), StateEstimator(spec, config)
    fast._kernels, ref._kernels = estimator_numba, False
    return fast, ref


def _vector(rng: np.random.Generator, base: np.ndarray, kind: int) -> object:
    """A reading or a setpoint near ``base``: mostly plain, sometimes one of the awkward kinds."""
    n = base.shape[0]
    v = base + rng.normal(size=n) * rng.choice([0.01, 0.3, 2.0])
    if kind == 1:
        v[rng.integers(n)] = rng.choice([np.nan, np.inf, -np.inf])
    elif kind == 2:
        v[rng.integers(n)] = rng.choice([1e300, -1e300, 1e308])
    elif kind == 3:
        v[rng.integers(n)] = -0.0
        v[rng.integers(n)] = 0.0
    elif kind == 4:
        return v.tolist()  # not an array: the reference path
    elif kind == 5:
        return np.round(v).astype(np.int64)  # integers: the reference path
    elif kind == 6:
        return np.repeat(v, 2)[::2]  # a strided view
    return v


def drive(spec, cfg: dict, seed: int, steps: int = 400) -> Counter:
    """Run both estimators over one drawn stream, comparing every call; count what the stream reached."""
    rng = np.random.default_rng(seed)
    fast, ref = pair(spec, cfg)
    n, seen = spec.n_wheels, Counter()
    calls = Counter()
    kernels = estimator_numba.predict_one, estimator_numba.commit_one, estimator_numba.start_one

    def counted(fn, key):
        def wrapper(*args):
            ok = fn(*args)
            calls[key, ok] += 1
            return ok

        return wrapper

    estimator_numba.predict_one = counted(kernels[0], "predict")
    estimator_numba.commit_one = counted(kernels[1], "commit")
    estimator_numba.start_one = counted(kernels[2], "start")
    try:
        u = np.zeros(n)
        for _ in range(steps):
            roll = rng.integers(0, 30)
            if roll == 0:
                start = None if rng.integers(2) else rng.normal(size=n)
                fast.reset(start), ref.reset(start)
                seen["reset"] += 1
            elif roll == 1:  # a non-finite start is refused, and the state forgotten, on either path
                start = np.full(n, np.nan)
                for e in (fast, ref):
                    with pytest.raises(ValueError, match="wheel_setpoints must be finite"):
                        e.reset(start)
                seen["bad reset"] += 1
            kind = int(rng.integers(0, 16))
            z = _vector(rng, np.asarray(u, dtype=float), kind if kind < 7 else 0)
            (qf, wf), (qr, wr) = fast.predict(z), ref.predict(z)
            assert_same_array(qf, qr, "twist")
            assert_same_array(wf, wr, "wheel speeds")
            assert_same_state(fast, ref)
            if ref._state is not None and ref.gain > 0:
                band = ref._band
                e = np.abs(ref._state[1])
                seen["nan error"] += int(np.isnan(e).any())
                seen["inside band"] += int((e <= band).any()) if band > 0 else 0
                seen["outside band"] += int((e > band).any()) if band > 0 else 0
            kind = int(rng.integers(0, 16))
            u = _vector(rng, np.nan_to_num(np.asarray(wf, dtype=float)), kind if kind < 7 else 0)
            fast.commit(u), ref.commit(u)
            assert_same_state(fast, ref)
            if not np.isfinite(np.asarray(u, dtype=float)).all():
                u = np.zeros(n)
    finally:
        estimator_numba.predict_one, estimator_numba.commit_one, estimator_numba.start_one = kernels
    seen.update({f"{k}:{ok}": v for (k, ok), v in calls.items()})
    return seen


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@pytest.mark.parametrize("cfg", CONFIGS, ids=[f"cfg{k}" for k in range(len(CONFIGS))])
def test_kernels_are_the_numpy_estimator(spec, cfg):
    seen = drive(spec, cfg, seed=10 * SPECS.index(spec) + CONFIGS.index(cfg))
    # The kernels ran, and also turned down a non-finite reading and a non-finite setpoint.
    for key in ("predict:True", "predict:False", "commit:True", "commit:False", "start:True", "reset", "bad reset"):
        assert seen[key] > 0, (key, seen)


def test_the_streams_reach_every_branch(kiwi_tall):
    seen = drive(kiwi_tall, {"feedback": "estimator", "command_delay": 1, "encoder_noise": 0.3}, seed=5, steps=800)
    for key in ("nan error", "inside band", "outside band"):
        assert seen[key] > 0, (key, seen)


def test_either_path_continues_the_others_state(kiwi_tall):
    cfg = {"feedback": "estimator", "command_delay": 2, "encoder_noise": 0.2}
    mixed, ref = pair(kiwi_tall, cfg)
    rng = np.random.default_rng(3)
    mixed.reset(np.zeros(3)), ref.reset(np.zeros(3))
    for k in range(60):
        mixed._kernels = estimator_numba if k % 3 else False  # switch path every few calls
        z = rng.normal(size=3)
        (qm, wm), (qr, wr) = mixed.predict(z), ref.predict(z)
        assert_same_array(wm, wr, "wheel speeds")
        assert_same_array(qm, qr, "twist")
        mixed.commit(wm + 0.1), ref.commit(wr + 0.1)
        assert_same_state(mixed, ref)


def test_batches_and_one_robot_in_turn(kiwi):
    fast, ref = pair(kiwi, {"feedback": "estimator", "command_delay": 1, "encoder_noise": 0.1})
    rng = np.random.default_rng(8)
    for shape in [(3,), (5, 3), (5, 3), (3,), (3,), (2, 3), (3,)]:
        z = rng.normal(size=shape)
        (qf, wf), (qr, wr) = fast.predict(z), ref.predict(z)
        assert_same_array(wf, wr, "wheel speeds")
        assert_same_array(qf, qr, "twist")
        fast.commit(wf * 0.5), ref.commit(wr * 0.5)
        assert_same_state(fast, ref)
    fast.commit(np.ones((4, 3))), ref.commit(np.ones((4, 3)))  # setpoints of another shape: the drives hold them
    assert_same_state(fast, ref)
    assert ref._state.shape == (4, 4, 3)


@pytest.mark.parametrize("shield", ["reserve", "none", "constant-datasheet"])
def test_the_pipeline_gives_the_same_results_on_either_path(kiwi_tall, shield, monkeypatch):
    results = {}
    for kernels in ("numba", "reference"):
        monkeypatch.setenv("KIWI_KERNELS", kernels)
        pipe = make_pipeline(shield, kiwi_tall, command_delay=1, feedback="estimator", encoder_noise=0.3)
        pipe.reset(np.zeros(3))
        rng = np.random.default_rng(11)
        out = []
        w = np.zeros(3)
        for _ in range(200):
            res = pipe.filter(np.zeros(3), w + rng.normal(size=3) * 0.3, rng.uniform(-1, 1, 3), 0.02)
            out.append(res)
            w = res.wheel_setpoints
        results[kernels] = out
        if kernels == "numba":  # the estimator's own kernels, or the core's one-call step that holds them
            assert pipe.estimator._kernels is estimator_numba or pipe._fused
        else:
            assert pipe.estimator._kernels is False and pipe._fused is False
    for got, ref in zip(results["numba"], results["reference"], strict=True):
        assert_same_array(got.twist, ref.twist, "twist")
        assert_same_array(got.wheel_setpoints, ref.wheel_setpoints, "wheel setpoints")
        assert got.report == ref.report


def _jerk_stream(n: int, seed: int, steps: int = 300) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """(reading, command, reset first) per step: mostly plain, some non-finite, some resets."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(steps):
        z = rng.normal(size=n) * rng.choice([0.3, 3.0, 20.0])
        c = rng.uniform(-1.5, 1.5, 3) * rng.choice([0.1, 1.0, 3.0])
        if k % 37 == 5:
            c[k % 3] = np.nan  # the core stops; the limit lets it through
        if k % 41 == 7:
            z[0] = np.inf  # a reading the estimator passes through
        out.append((z, c, k % 53 == 9))
    return out


@pytest.mark.parametrize("spec", SPECS[:5], ids=IDS[:5])
@pytest.mark.parametrize("max_jerk", [2.0, 40.0])
def test_the_jerk_limit_gives_the_same_floats_on_either_path(spec, max_jerk, monkeypatch):
    stream = _jerk_stream(spec.n_wheels, int(max_jerk))
    runs = {}
    for kernels in ("numba", "reference"):
        monkeypatch.setenv("KIWI_KERNELS", kernels)
        pipe = make_pipeline("reserve", spec, feedback="estimator", encoder_noise=0.2, max_jerk=max_jerk)
        pipe.reset(np.zeros(spec.n_wheels))
        steps = []
        for z, c, reset in stream:
            if reset:
                pipe.reset(np.zeros(spec.n_wheels))
            res = pipe.filter(np.zeros(3), z.copy(), c.copy(), 0.02)
            steps.append((res, pipe._accel.copy()))
        assert pipe._kernels is (estimator_numba if kernels == "numba" else False)
        runs[kernels] = steps
    seen = Counter()
    for (fast, a_fast), (ref, a_ref) in zip(runs["numba"], runs["reference"], strict=True):
        assert_same_array(fast.twist, ref.twist, "twist")
        assert_same_array(fast.wheel_setpoints, ref.wheel_setpoints, "wheel setpoints")
        assert_same_array(a_fast, a_ref, "applied acceleration")
        seen["nan" if np.isnan(a_ref).any() else "limited" if fast.report.intervened else "free"] += 1
    assert seen["limited"] > 0 and seen["free"] > 0, seen


def test_without_numba_the_estimator_runs_its_reference_with_one_warning(kiwi_tall, monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)  # import numba now raises ImportError
    monkeypatch.setattr(numba_dispatch, "_numba", None)
    monkeypatch.delenv("KIWI_KERNELS", raising=False)
    e = StateEstimator(kiwi_tall)
    e.reset(np.zeros(3))
    with pytest.warns(RuntimeWarning, match="numba is not importable"):
        e.predict(np.ones(3))
    assert e._kernels is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        StateEstimator(kiwi_tall).predict(np.ones(3))  # once per process
