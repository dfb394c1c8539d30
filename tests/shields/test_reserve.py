"""λ and σ: closed forms on the presets, edge values, and shield properties (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kiwi_model import RobotSpec
from kiwi_model.spec import GroundSpec, MotorSpec, Wheel
from shields import (
    BINDING_NAMES,
    Margins,
    ReserveShield,
    acceleration_reserve,
    acceleration_reserve_detail,
    make_shield,
    velocity_reserve,
)
from shields.reserve import constraint_values


def _L(spec):
    return float(np.hypot(*spec.positions[0]))


@pytest.mark.parametrize("robot", ["kiwi", "kiwi_tall"])
def test_top_speeds(robot, request):
    spec = request.getfixturevalue(robot)
    r, W, L = spec.wheel_radius, spec.motor.max_speed, _L(spec)
    # Between wheels: along x (wheel 0 at the front drives along y).
    assert velocity_reserve(spec, np.array([1.0, 0, 0])) == pytest.approx(2 * r * W / math.sqrt(3))
    # Along a drive direction (wheel 0's, y).
    assert velocity_reserve(spec, np.array([0, 1.0, 0])) == pytest.approx(r * W)
    assert velocity_reserve(spec, np.array([0, 0, 1.0])) == pytest.approx(r * W / L)


@pytest.mark.parametrize("robot", ["kiwi", "kiwi_tall"])
def test_slip_limits_front_rear(robot, request):
    spec = request.getfixturevalue(robot)
    mu, g, h, L = spec.ground.mu_static, spec.gravity, spec.cog_height, _L(spec)
    toward = acceleration_reserve_detail(spec, np.zeros(3), np.array([1.0, 0, 0]))
    away = acceleration_reserve_detail(spec, np.zeros(3), np.array([-1.0, 0, 0]))
    assert toward[0] == pytest.approx(mu * g / (math.sqrt(3) - mu * h / L))
    assert away[0] == pytest.approx(mu * g / (math.sqrt(3) + mu * h / L))
    assert BINDING_NAMES[int(toward[1])] == "slip" and BINDING_NAMES[int(away[1])] == "slip"


def test_front_rear_ratio_on_tall(kiwi_tall):
    toward = acceleration_reserve(kiwi_tall, np.zeros(3), np.array([1.0, 0, 0]))
    away = acceleration_reserve(kiwi_tall, np.zeros(3), np.array([-1.0, 0, 0]))
    assert 1.9 < toward / away < 2.1


def test_tipover_limits(kiwi_tall):
    import dataclasses

    # With unlimited grip and torque only tipover binds.
    spec = dataclasses.replace(kiwi_tall, ground=GroundSpec(1e6, 1e6), motor=MotorSpec(30.0, 36.0, 1e4, 1e4))
    g, h, L = spec.gravity, spec.cog_height, _L(spec)
    s_toward, b, w, _ = acceleration_reserve_detail(spec, np.zeros(3), np.array([1.0, 0, 0]))
    assert s_toward == pytest.approx(g * L / (2 * h))
    assert BINDING_NAMES[int(b)] == "tipover" and int(w) == 0
    s_away, b, _, _ = acceleration_reserve_detail(spec, np.zeros(3), np.array([-1.0, 0, 0]))
    # Away from wheel 0 the unloading wheels are the driving ones: as N -> 0 any
    # finite grip gives out a hair before the wheel lifts, so slip may be named.
    assert s_away == pytest.approx(g * L / h, rel=1e-5)
    assert BINDING_NAMES[int(b)] in ("tipover", "slip")


def test_torque_binds_at_speed(kiwi):
    # Near full wheel speed the torque–speed line leaves little motoring torque.
    q = np.array([1.7, 0.0, 0.0])
    sigma, b, _, infeasible = acceleration_reserve_detail(kiwi, q, np.array([1.0, 0, 0]))
    assert not infeasible
    assert BINDING_NAMES[int(b)] == "torque"
    assert sigma < acceleration_reserve(kiwi, np.zeros(3), np.array([1.0, 0, 0]))


def test_edge_values(kiwi):
    assert velocity_reserve(kiwi, np.zeros(3)) == math.inf
    assert acceleration_reserve(kiwi, np.zeros(3), np.zeros(3)) == math.inf
    assert velocity_reserve(kiwi, np.array([np.nan, 0, 0])) == 0.0
    assert acceleration_reserve(kiwi, np.array([np.nan, 0, 0]), np.ones(3)) == 0.0
    # Spinning far beyond the motors' no-load speed is infeasible even at zero acceleration.
    assert acceleration_reserve(kiwi, np.array([0.0, 0.0, 10.0]), np.zeros(3)) == 0.0


@pytest.mark.filterwarnings("error")
def test_subnormal_and_tiny_inputs_warn_nothing(kiwi_tall):
    """A simulator's near-zero twist (subnormal floats) gives λ = inf, σ finite, and no numpy warning."""
    for tiny in (5e-324, 1e-310, 1e-300):
        q = np.array([tiny, -tiny, tiny])
        lam = velocity_reserve(kiwi_tall, q)
        assert lam > 1e299 and velocity_reserve(kiwi_tall, q[None, :])[0] == lam
        assert tiny > 1e-308 or lam == math.inf  # Ω_max over a subnormal peak overflows to inf
        assert acceleration_reserve(kiwi_tall, q, np.array([tiny, 1.0, -tiny])) > 0


def test_margins_shrink_sigma(kiwi_tall):
    xi = np.array([1.0, 0.0, 0.0])
    full = acceleration_reserve(kiwi_tall, np.zeros(3), xi)
    assert acceleration_reserve(kiwi_tall, np.zeros(3), xi, Margins(k_mu=0.8)) < full
    assert acceleration_reserve(kiwi_tall, np.zeros(3), xi, Margins(k_n=0.5)) <= full
    with pytest.raises(ValueError, match="k_mu"):
        Margins(k_mu=1.5)


# ------------------------------------------------------------------ properties
@st.composite
def specs(draw):
    n = draw(st.sampled_from([3, 4]))
    L = draw(st.floats(0.15, 0.4))
    if n == 3:
        th0 = draw(st.floats(0, 120))
        angles = [th0 + 120 * i for i in range(3)]
        drives = [a + 90 for a in angles]
    else:
        angles = [45, 135, 225, 315]
        drives = [a + 90 for a in angles]
    wheels = tuple(
        Wheel((L * math.cos(math.radians(a)), L * math.sin(math.radians(a))), d)
        for a, d in zip(angles, drives, strict=True)
    )
    mu_s = draw(st.floats(0.3, 1.0))
    speed = draw(st.floats(10, 40))
    return RobotSpec(
        mass=draw(st.floats(5, 40)),
        yaw_inertia=draw(st.floats(0.05, 1.0)),
        wheel_radius=draw(st.floats(0.03, 0.08)),
        wheel_inertia=draw(st.floats(0.0, 0.01)),
        wheels=wheels,
        motor=MotorSpec(speed, speed * draw(st.floats(1.0, 1.5)), draw(st.floats(2, 10)), draw(st.floats(1, 6))),
        ground=GroundSpec(mu_s, mu_s * draw(st.floats(0.5, 1.0))),
        cog=(draw(st.floats(-0.03, 0.03)), draw(st.floats(-0.03, 0.03))),
        cog_height=draw(st.floats(0.0, 0.4)),
    )


vec = st.lists(st.floats(-3, 3), min_size=3, max_size=3).map(np.array)
DT = 0.02


@settings(max_examples=200, deadline=None)
@given(spec=specs(), frac=vec, cmd=vec)
def test_shield_output_is_feasible(spec, frac, cmd):
    # A current state inside the velocity polytope.
    q = frac / 3.0 * 0.9
    q = q * min(1.0, velocity_reserve(spec, q))
    shield = ReserveShield(spec)
    res = shield.filter(q, None, cmd, DT)
    assert np.isfinite(res.twist).all()
    assert velocity_reserve(spec, res.twist) >= 1 - 1e-9
    if res.report.state_infeasible:
        # Braking: never faster than the current state.
        assert np.linalg.norm(res.twist) <= np.linalg.norm(q) + 1e-12
    else:
        xi = (res.twist - q) / DT
        assert acceleration_reserve(spec, q, xi) >= 1 - 1e-9


@settings(max_examples=200, deadline=None)
@given(spec=specs(), frac=vec, cmd=vec, over=st.floats(1.001, 1.5))
def test_pull_back_inside_the_speed_limit_is_a_checked_acceleration(spec, frac, cmd, over):
    # A reading past the wheel-speed limit (noise, a push): the pull back in must not slip a wheel.
    if not np.any(frac):
        return
    with np.errstate(invalid="ignore"):
        q = frac * (over * velocity_reserve(spec, frac))
    if not np.isfinite(q).all():
        return  # a subnormal frac: λ(frac) = inf and q is NaN, the unknown state (tested on its own)
    shield = ReserveShield(spec)
    if (constraint_values(spec, q, np.zeros(3), shield.margins)[0] > 0).any():
        return  # infeasible even at rest: the recovery branch, tested below
    res = shield.filter(q, None, cmd, DT)
    assert acceleration_reserve(spec, q, (res.twist - q) / DT, shield.margins) >= 1 - 1e-9
    assert velocity_reserve(spec, res.twist) >= velocity_reserve(spec, q) * (1 - 1e-12)
    assert np.array_equal(res.twist, shield.filter(q[None], None, cmd[None], DT).twist[0])


@settings(max_examples=100, deadline=None)
@given(spec=specs(), frac=vec, direction=vec)
def test_feasible_command_passes_unchanged(spec, frac, direction):
    q = frac / 3.0 * 0.5
    q = q * min(1.0, velocity_reserve(spec, q))
    if acceleration_reserve(spec, q, np.zeros(3)) == 0.0:
        return  # infeasible state: nothing passes unchanged
    u = direction
    if not np.any(u):
        return
    shield = ReserveShield(spec)
    # Half the shield's own reserve (its margins, not the exact boundary's).
    sigma = acceleration_reserve(spec, q, u, shield.margins)
    qc = q + DT * 0.5 * min(sigma, 1e3) * u
    if velocity_reserve(spec, qc) < 1.0:
        return
    # Feasible means at both ends of the period (the shield checks the end state too).
    g0, g1 = constraint_values(spec, qc, (qc - q) / DT, shield.margins)
    if (g0 + g1 > 0).any():
        return
    res = shield.filter(q, None, qc, DT)
    assert not res.report.intervened
    assert np.array_equal(res.twist, qc)


@settings(max_examples=60, deadline=None)
@given(spec=specs(), data=st.data())
def test_batched_equals_single(spec, data):
    rng = np.random.default_rng(data.draw(st.integers(0, 2**31)))
    q = rng.normal(size=(20, 3)) * 0.3
    qc = rng.normal(size=(20, 3))
    for name in ("reserve", "constant-safe", "constant-datasheet", "none"):
        shield = make_shield(name, spec)
        batch = shield.filter(q, None, qc, DT)
        for k in range(20):
            one = shield.filter(q[k], None, qc[k], DT)
            assert np.array_equal(one.twist, batch.twist[k]), name
            assert one.report.sigma == batch.report.sigma[k] or (
                math.isnan(one.report.sigma) and math.isnan(batch.report.sigma[k])
            )
            assert one.report.binding == batch.report.binding[k]


@settings(max_examples=100, deadline=None)
@given(spec=specs(), q=vec, k=st.floats(0.1, 10))
def test_lambda_scales_inversely(spec, q, k):
    if not np.any(q):
        return
    assert velocity_reserve(spec, k * q) == pytest.approx(velocity_reserve(spec, q) / k, rel=1e-12)


def test_nan_inputs_never_return_nan(kiwi_tall):
    shield = ReserveShield(kiwi_tall)
    for q, qc in [
        (np.array([np.nan, 0, 0]), np.ones(3)),
        (np.zeros(3), np.array([np.inf, 0, 0])),
        (np.array([np.inf, -np.inf, np.nan]), np.array([np.nan, np.nan, np.nan])),
    ]:
        res = shield.filter(q, None, qc, DT)
        assert np.isfinite(res.twist).all() and np.isfinite(res.wheel_setpoints).all()
        assert velocity_reserve(kiwi_tall, res.twist) >= 1.0


def test_infeasible_state_brakes(kiwi):
    # Beyond the torque–speed line: the shield must slow down, not hold.
    q = np.array([0.0, 0.0, 10.0])
    g0, _ = constraint_values(kiwi, q, np.zeros(3))
    assert (g0 > 0).any()
    res = ReserveShield(kiwi).filter(q, None, q, DT)
    assert res.report.state_infeasible
    assert abs(res.twist[2]) < abs(q[2])


def test_report_names_binding(kiwi_tall):
    res = ReserveShield(kiwi_tall, Margins()).filter(np.zeros(3), None, np.array([3.0, 0, 0]), DT)
    assert res.report.intervened
    assert res.report.binding_name == "slip"
    # The default margins keep 30 % of wheel 1's and 2's static load: that floor binds first toward wheel 0.
    res = ReserveShield(kiwi_tall).filter(np.zeros(3), None, np.array([3.0, 0, 0]), DT)
    assert res.report.binding_name == "tipover"
    res = ReserveShield(kiwi_tall).filter(np.array([1.7, 0, 0]), None, np.array([3.0, 0, 0]), DT)
    assert res.report.binding_name in ("wheel_speed", "torque")


def test_make_shield_errors(kiwi):
    with pytest.raises(ValueError, match=r"unknown shield 'resrve'; choose one of: reserve, constant-safe"):
        make_shield("resrve", kiwi)
    with pytest.raises(ValueError, match="k_muu"):
        make_shield("reserve", kiwi, k_muu=0.5)
    assert make_shield("reserve", kiwi, k_mu=0.8).margins.k_mu == 0.8


def test_end_of_period_check_prevents_spin_slip(kiwi_tall):
    # Spinning fast while translating: the ω × v terms move over one period.
    shield = ReserveShield(kiwi_tall)
    q = np.array([-0.515, 0.028, 2.681])
    qc = np.array([1.73, 1.5, 6.0])
    res = shield.filter(q, None, qc, DT)
    xi = (res.twist - q) / DT
    g0, g1 = constraint_values(kiwi_tall, res.twist, xi, shield.margins)
    assert (g0 + g1 <= 1e-9).all(), "a limit is violated at the end of the period"
    g0s, g1s = constraint_values(kiwi_tall, q, xi, shield.margins)
    assert (g0s + g1s <= 1e-9).all()
