"""The simulator: physics against the model, determinism, collisions, config.

The validation against the model's σ (the bracket, tracking, substep halving,
NoShield) drives the simulator through the tools layer and is tested in
``tests/kiwi_tools/test_validate.py``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kiwi_env.sim import BoxObstacle, CircleObstacle, SimConfig, Simulator, load_sim_config
from kiwi_model import mechanics
from kiwi_model.config import ConfigError
from kiwi_model.spec import load_robot


@pytest.fixture(scope="module")
def tall():
    return load_robot("kiwi_tall")


@pytest.fixture(scope="module")
def kiwi():
    return load_robot("kiwi")


def _fields(rep):
    return {f.name: getattr(rep, f.name) for f in dataclasses.fields(rep)}


# ------------------------------------------------------------------ physics against the model
def test_constant_acceleration_matches_model_forces_loads_torques(tall):
    """A steady forward ramp: F, N and τ equal mechanics' closed forms at the measured ξ."""
    sim = Simulator(tall, SimConfig(model_matching=True))
    rep = sim.reset()
    a = 2.0
    for k in range(15):
        rep = sim.step(mechanics.wheel_speeds(tall, np.array([(k + 1) * 0.02 * a, 0.0, 0.0])))
    xi = np.array([a, 0.0, 0.0])
    assert rep.accel == pytest.approx(xi, abs=0.03)
    assert rep.forces == pytest.approx(mechanics.wheel_forces(tall, rep.twist, xi), abs=0.3)
    assert rep.loads == pytest.approx(mechanics.wheel_loads(tall, rep.twist, xi), abs=0.3)
    assert rep.torques == pytest.approx(mechanics.wheel_torques(tall, rep.twist, xi), abs=0.02)
    # Forward acceleration unloads the front wheel (load transfer is really there).
    assert rep.loads[0] < tall.weight / 3 - 20
    assert not rep.sliding.any() and not rep.tipped


def test_reset_cruise_is_steady(kiwi):
    """reset(twist=q) spins the wheels to match; holding the setpoints keeps q."""
    sim = Simulator(kiwi, SimConfig(model_matching=True))
    q = np.array([0.6, -0.3, 0.8])
    rep = sim.reset(twist=q)
    assert rep.wheel_speeds == pytest.approx(mechanics.wheel_speeds(kiwi, q))
    assert rep.twist == pytest.approx(q, abs=1e-12)
    for _ in range(10):
        rep = sim.step(mechanics.wheel_speeds(kiwi, q))
    assert rep.twist == pytest.approx(q, abs=2e-3)
    assert not rep.sliding.any()


def test_cog_offset_reports_pose_at_origin():
    """With the CoG off-centre a pure spin about O (twist (0, 0, ω)) keeps O still."""
    spec = dataclasses.replace(load_robot("kiwi"), cog=(0.04, 0.02))
    sim = Simulator(spec, SimConfig(model_matching=True))
    q = np.array([0.0, 0.0, 2.0])
    sim.reset(twist=q)
    for _ in range(50):
        rep = sim.step(mechanics.wheel_speeds(spec, q))
    assert np.hypot(*rep.pose[:2]) < 2e-3
    assert rep.pose[2] == pytest.approx(2.0 * 1.0, abs=0.02)
    assert rep.odom_pose == pytest.approx(rep.pose, abs=3e-3)


def test_inlined_torque_envelope_matches_mechanics(tall):
    """The substep loop's envelope is mechanics.torque_bounds: a saturated motor sits on it."""
    sim = Simulator(tall, SimConfig(model_matching=True))
    rep = sim.reset(twist=(1.0, 0.0, 0.0))
    target = mechanics.wheel_speeds(tall, np.array([1.3, 0.0, 0.0]))  # a big step: motors saturate
    w_before = rep.wheel_speeds
    rep = sim.step(target)
    assert rep.saturated.any()
    # The last substep's envelope is taken at its start speed: close to the end-of-step speed.
    lo, hi = mechanics.torque_bounds(tall, rep.wheel_speeds)
    assert np.all(rep.torques <= hi + 0.05) and np.all(rep.torques >= lo - 0.05)
    sat = rep.saturated
    assert rep.torques[sat] == pytest.approx(np.where(rep.torques > 0, hi, lo)[sat], abs=0.05)
    assert not np.allclose(rep.wheel_speeds, w_before)


def test_weak_motor_fault_limits_torque(kiwi):
    sim = Simulator(kiwi, SimConfig(model_matching=True))
    sim.reset()
    sim.set_motor_scale(1, 0.25)
    target = mechanics.wheel_speeds(kiwi, np.array([0.0, 0.0, 1.0]))
    for _ in range(3):
        rep = sim.step(target)
    assert abs(rep.torques[1]) <= 0.25 * kiwi.motor.peak_torque + 1e-9
    assert rep.saturated[1]
    sim.reset()  # robot faults are cleared by a reset
    rep = sim.step(target)
    assert abs(rep.torques[1]) > 0.25 * kiwi.motor.peak_torque


def test_low_grip_patch_makes_wheels_slide(kiwi):
    target = mechanics.wheel_speeds(kiwi, np.array([0.06, 0.0, 0.0]))  # 3 m/s² in one step
    sim = Simulator(kiwi, SimConfig(model_matching=True))
    sim.reset()
    assert not sim.step(target).sliding.any()
    sim.set_grip_patches([(0.0, 0.0, 1.0, 0.1)])
    sim.reset()
    assert sim.step(target).sliding.any()


def test_payload_fault_changes_loads(kiwi):
    sim = Simulator(kiwi, SimConfig(model_matching=True))
    sim.reset()
    sim.set_payload(mass=2 * kiwi.mass, cog_height=0.3)
    assert sim.spec.mass == 2 * kiwi.mass
    rep = sim.step(np.zeros(3))
    assert rep.loads.sum() == pytest.approx(2 * kiwi.weight, rel=1e-6)
    with pytest.raises(ConfigError, match="mass"):
        sim.set_payload(mass=-1.0)


# ------------------------------------------------------------------ determinism and reset
def _drive(sim, steps=60):
    spec = sim.spec
    reps = [sim.reset(pose=(0.3, -0.2, 0.4), twist=(0.2, 0.0, 0.0))]
    for k in range(steps):
        q = np.array([1.4 * math.sin(0.05 * k), 0.9 * math.cos(0.07 * k), 2.5 * math.sin(0.11 * k)])
        reps.append(sim.step(mechanics.wheel_speeds(spec, q)))  # aggressive: slips and saturates
    return reps


def _same(a, b):
    for (name, x), y in zip(_fields(a).items(), _fields(b).values(), strict=True):
        if isinstance(x, np.ndarray):
            assert x.tobytes() == y.tobytes(), name
        else:
            assert x == y, name


def test_deterministic_bit_for_bit(tall):
    a = _drive(Simulator(tall))
    b = _drive(Simulator(tall))
    assert any(r.sliding.any() for r in a)  # the run exercises the sliding path too
    for ra, rb in zip(a, b, strict=True):
        _same(ra, rb)


def test_reset_rebuilds_cleanly(tall):
    """A second episode on the same simulator is bit-identical to the first (no stale state)."""
    sim = Simulator(tall, obstacles=[CircleObstacle(1.0, 1.0, 0.2)])
    sim.set_motor_scale(0, 0.5)
    a = _drive(sim)
    b = _drive(sim)
    for ra, rb in zip(a, b, strict=True):
        _same(ra, rb)
    assert b[0].time == 0.0 and b[-1].time == pytest.approx(60 * 0.02)
    assert sim.odom_pose == pytest.approx(b[-1].odom_pose)


def test_step_rejects_bad_setpoints(kiwi):
    sim = Simulator(kiwi)
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros(4))
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.array([0.0, np.nan, 0.0]))


# ------------------------------------------------------------------ collisions and sensing
def test_wall_collision_detected_and_never_passed(kiwi):
    cfg = SimConfig(arena_size=(3.0, 3.0))
    sim = Simulator(kiwi, cfg)
    sim.reset(pose=(0.5, 0.0, 0.0))
    target = mechanics.wheel_speeds(kiwi, np.array([1.5, 0.0, 0.0]))
    hits = []
    for _ in range(150):
        rep = sim.step(target)
        hits.append(rep.collided_with)
        assert rep.pose[0] + sim.chassis_radius < 1.5 + 0.01
    assert "wall" in hits
    first = hits.index("wall")
    assert all(h is None for h in hits[:first])
    assert rep.collided


def test_obstacle_collision_is_named(kiwi):
    sim = Simulator(kiwi, obstacles=[BoxObstacle(1.0, 0.0, 0.2, 1.0)])
    sim.reset()
    target = mechanics.wheel_speeds(kiwi, np.array([1.0, 0.0, 0.0]))
    seen = set()
    for _ in range(100):
        rep = sim.step(target)
        seen.add(rep.collided_with)
        assert rep.pose[0] + sim.chassis_radius < 0.9 + 0.01
    assert "obstacle" in seen and "wall" not in seen


def test_ray_cast_ranges(kiwi):
    sim = Simulator(kiwi, SimConfig(arena_size=(4.0, 6.0)), obstacles=[CircleObstacle(0.0, 1.0, 0.25)])
    sim.reset(pose=(0.0, 0.0, math.pi / 2))  # facing +y: the obstacle is straight ahead
    r = sim.ray_cast(np.array([0.0, math.pi, -math.pi / 2, math.pi / 2]), 5.0)
    assert r == pytest.approx([0.75, 3.0, 2.0, 2.0], abs=1e-6)
    assert sim.ray_cast(np.array([0.0]), 0.5) == pytest.approx([0.5])
    sim.set_obstacles([])
    assert sim.ray_cast(np.array([0.0]), 5.0) == pytest.approx([3.0])


# ------------------------------------------------------------------ config
@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"control_dt": 0.0}, "control_dt"),
        ({"sim_dt": 0.003}, "sim_dt"),  # 0.02 / 0.003 is not an integer
        ({"sim_dt": 0.04}, "sim_dt"),
        ({"arena_size": [6.0, -1.0]}, "arena_size"),
        ({"chassis_radius": -0.1}, "chassis_radius"),
        ({"roller_damping": -1.0}, "roller_damping"),
        ({"speed_kp": 0.0}, "speed_kp"),
        ({"speed_ki": -5.0}, "speed_ki"),
        ({"model_matching": "yes"}, "model_matching"),
        ({"substeps": 10}, "substeps"),  # derived, not a field
    ],
)
def test_bad_sim_config_names_the_field(changes, field):
    with pytest.raises(ConfigError) as exc:
        load_sim_config(changes, "sim.yaml")
    assert exc.value.field == field
    assert "sim.yaml" in str(exc.value)


def test_sim_config_substeps():
    assert SimConfig().substeps == 10
    assert load_sim_config({"control_dt": 0.05, "sim_dt": 0.001}).substeps == 50


@pytest.mark.parametrize("model_matching", [False, True])
def test_unrolled_three_wheel_kernel_matches_generic(tall, model_matching):
    """The n = 3 fast kernel is the generic substep loop written out (slip and saturation included)."""

    def run(unrolled):
        sim = Simulator(tall, SimConfig(model_matching=model_matching))
        sim._unrolled = unrolled
        return _drive(sim, steps=80)

    a, b = run(True), run(False)
    assert sum(r.sliding.any() for r in a) > 10
    for ra, rb in zip(a, b, strict=True):
        assert np.array_equal(ra.sliding, rb.sliding) and np.array_equal(ra.saturated, rb.saturated)
        for name in ("pose", "twist", "wheel_speeds", "loads", "forces", "torques", "odom_pose"):
            assert getattr(ra, name) == pytest.approx(getattr(rb, name), abs=1e-9), name


def test_bumper_stop_cuts_the_drives_after_a_contact():
    import numpy as np

    from kiwi_env.sim import SimConfig, Simulator
    from kiwi_model import load_robot
    from kiwi_model.mechanics import wheel_speeds

    spec = load_robot("kiwi_tall")
    for stop in (True, False):
        sim = Simulator(spec, SimConfig(bumper_stop=stop))
        sim.reset(pose=(2.4, 0.0, 0.0), twist=(1.0, 0.0, 0.0))
        push = wheel_speeds(spec, np.array([1.0, 0.0, 0.0]))
        rep = sim.step(push)
        for _ in range(30):
            if rep.collided:
                break
            rep = sim.step(push)
        assert rep.collided
        for _ in range(5):
            rep = sim.step(push)
        if stop:
            assert np.all(rep.torques == 0.0), "the drives must be cut after a bumper contact"
        else:
            assert np.any(np.abs(rep.torques) > 0.1), "without the bumper stop the drives keep pushing"
        sim.reset(pose=(0.0, 0.0, 0.0))
        rep = sim.step(push)
        assert np.any(np.abs(rep.torques) > 0.1), "reset re-arms the drives"
