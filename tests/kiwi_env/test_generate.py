"""Random robot specs: seeded, valid by construction, and written back losslessly."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from kiwi_model import RobotSpec, load_robot, robot_presets
from kiwi_model.generate import WHEEL_COUNTS, random_robot, random_robots, spec_to_mapping
from kiwi_model.mechanics import linear_maps
from kiwi_model.spec import MAX_WHEELS

DRAWS = 50


@pytest.fixture(scope="module")
def robots() -> list[RobotSpec]:
    return random_robots(11, DRAWS)


def is_kiwi(spec: RobotSpec) -> bool:
    """Three wheels at one distance, 120° apart, driving tangentially."""
    if spec.n_wheels != 3:
        return False
    p = spec.positions
    angles = np.degrees(np.arctan2(p[:, 1], p[:, 0]))
    drives = np.array([w.drive_angle_deg for w in spec.wheels])
    gaps = np.diff(np.sort(angles))
    tangential = np.allclose(np.cos(np.radians(drives - angles - 90.0)), 1.0)
    return np.allclose(np.hypot(p[:, 0], p[:, 1]), np.hypot(*p[0])) and np.allclose(gaps, 120.0) and tangential


def test_same_seed_same_robots_and_names():
    a, b = random_robots(5, 6), random_robots(5, 6)
    assert a == b
    assert [r.name for r in a] == [f"rand-5-{k}" for k in range(6)] == [r.name for r in b]
    assert random_robots(6, 6) != a
    assert random_robots(5, 2) == a[:2]  # robot k does not depend on how many are drawn


def test_random_robot_depends_on_the_generator_only():
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    first = random_robot(np.random.default_rng(9), name="x")
    second = random_robot(np.random.default_rng(9), name="x")
    assert first == second and first.name == "x"
    assert np.array_equal(np.random.get_state()[1], before)  # the global numpy stream is never touched


def test_negative_seed_or_count_is_refused():
    with pytest.raises(ValueError, match="seed"):
        random_robots(-1, 2)
    with pytest.raises(ValueError, match="count"):
        random_robots(0, -2)


def test_every_wheel_count_and_both_three_wheel_layouts_appear(robots):
    assert {r.n_wheels for r in robots} == {3, 4, 5, 6}
    threes = [r for r in robots if r.n_wheels == 3]
    assert any(is_kiwi(r) for r in threes) and not all(is_kiwi(r) for r in threes)


def test_jacobian_has_rank_3(robots):
    for r in robots:
        assert np.linalg.matrix_rank(r.jacobian, tol=1e-6) == 3, r.name


def test_cog_strictly_inside_support_polygon(robots):
    # c is strictly inside the hull iff the support function of the points about c is positive in every direction.
    phi = np.linspace(0.0, 2 * math.pi, 3600, endpoint=False)
    u = np.column_stack([np.cos(phi), np.sin(phi)])
    for r in robots:
        rel = r.positions - np.asarray(r.cog)
        support = (rel @ u.T).max(axis=0)
        assert support.min() > 1e-3, r.name  # more than 1 mm inside


def test_static_loads_positive_and_tipping_needs_04_g(robots):
    for r in robots:
        mp = linear_maps(r)
        assert (mp.load_const > 0).all(), r.name
        # at rest, N_i = N0_i + load_a0_i · a hits zero first at |a| = N0_i / |load_a0_i|
        tip = np.min(mp.load_const / np.linalg.norm(mp.load_a0, axis=1))
        assert tip >= 0.4 * r.gravity * (1 - 1e-9), r.name


def test_fields_within_their_ranges(robots):
    ratios = []
    for r in robots:
        assert 5.0 <= r.mass <= 40.0 and 0.05 <= r.cog_height <= 0.35
        assert 0.03 <= r.wheel_radius <= 0.08 and 1e-3 <= r.wheel_inertia <= 8e-3
        assert 15.0 <= r.motor.max_speed <= 40.0
        assert r.motor.max_speed <= r.motor.no_load_speed <= 1.4 * r.motor.max_speed
        assert r.motor.stall_torque >= r.motor.peak_torque
        assert 0.3 <= r.ground.mu_static <= 1.0
        assert 0.6 * r.ground.mu_static <= r.ground.mu_kinetic <= r.ground.mu_static
        dist = np.hypot(r.positions[:, 0], r.positions[:, 1])
        assert ((dist >= 0.15 - 1e-12) & (dist <= 0.35 + 1e-12)).all()
        k = r.yaw_inertia / (r.mass * dist.mean() ** 2)
        assert 0.3 <= k <= 0.7
        ratios.append(r.motor.peak_torque / r.wheel_radius / (r.ground.mu_static * r.weight / r.n_wheels))
    assert 0.3 <= min(ratios) < 1.0 < max(ratios) <= 1.5  # some torque-bound, some slip-bound


def test_irregular_layouts_keep_40_degree_gaps(robots):
    for r in robots:
        angles = np.sort(np.degrees(np.arctan2(r.positions[:, 1], r.positions[:, 0])))
        gaps = np.diff(np.concatenate([angles, angles[:1] + 360.0]))
        assert gaps.min() >= 40.0 - 1e-9, r.name


@pytest.mark.parametrize("source", ["generated", *robot_presets()])
def test_spec_to_mapping_round_trips_through_yaml(source, robots):
    specs = robots if source == "generated" else [load_robot(source)]
    for spec in specs:
        data = spec_to_mapping(spec)
        assert isinstance(data["wheels"], list) and len(data["wheels"]) == spec.n_wheels
        back = RobotSpec.from_mapping(yaml.safe_load(yaml.safe_dump(data)), source="round trip")
        assert back == spec and back.name == spec.name


def test_wheel_counts_stay_under_the_spec_ceiling(robots, tmp_path):
    """The generator draws within what a spec accepts, and its YAML loads back through the project's reader."""
    assert 3 <= WHEEL_COUNTS[0] <= WHEEL_COUNTS[1] <= MAX_WHEELS
    for k, spec in enumerate(robots[:10]):
        path = tmp_path / f"{spec.name}.yaml"
        path.write_text(yaml.safe_dump(spec_to_mapping(spec)))
        assert load_robot(path) == spec, k
