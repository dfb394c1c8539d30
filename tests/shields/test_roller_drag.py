"""The roller drag in the reserve shield's rows: the term against a direct computation and the simulator, its checks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import ConfigError, load_robot, mechanics
from kiwi_model.generate import random_robots
from kiwi_model.mechanics import roller_drag_share
from shields import Margins, ReserveShield, coasting_accel, make_shield, shield_margins, velocity_reserve
from shields.constraints import ROLLER_DAMPING, constraint_values

SPECS = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + random_robots(3, 6)
IDS = ["kiwi", "kiwi_tall", "omni4"] + [f"generated-{k}" for k in range(6)]


def direct_drag_traction(spec, q: np.ndarray, damping: float) -> np.ndarray:
    """Each roller's drag −c v⊥ e_i at its contact point, balanced by traction along d_i (minimum norm)."""
    vx, vy, w = q
    wrench = np.zeros(3)
    for p, d in zip(spec.positions, spec.directions, strict=True):
        e = np.array([-d[1], d[0]])  # the roller axis
        v_contact = np.array([vx - w * p[1], vy + w * p[0]])  # the contact point's ground velocity
        f = -damping * (v_contact @ e) * e
        arm = p - np.asarray(spec.cog)
        wrench += (f[0], f[1], arm[0] * f[1] - arm[1] * f[0])
    return np.linalg.pinv(spec.force_matrix) @ -wrench


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_the_drag_term_is_each_rollers_drag_distributed_by_pinv(spec):
    rng = np.random.default_rng(3)
    n, r = spec.n_wheels, spec.wheel_radius
    for _ in range(20):
        q = rng.normal(size=3) * rng.choice([0.1, 1.0, 3.0])
        damping = float(rng.uniform(0.05, 3.0))
        xi = rng.normal(size=3)
        with_drag, g1 = constraint_values(spec, q, xi, Margins(roller_damping=damping))
        without, g1_free = constraint_values(spec, q, xi, Margins())
        f = direct_drag_traction(spec, q, damping)
        expected = np.concatenate([np.zeros(n), f, -f, r * f, -r * f])  # tipover, slip±, τ_hi, τ_lo
        scale = 1e-12 * (1.0 + np.max(np.abs(without)))
        np.testing.assert_allclose(with_drag - without, expected, rtol=1e-9, atol=scale)
        assert np.array_equal(g1, g1_free)  # the drag depends on the twist, not on the acceleration
    assert np.max(np.abs(roller_drag_share(spec, 1.0))) > 0


@pytest.mark.parametrize("name", ["kiwi", "omni4", "rand-0-0"])
def test_the_simulator_cruising_needs_the_models_traction_plus_the_drag_term(name):
    spec = random_robots(0, 1)[0] if name == "rand-0-0" else load_robot(name)
    q = np.array([0.3, -0.2, 0.8])
    q = q * min(1.0, 0.6 * float(velocity_reserve(spec, q)))
    sim = Simulator(spec)
    rep = sim.reset(twist=q)
    setpoints = spec.jacobian @ q / spec.wheel_radius
    for _ in range(100):
        rep = sim.step(setpoints)
    model = mechanics.wheel_forces(spec, rep.twist, np.zeros(3))
    drag = roller_drag_share(spec, SimConfig().roller_damping) @ rep.twist
    size = np.max(np.abs(drag))
    assert np.max(np.abs(rep.forces - (model + drag))) < 0.02 * size
    assert np.max(np.abs(rep.forces - model)) > 0.5 * size  # without the term the model misses it


def test_the_shields_default_is_the_nominal_rollers_the_simulators_too(kiwi):
    assert shield_margins(kiwi).roller_damping == ROLLER_DAMPING == SimConfig().roller_damping
    assert ReserveShield(kiwi).margins.roller_damping == ROLLER_DAMPING
    assert Margins().roller_damping == 0.0  # MODEL.md's exact model: rollers that roll freely


def test_shield_params_set_the_robots_own_rollers(kiwi_tall):
    default = shield_margins(kiwi_tall)
    shield = make_shield("reserve", kiwi_tall, roller_damping=1.5)
    assert shield.margins == dataclasses.replace(default, roller_damping=1.5)
    assert make_shield("reserve", kiwi_tall, margins={"roller_damping": 0}).margins.roller_damping == 0.0
    q, xi = np.array([1.0, 0.5, 2.0]), np.array([1.0, 0.0, 0.0])
    sigmas = [
        float(make_shield("reserve", kiwi_tall, roller_damping=c).filter(q, None, q + 0.02 * xi, 0.02).report.sigma)
        for c in (0.0, 0.5, 2.0)
    ]
    assert sigmas[0] > sigmas[1] > sigmas[2]  # more drag, less reserve to accelerate along the motion


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf, -math.inf])
def test_bad_roller_damping_is_a_one_line_error_naming_the_field(kiwi, bad):
    with pytest.raises(ConfigError, match="roller_damping") as err:
        make_shield("reserve", kiwi, roller_damping=bad)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="roller_damping: must be a finite number >= 0"):
        Margins(roller_damping=bad)
    with pytest.raises(ConfigError, match="roller_damping"):
        make_shield("reserve", kiwi, roller_damping="lots")


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_coasting_needs_no_traction_with_the_drag(spec):
    rng = np.random.default_rng(4)
    margins = Margins(roller_damping=ROLLER_DAMPING)
    n = spec.n_wheels
    q = rng.normal(size=(30, 3))
    g0, g1 = constraint_values(spec, q, coasting_accel(spec, q, ROLLER_DAMPING), margins)
    g = g0 + g1
    traction = 0.5 * (g[:, n : 2 * n] - g[:, 2 * n : 3 * n])  # (F − μN) − (−F − μN) = 2F
    assert np.max(np.abs(traction)) < 1e-9 * (1.0 + np.max(np.abs(g0)))
    g0, g1 = constraint_values(spec, q, coasting_accel(spec, q), margins)  # ignoring the drag: F = D q
    f = 0.5 * ((g0 + g1)[:, n : 2 * n] - (g0 + g1)[:, 2 * n : 3 * n])
    np.testing.assert_allclose(f, q @ roller_drag_share(spec, ROLLER_DAMPING).T, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_the_plain_float_step_is_the_batched_step_with_a_heavy_drag(spec):
    """Bit for bit, references on both sides, with a drag large enough to bind (its screening bound included)."""
    shield = ReserveShield(spec, dataclasses.replace(shield_margins(spec), roller_damping=5.0))
    rng = np.random.default_rng(8)
    q = rng.normal(size=(200, 3)) * 0.5
    q *= np.minimum(1.0, 0.95 * np.asarray(velocity_reserve(spec, q)))[:, None]
    qc = rng.normal(size=(200, 3)) * rng.choice([0.1, 1.0, 5.0], (200, 1))
    batch = shield._filter_batch(q, None, qc, 0.02)
    bound = 0
    for k in range(len(q)):
        one = shield._scalar.filter(q[k], None, qc[k], 0.02)
        assert np.array_equal(one.twist, batch.twist[k]), k
        assert one.report.binding == batch.report.binding[k], k
        bound += bool(one.report.intervened)
    assert bound > 20
