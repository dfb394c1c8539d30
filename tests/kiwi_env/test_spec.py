"""Robot spec loading: presets, the kiwi shortcut, and every invalid field refused by name."""

from __future__ import annotations

import math

import pytest
import yaml

from kiwi_model import ConfigError, RobotSpec, load_robot, robot_presets
from kiwi_model.spec import MAX_WHEELS

BASE = {
    "mass": 12.0,
    "yaw_inertia": 0.25,
    "cog_height": 0.1,
    "wheel_radius": 0.05,
    "wheel_inertia": 4e-3,
    "wheels": {"layout": "kiwi", "distance": 0.2, "first_angle_deg": 0.0},
    "motor": {"max_speed": 30.0, "no_load_speed": 36.0, "stall_torque": 6.0, "peak_torque": 3.0},
    "ground": {"mu_static": 0.7, "mu_kinetic": 0.55},
}


def write(tmp_path, data, name="robot.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def with_change(path: str, value):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    keys = path.split(".")
    node = data
    for k in keys[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


_DELETE = object()


def test_presets_listed():
    assert {"kiwi", "kiwi_tall", "omni4"} <= set(robot_presets())


def test_kiwi_layout_geometry(kiwi_tall):
    assert kiwi_tall.n_wheels == 3
    assert kiwi_tall.positions[0] == pytest.approx([0.25, 0.0])
    # d_i = (-sin θ_i, cos θ_i)
    for i, th in enumerate([0.0, 2 * math.pi / 3, 4 * math.pi / 3]):
        assert kiwi_tall.directions[i] == pytest.approx([-math.sin(th), math.cos(th)])
        assert kiwi_tall.jacobian[i, 2] == pytest.approx(0.25)


def test_omni4_is_over_actuated(omni4):
    assert omni4.n_wheels == 4
    assert omni4.positions[0] == pytest.approx([0.25 / math.sqrt(2)] * 2)


def test_load_from_path_and_passthrough(tmp_path, kiwi):
    p = write(tmp_path, BASE)
    spec = load_robot(p)
    assert spec == kiwi  # same numbers as the preset
    assert spec.name == "robot"
    assert load_robot(spec) is spec


def test_explicit_wheel_list(tmp_path):
    data = dict(BASE)
    data["wheels"] = [
        {"position": [0.2 * math.cos(a), 0.2 * math.sin(a)], "drive_angle_deg": math.degrees(a) + 90}
        for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)
    ]
    spec = load_robot(write(tmp_path, data))
    assert spec.jacobian == pytest.approx(load_robot("kiwi").jacobian)


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("mass", -1.0, "mass"),
        ("mass", 0.0, "mass"),
        ("mass", "heavy", "mass"),
        ("yaw_inertia", 0.0, "yaw_inertia"),
        ("cog_height", -0.1, "cog_height"),
        ("gravity", 0.0, "gravity"),
        ("wheel_radius", 0.0, "wheel_radius"),
        ("wheel_inertia", -1e-3, "wheel_inertia"),
        ("motor.max_speed", 40.0, "no_load_speed"),
        ("motor.max_speed", -1.0, "motor.max_speed"),
        ("motor.stall_torque", 0.0, "motor.stall_torque"),
        ("motor.peak_torque", -3.0, "motor.peak_torque"),
        ("ground.mu_kinetic", 0.8, "ground.mu_kinetic"),
        ("ground.mu_static", 0.0, "ground.mu_static"),
        ("ground.mu_kinetic", 0.0, "ground.mu_kinetic"),
        ("wheels.distance", -0.2, "wheels.distance"),
        ("wheels.layout", "mecanum", "wheels.layout"),
        ("wheels.spokes", 3, "wheels.spokes"),
        ("motor.turbo", True, "motor.turbo"),
        ("colour", "red", "colour"),
        ("mass", _DELETE, "mass"),
        ("motor.peak_torque", _DELETE, "motor.peak_torque"),
        ("cog", [0.5, 0.0], "cog"),
        ("cog", [0.0], "cog"),
        ("mass", float("nan"), "mass"),
        ("mass", True, "mass"),
    ],
)
def test_invalid_field_is_named(tmp_path, field, value, words):
    p = write(tmp_path, with_change(field, value))
    with pytest.raises(ConfigError) as err:
        load_robot(p)
    msg = str(err.value)
    assert str(p) in msg
    assert words in msg


def test_rank_deficient_wheels(tmp_path):
    data = dict(BASE)
    # Three wheels all driving along x: no lateral motion possible.
    data["wheels"] = [
        {"position": [0.2, 0.0], "drive_angle_deg": 0.0},
        {"position": [-0.1, 0.17], "drive_angle_deg": 0.0},
        {"position": [-0.1, -0.17], "drive_angle_deg": 0.0},
    ]
    with pytest.raises(ConfigError, match=r"wheels: wheel Jacobian has rank 2"):
        load_robot(write(tmp_path, data))


def test_too_few_wheels(tmp_path):
    data = dict(BASE)
    data["wheels"] = [
        {"position": [0.2, 0.0], "drive_angle_deg": 90.0},
        {"position": [-0.2, 0.0], "drive_angle_deg": 0.0},
    ]
    with pytest.raises(ConfigError, match="at least 3 wheels"):
        load_robot(write(tmp_path, data))


def test_collinear_wheels_refused(tmp_path):
    data = dict(BASE)
    data["wheels"] = [
        {"position": [0.2, 0.0], "drive_angle_deg": 90.0},
        {"position": [0.0, 0.0], "drive_angle_deg": 0.0},
        {"position": [-0.2, 0.0], "drive_angle_deg": 45.0},
    ]
    with pytest.raises(ConfigError, match="support polygon"):
        load_robot(write(tmp_path, data))


def test_bad_yaml_missing_file_unknown_preset(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("mass: [1, 2\n")
    with pytest.raises(ConfigError, match="YAML does not parse"):
        load_robot(bad)
    with pytest.raises(ConfigError, match="file not found"):
        load_robot(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match=r"choose one of: .*kiwi_tall"):
        load_robot("kiwi_tal")
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_robot(lst)


def test_a_kept_yaml_parse_sees_edits_and_keeps_its_own_copy(tmp_path):
    # load_yaml keeps what it parsed by the file's text: an edited file is read anew, an unchanged
    # one gives the same mapping, and a caller that changes its mapping does not change the next one's.
    from kiwi_model.config import load_yaml

    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(dict(BASE)))
    first = load_yaml(path)
    first["mass"] = -1.0
    first["wheels"]["distance"] = 9.0
    again = load_yaml(path)
    assert again == dict(BASE) and load_robot(path).mass == BASE["mass"]
    path.write_text(yaml.safe_dump({**BASE, "mass": 12.5}))
    assert load_yaml(path)["mass"] == 12.5 and load_robot(path).mass == 12.5
    path.write_text("- 1\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_yaml(path)


def test_spec_is_frozen(kiwi):
    with pytest.raises(AttributeError):
        kiwi.mass = 3.0  # type: ignore[misc]
    assert isinstance(kiwi, RobotSpec)


def test_numbers_read_the_yaml_1_2_way(tmp_path):
    """`012` is twelve (YAML 1.1: octal ten) and `5e-2` a number (YAML 1.1: text)."""
    data = with_change("mass", _DELETE)
    del data["wheel_radius"]
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data) + "mass: 012\nwheel_radius: 5e-2\n")
    spec = load_robot(path)
    assert spec.mass == 12.0 and spec.wheel_radius == 0.05


def _ring(n: int) -> list[dict]:
    """``n`` wheels evenly on a 0.2 m circle, driving tangentially."""
    return [
        {
            "position": [0.2 * math.cos(2 * math.pi * k / n), 0.2 * math.sin(2 * math.pi * k / n)],
            "drive_angle_deg": 360.0 * k / n + 90.0,
        }
        for k in range(n)
    ]


def test_wheel_count_ceiling(tmp_path):
    """Up to MAX_WHEELS wheels load; one more is refused by name (a step's cost grows with the count)."""
    data = dict(BASE)
    data["wheels"] = _ring(MAX_WHEELS)
    assert load_robot(write(tmp_path, data)).n_wheels == MAX_WHEELS == 12
    data["wheels"] = _ring(MAX_WHEELS + 1)
    with pytest.raises(ConfigError, match=r"robot\.yaml: wheels: at most 12 wheels, got 13$"):
        load_robot(write(tmp_path, data))


def test_an_alias_that_expands_to_little_loads_like_the_value_written_out(tmp_path):
    """Aliases are bounded, not refused: yaml.safe_dump writes one for every object it meets twice."""
    data = with_change("cog_height", _DELETE)
    del data["wheels"]
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data) + "wheels: {layout: kiwi, distance: &d 0.2}\ncog_height: *d\n")
    spec = load_robot(path)
    assert spec.cog_height == 0.2 and spec == load_robot(write(tmp_path, with_change("cog_height", 0.2), "plain.yaml"))
