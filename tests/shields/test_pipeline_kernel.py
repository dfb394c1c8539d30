"""The one-call shield step (shields.pipeline_numba) against the three calls it joins, bit for bit.

Two pipelines of the same robot and settings take the same stream of readings
and commands, one with the joined step and one without: every result (twist,
setpoints, report) and the estimator state each step leaves must have the
same bits. The stream has clean and noisy readings, non-finite readings
(the joined step hands those back), NaN, huge and signed-zero commands,
resets, and several delays and feedback modes, on presets and generated
robots; the joined step must have run on most steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from kiwi_model import load_robot
from kiwi_model.generate import random_robots
from shields import ConstantLimitShield, LimitBox, NoShield, make_pipeline

pytest.importorskip("numba")
pytestmark = pytest.mark.filterwarnings(
    "ignore:invalid value encountered:RuntimeWarning", "ignore:overflow encountered:RuntimeWarning"
)

SPECS = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + random_robots(31, 4)
IDS = ["kiwi", "kiwi_tall", "omni4"] + [f"generated-{k}" for k in range(4)]
CONFIGS = [
    {},
    {"feedback": "closed_loop", "command_delay": 1},
    {"feedback": "estimator", "command_delay": 1, "encoder_noise": 0.3},
    {"feedback": "estimator", "command_delay": 3, "deadband": 0.0, "recovery": "brake"},
    {"feedback": "estimator", "encoder_noise": 0.1, "end_hold": False},
]


#: The cores with a joined step: the reserve shield, a box (the safe one; the datasheet's tips robots), none.
SHIELDS = ["reserve", "constant-safe", "constant-datasheet", "none"]


def _bits(x: object) -> bytes:
    a = np.asarray(x, dtype=float)
    return a.tobytes()


def _result(res) -> tuple:
    r = res.report
    return (
        _bits(res.twist),
        _bits(res.wheel_setpoints),
        _bits([r.lam, r.sigma, r.correction]),
        (int(r.binding), int(r.binding_wheel), bool(r.intervened), bool(r.state_infeasible)),
    )


def _estimate(pipe) -> tuple:
    est = pipe.estimator
    return (None if est._state is None else est._state.tobytes(), est._head)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@pytest.mark.parametrize("settings", CONFIGS, ids=range(len(CONFIGS)))
@pytest.mark.parametrize("shield", SHIELDS)
def test_the_joined_step_is_the_three_calls(spec, settings, shield, monkeypatch):
    monkeypatch.setenv("KIWI_KERNELS", "numba")  # the three calls compiled too, whatever the run's choice
    if shield != "reserve":
        settings = {k: v for k, v in settings.items() if k not in ("end_hold", "recovery")}  # the reserve's own
    joined, apart = make_pipeline(shield, spec, **settings), make_pipeline(shield, spec, **settings)
    if joined._passthrough:
        pytest.skip("no estimator step to join")
    apart._fused = False
    taken = 0
    step = joined._fused_step

    def counted(*args):
        nonlocal taken
        out = step(*args)
        taken += out is not None
        return out

    joined._fused_step = counted
    rng = np.random.default_rng(7)
    n, top = spec.n_wheels, spec.motor.max_speed
    steps = 400
    for pipe in (joined, apart):
        pipe.reset(np.zeros(n))
    w = np.zeros(n)
    for k in range(steps):
        z = w + rng.normal(0.0, 0.3, n)
        roll = rng.random()
        if roll < 0.02:
            z[rng.integers(n)] = np.nan
        elif roll < 0.03:
            z[rng.integers(n)] = np.inf
        c = rng.uniform(-1.5, 1.5, 3) * np.array([1.0, 1.0, 4.0])
        roll = rng.random()
        if roll < 0.02:
            c[rng.integers(3)] = np.nan
        elif roll < 0.03:
            c = c * 1e300
        elif roll < 0.05:
            c = np.array([-0.0, 0.0, -0.0])
        results = [pipe.filter(None, z.copy(), c.copy(), 0.02) for pipe in (joined, apart)]
        assert _result(results[0]) == _result(results[1]), k
        assert _estimate(joined) == _estimate(apart), k
        w = np.clip(np.nan_to_num(np.asarray(results[1].wheel_setpoints, dtype=float)), -top, top)
        if rng.random() < 0.01:
            for pipe in (joined, apart):
                pipe.reset(np.zeros(n))
            w = np.zeros(n)
    assert taken > 0.9 * steps


def test_not_joined_where_the_command_moves_between_the_calls(monkeypatch):
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    spec = load_robot("kiwi")
    assert make_pipeline("reserve", spec, feedback="estimator", max_jerk=50.0)._choose_fused() is False
    assert make_pipeline("reserve", spec, feedback="estimator", saturation="axis")._choose_fused() is False
    for name in ("reserve", "constant-safe", "constant-datasheet", "none"):
        assert make_pipeline(name, spec, feedback="estimator")._choose_fused(), name
    # A box the kernels do not know (one-sided bounds) and a core's subclass keep the three calls.
    one_sided = LimitBox((0.5, 0.5, 1.0), (1.0, 1.0, 2.0), (1.0, 1.0, 2.0), min_velocity=(-0.2, -0.5, -1.0))
    assert make_pipeline(ConstantLimitShield(spec, one_sided), spec, feedback="estimator")._choose_fused() is False

    class Louder(NoShield):
        pass

    assert make_pipeline(Louder(spec), spec, feedback="estimator")._choose_fused() is False
    monkeypatch.setenv("KIWI_KERNELS", "reference")
    assert make_pipeline("reserve", spec, feedback="estimator")._choose_fused() is False


def test_a_core_filter_replaced_on_the_instance_is_still_called():
    """A recorder put on the core (as ``kiwi perf`` records the states it sees) must see every period."""
    pipe = make_pipeline("reserve", load_robot("kiwi_tall"))
    core, seen = pipe.core, []
    inner = core.filter

    def record(twist, wheels, command, dt):
        seen.append(command)
        return inner(twist, wheels, command, dt)

    core.filter = record
    pipe.reset(np.zeros(3))
    for _ in range(5):
        pipe.filter(None, np.zeros(3), np.array([0.3, 0.0, 0.1]), 0.02)
    assert len(seen) == 5
