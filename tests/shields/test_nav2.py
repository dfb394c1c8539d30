"""Nav2's velocity_smoother limits: the file format, its errors, the one-sided box and deadband, ``nav2:PATH``."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_model.config import ConfigError, FieldError, parse_yaml
from shields import (
    ConstantLimitShield,
    LimitBox,
    StopGuard,
    datasheet_box,
    is_shield_name,
    make_pipeline,
    make_shield,
    nav2_block,
    read_nav2,
    safe_box,
    shield_label,
    shield_name_problem,
)
from shields.nav2 import parse_nav2

DT = 0.02

# A Nav2 params file as a robot's bringup ships it: other nodes beside the smoother.
PARAMS = """\
controller_server:
  ros__parameters:
    controller_frequency: 20.0
velocity_smoother:
  ros__parameters:
    smoothing_frequency: 20.0
    scale_velocities: False
    feedback: "OPEN_LOOP"
    max_velocity: [0.5, 0.4, 2.5]
    min_velocity: [-0.2, -0.4, -2.5]
    max_accel: [2.5, 2.0, 3.2]
    max_decel: [-3.0, -2.0, -4.0]
    odom_topic: "odom"
    odom_duration: 0.1
    deadband_velocity: [0.0, 0.0, 0.0]
    velocity_timeout: 1.0
"""

LIMITS = """\
max_velocity: [0.5, 0.4, 2.5]
min_velocity: [-0.2, -0.4, -2.5]
max_accel: [2.5, 2.0, 3.2]
max_decel: [-3.0, -2.0, -4.0]
"""


def _write(tmp_path, text, name="smoother.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_params_file_reads_as_nav2_writes_it(tmp_path):
    limits = read_nav2(_write(tmp_path, PARAMS))
    box = limits.box
    assert box.max_velocity == (0.5, 0.4, 2.5)
    assert box.min_velocity == (-0.2, -0.4, -2.5)
    assert box.max_accel == (2.5, 2.0, 3.2)
    assert box.max_decel == (3.0, 2.0, 4.0)  # kept as magnitudes
    assert box.deadband_velocity == (0.0, 0.0, 0.0)
    assert limits.scale_velocities is False
    assert not box.symmetric


def test_the_node_and_the_bare_block_read_the_same(tmp_path):
    full = read_nav2(_write(tmp_path, PARAMS))
    bare = parse_nav2(parse_yaml(LIMITS, "bare"), "bare")
    node = parse_nav2(parse_yaml("ros__parameters:\n" + "".join(f"  {ln}\n" for ln in LIMITS.splitlines()), "n"), "n")
    assert full == bare == node


BAD = [
    ("max_decel: [3.0, 2.0, 4.0]", "max_decel", "negative"),
    ("max_decel: [-3.0, 0.0, -4.0]", "max_decel", "must be < 0"),
    ("min_velocity: [0.2, -0.4, -2.5]", "min_velocity", "<= 0"),
    ("max_velocity: [-0.5, 0.4, 2.5]", "max_velocity", ">= 0"),
    ("max_accel: [-2.5, 2.0, 3.2]", "max_accel", "> 0"),
    ("max_velocity: [0.5, 0.4]", "max_velocity", "needs 3 values"),
    ("max_accel: [1, 1, 1, 1, 1, 1]", "max_accel", "needs 3 values"),
    ("max_velocity: 0.5", "max_velocity", "expected a list of 3 numbers"),
    ("max_velocity: [0.5, fast, 2.5]", "max_velocity", "expected a list of 3 numbers"),
    ("deadband_velocity: [0.1, 0.1]", "deadband_velocity", "needs 3 values"),
    ("deadband_velocity: [-0.1, 0.0, 0.0]", "deadband_velocity", ">= 0"),
    ("max_jerk: [1.0, 1.0, 1.0]", "max_jerk", "not a velocity_smoother parameter"),
    ("feedback: ODOMETRY", "feedback", "OPEN_LOOP or CLOSED_LOOP"),
    ("scale_velocities: 1", "scale_velocities", "true or false"),
]


@pytest.mark.parametrize(("line", "key", "words"), BAD, ids=[f"{k}-{i}" for i, (_, k, _) in enumerate(BAD)])
def test_bad_values_name_the_key(tmp_path, line, key, words):
    name = line.split(":")[0]
    body = [ln for ln in LIMITS.splitlines() if not ln.startswith(f"{name}:")] + [line]
    text = "velocity_smoother:\n  ros__parameters:\n" + "".join(f"    {ln}\n" for ln in body)
    with pytest.raises(ConfigError) as err:
        read_nav2(_write(tmp_path, text))
    msg = str(err.value)
    assert f"velocity_smoother.ros__parameters.{key}: " in msg and words in msg and "\n" not in msg


def test_missing_limits_and_stray_keys_are_refused(tmp_path):
    no_min = "".join(ln + "\n" for ln in LIMITS.splitlines() if not ln.startswith("min_velocity"))
    with pytest.raises(ConfigError, match=r"min_velocity: missing"):
        parse_nav2(parse_yaml(no_min, "f"), "f")
    with pytest.raises(ConfigError, match=r"velocity_smoother.oops: unknown key beside ros__parameters"):
        parse_nav2({"velocity_smoother": {"ros__parameters": {}, "oops": 1}}, "f")
    with pytest.raises(ConfigError, match=r"velocity_smoother: expected a mapping with ros__parameters"):
        parse_nav2({"velocity_smoother": [1, 2]}, "f")
    with pytest.raises(ConfigError, match=r"f: expected a mapping"):
        parse_nav2([1, 2, 3], "f")
    with pytest.raises(ConfigError, match=r"nope.yaml: file not found"):
        read_nav2(tmp_path / "nope.yaml")


def test_limit_box_takes_either_sign_of_max_decel():
    nav2 = LimitBox((1.0, 1.0, 2.0), (1.0, 2.0, 4.0), (-3.0, -3.0, -6.0))
    plain = LimitBox((1.0, 1.0, 2.0), (1.0, 2.0, 4.0), (3.0, 3.0, 6.0))
    assert nav2 == plain and nav2.max_decel == (3.0, 3.0, 6.0)
    assert plain.min_velocity == (-1.0, -1.0, -2.0) and plain.symmetric
    with pytest.raises(FieldError, match="max_decel"):
        LimitBox((1.0, 1.0, 2.0), (1.0, 2.0, 4.0), (-3.0, 3.0, -6.0))  # mixed signs: which was meant?
    with pytest.raises(FieldError, match="min_velocity: every value must be <= 0"):
        LimitBox((1.0, 1.0, 2.0), (1.0, 2.0, 4.0), (3.0, 3.0, 6.0), min_velocity=(0.5, -1.0, -2.0))
    assert not LimitBox((1.0, 1.0, 2.0), (1.0, 2.0, 4.0), (3.0, 3.0, 6.0), deadband_velocity=(0.01, 0, 0)).symmetric


@pytest.mark.parametrize("robot", ["kiwi", "kiwi_tall", "omni4"])
def test_a_written_block_reads_back_into_the_same_box(robot, request):
    spec = request.getfixturevalue(robot)
    for box in (safe_box(spec), datasheet_box(spec)):
        text = nav2_block(box, f"{robot} box")
        assert text.startswith(f"# {robot} box\nvelocity_smoother:\n  ros__parameters:\n")
        assert parse_nav2(parse_yaml(text, "block"), "block").box == box


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(1e-6, 1e3), min_size=3, max_size=3),
    st.lists(st.floats(1e-6, 1e3), min_size=3, max_size=3),
    st.lists(st.floats(0.0, 1e3), min_size=3, max_size=3),
    st.booleans(),
)
def test_any_block_reads_back_float_for_float(high, low, dead, scale):
    box = LimitBox(tuple(high), tuple(high), tuple(low), tuple(-v for v in low), tuple(dead))  # type: ignore[arg-type]
    limits = parse_nav2(parse_yaml(nav2_block(box, "any", scale), "b"), "b")
    assert limits.box == box and limits.scale_velocities is scale


def _asym(**kw):
    box = dict(max_velocity=(1.0, 1.0, 2.0), max_accel=(1.0, 2.0, 4.0), max_decel=(-3.0, -3.0, -6.0))
    return LimitBox(**{**box, "min_velocity": (-0.3, -1.0, -2.0), **kw})


def test_one_sided_bounds_and_decel_as_nav2(kiwi):
    sh = ConstantLimitShield(kiwi, _asym())
    assert sh._choose_paths()[0] == sh._filter_numpy  # the kernels know mirrored boxes only
    q = np.array([-0.29, 0.0, 0.0])
    assert sh.filter(q, None, np.array([-5.0, 0.0, 0.0]), 0.1).twist == pytest.approx([-0.3, 0.0, 0.0])
    assert sh.filter(np.array([0.95, 0, 0]), None, np.array([5.0, 0, 0]), 0.1).twist == pytest.approx([1.0, 0, 0])
    # |v| shrinking and crossing zero both slow at max_decel (3 m/s² here), as Nav2's smoother does.
    res = sh.filter(np.array([0.5, 0.0, 0.0]), None, np.array([-5.0, 0.0, 0.0]), 0.1)
    assert res.twist == pytest.approx([0.2, 0.0, 0.0]) and res.report.binding_name == "box"
    res = sh.filter(np.array([0.1, 0.0, 0.0]), None, np.array([-5.0, 0.0, 0.0]), 0.1)
    assert res.twist == pytest.approx([-0.2, 0.0, 0.0])
    res = sh.filter(np.array([-0.2, 0.0, 0.0]), None, np.array([-5.0, 0.0, 0.0]), 0.1)
    assert res.twist == pytest.approx([-0.3, 0.0, 0.0])  # speeding up backwards: max_accel, then the bound


def test_one_sided_scaling_keeps_the_direction(kiwi):
    sh = ConstantLimitShield(kiwi, _asym(max_accel=(100.0, 100.0, 100.0)), scale_velocities=True)
    res = sh.filter(np.zeros(3), None, np.array([-0.6, 0.4, 0.0]), 0.1)
    assert res.twist == pytest.approx([-0.3, 0.2, 0.0])  # halved: x hits its backward bound
    locked = ConstantLimitShield(kiwi, _asym(min_velocity=(0.0, -1.0, -2.0)), scale_velocities=True)
    res = locked.filter(np.zeros(3), None, np.array([-0.6, 0.4, 0.0]), 0.1)
    assert np.all(res.twist == 0.0)  # no reversing: nothing of that direction fits
    assert np.all(np.isfinite(locked.filter(np.zeros(3), None, np.zeros(3), 0.1).twist))


def test_deadband_sends_small_velocities_as_zero(kiwi):
    sh = ConstantLimitShield(kiwi, _asym(deadband_velocity=(0.05, 0.05, 0.1)))
    res = sh.filter(np.zeros(3), None, np.array([0.04, 0.5, 0.05]), 0.1)
    assert res.twist == pytest.approx([0.0, 0.2, 0.0])
    assert res.report.binding_name == "box"
    res = sh.filter(np.array([0.1, 0, 0]), None, np.array([0.06, 0, 0]), 0.1)
    assert res.twist == pytest.approx([0.06, 0, 0])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=6, max_size=6), st.booleans())
def test_the_output_stays_inside_the_one_sided_box(values, scale):
    spec = _kiwi()
    box = _asym()
    sh = ConstantLimitShield(spec, box, scale_velocities=scale)
    q = np.clip(np.array(values[:3]), box.min_velocity, box.max_velocity)
    res = sh.filter(q, None, np.array(values[3:]), DT)
    if res.report.binding_name == "wheel_speed":  # the firmware's wheel clip comes last and may leave the box
        return
    assert np.all(res.twist >= np.array(box.min_velocity) - 1e-12)
    assert np.all(res.twist <= np.array(box.max_velocity) + 1e-12)
    step = np.abs(res.twist - q)
    assert np.all(step <= np.maximum(box.max_accel, box.max_decel) * DT + 1e-12)


@functools.cache
def _kiwi():
    from kiwi_model import load_robot

    return load_robot("kiwi")


def test_a_mirrored_file_runs_the_kernels_with_the_same_floats(tmp_path, kiwi_tall):
    p = _write(tmp_path, nav2_block(safe_box(kiwi_tall), "safe"))
    nav2, ref = make_shield(f"nav2:{p}", kiwi_tall), make_shield("constant-safe", kiwi_tall)
    assert nav2.name == "nav2:smoother" and nav2.box == ref.box
    rng = np.random.default_rng(7)
    q, qc = rng.uniform(-0.5, 0.5, (200, 3)), rng.uniform(-3, 3, (200, 3))
    a, b = nav2.filter(q, None, qc, DT), ref.filter(q, None, qc, DT)
    assert np.array_equal(a.twist, b.twist) and np.array_equal(a.wheel_setpoints, b.wheel_setpoints)
    assert type(nav2._choose_paths()[0]) is type(ref._choose_paths()[0])


def test_nav2_names_everywhere_shields_are_named(tmp_path):
    p = _write(tmp_path, PARAMS, "my_bot.yaml")
    assert is_shield_name(f"nav2:{p}") and is_shield_name(f"nav2:{p}+stop")
    assert (
        shield_label(f"nav2:{p}") == "nav2:my_bot" and shield_label(f"nav2:{p}+stop-const") == "nav2:my_bot+stop-const"
    )
    assert shield_label("reserve+stop") == "reserve+stop"
    assert isinstance(make_shield(f"nav2:{p}+stop", "kiwi"), StopGuard)
    assert isinstance(make_pipeline(f"nav2:{p}+stop-const", "kiwi"), StopGuard)
    assert "file not found" in str(shield_name_problem(f"nav2:{tmp_path}/nope.yaml"))
    assert "needs the path" in str(shield_name_problem("nav2:"))
    assert "nav2:PATH" in str(shield_name_problem("resrve"))
    with pytest.raises(ConfigError, match="scale_velocities: takes no parameters: set them in the file"):
        make_shield(f"nav2:{p}", "kiwi", scale_velocities=True)
    env = gym.make("KiwiDrive-v0", robot="kiwi", shield=f"nav2:{p}")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([-1.0, 0.0, 0.0], dtype=np.float32))
    assert info["shield_intervened"]  # full stick backwards: the smoother's accel and backward bound
    env.close()
