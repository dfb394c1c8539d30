"""``kiwi limits``: the table against closed forms, boundaries on the reserve surfaces, figures, CLI."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
import yaml

from kiwi_model.config import config_dir
from kiwi_tools.cli import main
from kiwi_tools.limits import (
    FIGURE_NAMES,
    accel_boundary,
    format_table,
    limits_table,
    velocity_boundary,
    velocity_slice,
    write_figures,
)
from shields import BINDING_NAMES, acceleration_reserve, acceleration_reserve_detail, velocity_reserve

SQRT3 = math.sqrt(3.0)


def _closed_forms(spec):
    """The kiwi-layout closed forms, c = 0, wheel 0 at +x."""
    g, mu, h = spec.gravity, spec.ground.mu_static, spec.cog_height
    L = float(np.hypot(*spec.positions[0]))
    r_omega = spec.wheel_radius * spec.motor.max_speed
    return {
        "slip_toward": mu * g / (SQRT3 - mu * h / L),
        "slip_away": mu * g / (SQRT3 + mu * h / L),
        "tip_toward": g * L / (2 * h),
        "tip_away": g * L / h,
        "speed_between": 2 * r_omega / SQRT3,
        "speed_drive": r_omega,
        "rotation": r_omega / L,
    }


@pytest.fixture(scope="module")
def tall_table(kiwi_tall):
    return limits_table(kiwi_tall)


def test_table_matches_closed_forms(kiwi_tall, tall_table):
    cf = _closed_forms(kiwi_tall)
    fr, tip, speed = tall_table["front_rear"], tall_table["tipover"], tall_table["top_speed"]
    assert fr["toward"]["slip"] == pytest.approx(cf["slip_toward"], rel=1e-12)
    assert fr["away"]["slip"] == pytest.approx(cf["slip_away"], rel=1e-12)
    # On kiwi_tall slip binds first both ways (torque does not), so σ is the slip limit.
    assert fr["toward"]["value"] == pytest.approx(cf["slip_toward"], rel=1e-12)
    assert fr["away"]["value"] == pytest.approx(cf["slip_away"], rel=1e-12)
    assert fr["toward"]["binding"] == fr["away"]["binding"] == "slip"
    assert fr["ratio"] == pytest.approx(cf["slip_toward"] / cf["slip_away"], rel=1e-12)
    assert 1.9 < fr["ratio"] < 2.1  # the paper's front/rear-driven "twofold"
    assert tip["toward"] == pytest.approx(cf["tip_toward"], rel=1e-12)
    assert tip["away"] == pytest.approx(cf["tip_away"], rel=1e-12)
    assert speed["between"]["value"] == pytest.approx(cf["speed_between"], rel=1e-12)
    assert speed["+y"]["value"] == pytest.approx(cf["speed_drive"], rel=1e-12)  # +y is along d0
    assert speed["-y"]["value"] == pytest.approx(cf["speed_drive"], rel=1e-12)
    assert speed["+x"]["value"] == pytest.approx(cf["speed_between"], rel=1e-12)  # toward a wheel: a vertex too
    assert speed["rotation"]["value"] == pytest.approx(cf["rotation"], rel=1e-12)
    assert "along d0" in speed["+y"]["label"] and "toward wheel 0" in speed["+x"]["label"]
    assert speed["+y"]["wheels"] == [0] and speed["rotation"]["wheels"] == [0, 1, 2]


def test_printed_table_matches_closed_forms(kiwi_tall, capsys):
    assert main(["limits", "--robot", "kiwi_tall", "--no-plots"]) == 0
    out = capsys.readouterr().out
    cf = _closed_forms(kiwi_tall)

    def number(block: str, label: str) -> float:
        text = out.split(block, 1)[1]
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(label))
        return float(re.findall(r"-?\d+\.\d+", line[line.index(label) + len(label) :])[0])

    assert number("Front-/rear", "toward wheel 0") == pytest.approx(cf["slip_toward"], abs=1e-4)
    assert number("Front-/rear", "away from wheel 0") == pytest.approx(cf["slip_away"], abs=1e-4)
    assert number("Tipover limits", "toward wheel 0") == pytest.approx(cf["tip_toward"], abs=1e-4)
    assert number("Tipover limits", "away from wheel 0") == pytest.approx(cf["tip_away"], abs=1e-4)
    assert number("Top speed", "between wheels 0, 1 (60°)") == pytest.approx(cf["speed_between"], abs=1e-4)
    assert number("Top speed", "+y (along d0)") == pytest.approx(cf["speed_drive"], abs=1e-4)
    assert number("Top speed", "pure rotation ω") == pytest.approx(cf["rotation"], abs=1e-4)
    for name in ("constant-safe", "constant-datasheet"):
        assert name in out
    assert "Figures:" not in out  # --no-plots


def test_equal_loads_remove_the_front_rear_asymmetry(kiwi_tall):
    flat = limits_table(dataclasses.replace(kiwi_tall, cog_height=0.0))["front_rear"]
    mu_g = kiwi_tall.ground.mu_static * kiwi_tall.gravity
    assert flat["toward"]["value"] == pytest.approx(mu_g / SQRT3, rel=1e-12)
    assert flat["ratio"] == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("robot", ["kiwi_tall", "omni4"])
def test_rows_agree_with_the_shield(robot, request):
    """Every acceleration row: σ is the shield's, the family columns bound it, the binding is the shield's."""
    spec = request.getfixturevalue(robot)
    twist = 0.5 * np.asarray(velocity_reserve(spec, np.array([1.0, 0.3, 2.0]))) * np.array([1.0, 0.3, 2.0])
    table = limits_table(spec, twist)
    for q, rows in ((np.zeros(3), table["accel_rest"]), (twist, table["accel_twist"])):
        for row in rows.values():
            xi = np.asarray(row["vector"])
            sigma, code, wheel, _ = acceleration_reserve_detail(spec, q, xi)
            assert row["value"] == float(sigma)
            assert row["value"] == pytest.approx(min(row["slip"], row["tipover"], row["torque"]), rel=1e-12)
            assert row["binding"] == BINDING_NAMES[int(code)]
            assert int(wheel) in row["wheels"]


def test_velocity_boundary_is_on_lambda_one(kiwi_tall, omni4):
    rng = np.random.default_rng(0)
    for spec in (kiwi_tall, omni4):
        u = rng.normal(size=(2000, 3))
        pts = velocity_boundary(spec, u)
        np.testing.assert_allclose(velocity_reserve(spec, pts), 1.0, atol=1e-9)
        for omega in (0.0, 1.0, -2.5, 4.0):
            ring = velocity_slice(spec, omega, np.linspace(0, 2 * np.pi, 361))
            q = np.column_stack([ring, np.full(len(ring), omega)])
            np.testing.assert_allclose(velocity_reserve(spec, q), 1.0, atol=1e-9)


@pytest.mark.parametrize("twist", [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.6, -0.2, 2.0), (0.0, 0.0, -4.0)])
def test_accel_boundary_is_on_sigma_one(kiwi_tall, twist):
    q = np.asarray(twist)
    u = np.random.default_rng(1).normal(size=(2000, 3))
    pts, code, wheel, infeasible = accel_boundary(kiwi_tall, q, u)
    assert not infeasible
    sigma = acceleration_reserve(kiwi_tall, np.broadcast_to(q, pts.shape), pts)
    np.testing.assert_allclose(sigma, 1.0, atol=1e-9)
    assert np.all(code > 0) and np.all(wheel >= 0)
    # The equal-load shape the figures overlay is on its own σ = 1 surface too.
    flat = dataclasses.replace(kiwi_tall, cog_height=0.0)
    pts = accel_boundary(flat, q, u)[0]
    np.testing.assert_allclose(acceleration_reserve(flat, np.broadcast_to(q, pts.shape), pts), 1.0, atol=1e-9)


def _assert_pngs(paths):
    import matplotlib.image

    assert [p.name for p in paths] == list(FIGURE_NAMES)
    for p in paths:
        assert p.is_file() and p.stat().st_size > 20_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = matplotlib.image.imread(p)
        assert min(img.shape[:2]) > 400 and float(img[..., :3].std()) > 0.02  # not blank


def test_write_figures_at_a_twist(kiwi_tall, tmp_path):
    paths = write_figures(kiwi_tall, tmp_path / "figs", twist=np.array([1.0, 0.0, 2.0]))
    _assert_pngs(paths)


def test_infeasible_twist_is_reported_not_crashed(kiwi_tall, tmp_path):
    # Reachable by the wheels (λ > 1), but holding this turn already needs more torque than wheel 2 has.
    q = np.array([0.1, -1.0, 3.3])
    assert velocity_reserve(kiwi_tall, q) > 1.0
    rows = limits_table(kiwi_tall, q)["accel_twist"]
    for row in rows.values():
        assert row["infeasible"] and row["value"] == 0.0 and row["binds"].startswith("state infeasible")
    _assert_pngs(write_figures(kiwi_tall, tmp_path, twist=q))


def test_cli_robot_yaml_path_writes_default_figures(tmp_path, monkeypatch, capsys):
    data = yaml.safe_load((config_dir() / "robots" / "kiwi_tall.yaml").read_text())
    data["cog_height"] = 0.12
    path = tmp_path / "my_robot.yaml"
    path.write_text(yaml.safe_dump(data))
    monkeypatch.chdir(tmp_path)
    assert main(["limits", "--robot", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("kiwi limits: my_robot")
    _assert_pngs([tmp_path / "out" / "limits" / "my_robot" / name for name in FIGURE_NAMES])


def test_cli_unknown_robot_is_one_line_listing_presets(capsys):
    assert main(["limits", "--robot", "nosuch"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("kiwi limits: error:")
    for preset in ("kiwi", "kiwi_tall", "omni4"):
        assert preset in err


def test_cli_twist_beyond_wheel_speed_is_refused(capsys):
    assert main(["limits", "--robot", "kiwi_tall", "--twist", "3", "0", "0", "--no-plots"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "λ = 0.577" in err


def test_format_table_lists_the_twist_block(kiwi_tall):
    text = format_table(limits_table(kiwi_tall, np.array([1.0, 0.0, 2.0])))
    assert "Acceleration limits at twist (vx, vy, ω) = (1 m/s, 0 m/s, 2 rad/s)" in text
