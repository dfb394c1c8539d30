"""The validation: the bracket on the presets, generated robots, step-boundary labels, drive tuning, outside the model.

Sizes are CI-sized: on the presets a few bracket cases, the onset search on four
directions, tracking, substep halving and NoShield; on generated robots four
planar directions, no α, a four-step onset search, no tracking or substep checks.
``kiwi validate --generated 20`` runs the full sets.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import kiwi_tools.validate as val
from kiwi_env import mechanics
from kiwi_env.generate import random_robots
from kiwi_env.sim import SimConfig, Simulator, reference_drive_lag
from kiwi_env.spec import load_robot
from kiwi_tools.validate import (
    K_OVER,
    K_SAFE,
    check_noshield,
    check_substep,
    check_tracking,
    directions,
    main,
    probes,
    run_accel,
    validate_accel,
    verdict,
)
from kiwi_tools.validate.boundary import start_boundary

SMALL = {"n_planar": 4, "alpha": False, "onset_iters": 4, "checks": False}
# A five-wheel robot, a three-wheel one and a heavy three-wheel one (drive gains × 7.4) of seed 0.
GENERATED = (1, 11, 16)


@pytest.fixture(scope="module")
def robots():
    return random_robots(0, max(GENERATED) + 1)


@pytest.fixture(scope="module")
def tall():
    return load_robot("kiwi_tall")


@pytest.fixture(scope="module")
def kiwi():
    return load_robot("kiwi")


@pytest.mark.parametrize("index", GENERATED)
def test_generated_robot_passes_or_is_outside_the_model(robots, index):
    """Every case the model covers passes the bracket; anything else carries a reason."""
    v = val.validate_robot(robots[index], **SMALL)
    assert v.status in ("pass", "outside"), val.format_verdict(v)
    assert not v.reasons
    if v.status == "outside":
        assert v.outside and all(v.outside)
    inside = [r for r in v.all_cases if not r.outside]
    assert inside and all(r.passed for r in inside)
    # Four halvings of [0.5, 1.5]: the bins next to 1 are centred on 0.969 and 1.031.
    assert all(abs(r.onset - 1.0) < 0.04 for r in inside), [(r.case.label, r.onset) for r in inside]


def test_labels_come_from_the_step_boundary():
    """From a cruise, the torque–speed line binds by the step's end: the label is torque, σ(q) says tipover."""
    tall = val.tipover_variant(load_robot("kiwi_tall"))
    res = val.validate_accel(tall, n_planar=1, alpha=False, onset_iters=0, progress=False)
    cruise = next(r for r in res if r.case.start == "cruise")
    sim = Simulator(tall, val.validation_config(tall))
    b, binding, wheel = val.step_boundary_detail(
        tall, sim.reset(twist=cruise.case.q0), np.array(cruise.case.direction), 0.02
    )
    assert (cruise.binding, cruise.wheel, cruise.sigma) == (binding, wheel, pytest.approx(b))
    assert cruise.binding_start == "tipover" and cruise.binding == "torque"
    assert cruise.sigma < cruise.sigma_start
    assert cruise.passed and cruise.kind == "torque"


def test_drive_gains_match_the_reference_lag(robots):
    """kiwi_tall keeps the default gains; a heavier robot gets J_eff / Kp equal to kiwi_tall's."""
    tall = load_robot("kiwi_tall")
    assert val.validation_config(tall) == SimConfig(model_matching=True)
    heavy = robots[16]
    cfg = val.validation_config(heavy, realistic=True)
    assert not cfg.model_matching
    assert cfg.speed_kp > 2 * SimConfig().speed_kp
    assert cfg.speed_ki / cfg.speed_kp == pytest.approx(SimConfig().speed_ki / SimConfig().speed_kp)
    assert mechanics.reflected_inertia(heavy) / cfg.speed_kp == pytest.approx(reference_drive_lag())


def test_default_gains_on_a_heavy_robot_miss_the_command(robots):
    """Negative control: without the gain scaling the heavy robot's drives lag and k = 0.95 misses by > 5%."""
    heavy = robots[16]
    res = val.validate_accel(
        heavy, SimConfig(model_matching=True), n_planar=2, alpha=False, onset_iters=0, progress=False
    )
    assert res and all(r.failed and r.safe.max_err > val.ACCEL_TOL for r in res)
    tuned = val.validate_accel(heavy, n_planar=2, alpha=False, onset_iters=0, progress=False)
    assert all(r.passed for r in tuned)


def test_wheel_directions_probe_every_wheel(robots):
    """Toward, away from and lifting each wheel; the lifting one asks that wheel for no traction."""
    spec = robots[1]
    dirs = dict(val.wheel_directions(spec))
    mp = mechanics.linear_maps(spec)
    for i in range(spec.n_wheels):
        toward, away, lift = dirs[f"→w{i}"], dirs[f"←w{i}"], dirs[f"lift w{i}"]
        rel = spec.positions[i] - np.asarray(spec.cog)
        assert toward[0] * rel[1] - toward[1] * rel[0] == pytest.approx(0.0, abs=1e-12) and toward[:2] @ rel > 0
        assert away == pytest.approx(-toward)
        assert mp.force_xi[i] @ lift == pytest.approx(0.0, abs=1e-9)
        assert mp.load_xi[i] @ lift < 0  # it unloads wheel i


def test_a_start_the_robot_cannot_hold_is_outside_the_model(monkeypatch):
    """On ice, a spinning cruise needs more centripetal grip than there is: classified, with the reason, not failed."""
    kiwi = load_robot("kiwi")
    ice = dataclasses.replace(kiwi, ground=dataclasses.replace(kiwi.ground, mu_static=0.05, mu_kinetic=0.05))
    monkeypatch.setattr(probes, "cruise_twist", lambda spec: (0.5, 0.0, 2.0))
    v = val.validate_robot(ice, n_planar=2, alpha=False, onset_iters=0, checks=False)
    cruise = [r for r in v.results if r.case.start == "cruise"]
    assert cruise and all("cannot hold it against its own velocity terms" in r.outside for r in cruise)
    assert all(not r.failed and not r.passed for r in cruise)
    assert v.status == "outside" and "velocity terms" in v.outside[0]
    assert all(r.passed for r in v.results if r.case.start == "rest")


def test_generated_cli_reports_each_robot(monkeypatch, capsys):
    """``--generated N --seed S``: one verdict per robot and a summary; exit 0 when nothing fails."""
    small = val.validate_robot
    monkeypatch.setattr(verdict, "validate_robot", lambda spec, **kw: small(spec, **{**SMALL, "onset_iters": 0}))
    status = val.main(["--generated", "1", "--seed", "0", "--quick"])
    out = capsys.readouterr().out
    assert "rand-0-0" in out and "pass" in out
    assert "1 pass, 0 outside the model, 0 FAIL of 1 robots" in out
    assert status == 0


# ------------------------------------------------------------------ the presets at CI size
CI_CASES = [
    ("kiwi_tall", "rest", 0),  # +x: front wheel unloads (slip at the rear pair, tip close behind)
    ("kiwi_tall", "rest", 3),  # 135°
    ("kiwi_tall", "rest", 8),  # +α
    ("kiwi_tall", "cruise", 0),  # torque-bound: the torque–speed line at 1 m/s
    ("kiwi_tall", "cruise", 10),  # 90° + α from cruise: ω × v grows inside the step
    ("kiwi", "rest", 2),  # 90°
    ("kiwi", "cruise", 5),  # 225°
    ("omni4", "rest", 1),  # over-actuated: minimum-norm forces in the model, the drives' in the sim
    ("omni4", "cruise", 8),  # +α from cruise: the boundary collapses as ω v_x eats the grip
]


@pytest.mark.parametrize(("robot", "start", "index"), CI_CASES)
def test_sigma_bracket(robot, start, index):
    """0.95 × boundary: no slip, no tip, accel within 5%; 1.10 ×: the named constraint happens."""
    spec = load_robot(robot)
    sim = Simulator(spec, SimConfig(model_matching=True))
    dirs = directions(spec, n_planar=8)
    label, u = dirs[index]
    q0 = (0.0, 0.0, 0.0) if start == "rest" else (1.0, 0.0, 0.0)
    _, binding, _ = start_boundary(spec, sim.reset(twist=q0), u)
    safe = run_accel(sim, q0, u, K_SAFE)
    over = run_accel(sim, q0, u, K_OVER)
    assert safe.steps >= 3, label
    assert not safe.slid and not safe.tipped, label
    assert safe.max_err <= 0.05, (label, safe.max_err)
    assert over.happened(binding), (label, binding)


def test_validate_accel_onsets_are_near_one(tall):
    """The measured onset of the binding constraint lies inside the 0.95–1.10 bracket."""
    res = validate_accel(tall, n_planar=4, alpha=False, onset_iters=4, progress=False)
    assert len(res) == 8
    for r in res:
        assert r.passed, r.case.label
        assert K_SAFE < r.onset < K_OVER, (r.case.label, r.onset)
    assert {r.binding for r in res} >= {"slip", "torque"}


def test_bracket_can_fail(tall):
    """An optimistic model (grip doubled) is caught: commanding 0.95 of its σ slides the true robot."""
    optimistic = dataclasses.replace(tall, ground=dataclasses.replace(tall.ground, mu_static=1.2, mu_kinetic=1.0))
    sim = Simulator(tall, SimConfig(model_matching=True))
    _, u = directions(tall, n_planar=8)[2]
    assert not run_accel(sim, (0.0, 0.0, 0.0), u, K_SAFE).slid
    out = run_accel(sim, (0.0, 0.0, 0.0), u, K_SAFE, model=optimistic)
    assert out.slid


def test_tipover_bound_direction_tips(tall):
    """On a higher-CoG variant, tipover binds toward wheel 0: 0.95 holds, 1.10 tips."""
    variant = val.tipover_variant(tall)
    assert variant is not None and variant.cog_height > tall.cog_height
    sim = Simulator(variant, SimConfig(model_matching=True))
    u = np.array([1.0, 0.0, 0.0])
    safe = run_accel(sim, (0.0, 0.0, 0.0), u, K_SAFE)
    assert not safe.tipped and not safe.slid and safe.max_err <= 0.05
    assert run_accel(sim, (0.0, 0.0, 0.0), u, K_OVER).tipped


def test_tracking_within_one_percent(tall):
    res = check_tracking(tall, twists=[(1.0, 0.0, 0.0), (0.4, 0.4, 1.2)])
    assert max(e for _, e in res) <= 0.01


def test_tracking_check_catches_a_drive_without_integrator(tall):
    """Negative control: a soft P-only drive against heavy roller drag misses the 1% band."""
    cfg = SimConfig(speed_kp=2.0, speed_ki=0.0, roller_damping=5.0)
    res = check_tracking(tall, cfg, twists=[(1.0, 0.0, 0.0), (0.4, 0.4, 1.2)])
    assert max(e for _, e in res) > 0.01


def test_halving_substep_moves_final_pose_less_than_1cm(kiwi):
    assert check_substep(kiwi) < 0.01


def test_noshield_full_speed_step_slips_and_odometry_drifts(tall):
    slid, drift = check_noshield(tall)
    assert slid
    assert drift > 0.02


def test_validate_cli_quick_runs_and_reports(tmp_path, capsys, monkeypatch):
    """The script's table and plot; exit status 0 when every check passes."""
    monkeypatch.setattr(probes, "directions", lambda spec, n, alpha: directions(spec, 3, alpha=False))
    status = main(["--robot", "kiwi", "--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "onset" in out and "kiwi" in out
    assert (tmp_path / "validate_kiwi.png").stat().st_size > 1000
    assert status == 0
