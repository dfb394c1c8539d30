"""Bad input, everywhere a user can give it: each row of docs/reliability.md's table is a test here.

Every parameter id below is a row id in the table ("Bad input"), and
:func:`test_every_doc_row_is_a_test` checks the two lists are the same, so a
row cannot be documented without a test or tested without a row.
"""

from __future__ import annotations

import copy
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml

import kiwi_env  # noqa: F401  (registers the env ids)
from kiwi_model import ConfigError, load_robot
from kiwi_model.config import config_dir
from shields import SHIELD_NAMES, acceleration_reserve, make_shield, velocity_reserve

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "reliability.md"
BASE: dict[str, Any] = yaml.safe_load((config_dir() / "robots" / "kiwi_tall.yaml").read_text())
DELETE = object()
PRESETS = "choose one of: kiwi, kiwi_tall, omni4"


def _changed(path: str, value: Any) -> dict[str, Any]:
    """kiwi_tall's YAML mapping with one dotted key set (or deleted)."""
    data = copy.deepcopy(BASE)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node[key]
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return data


def _three_wheels(*wheels: tuple[tuple[float, float], float]) -> list[dict[str, Any]]:
    return [{"position": list(p), "drive_angle_deg": b} for p, b in wheels]


# ---------------------------------------------------------------- robot spec fields
# (row id, dotted key, new value, field named in the message, what the message says is allowed)
SPEC_ROWS = [
    pytest.param("mass", 0.0, "mass", "must be > 0 kg", id="spec-mass-zero"),
    pytest.param("mass", -20.0, "mass", "must be > 0 kg", id="spec-mass-negative"),
    pytest.param("mass", "heavy", "mass", "expected a number", id="spec-mass-string"),
    pytest.param("mass", "20", "mass", "expected a number", id="spec-mass-quoted-number"),
    pytest.param("mass", True, "mass", "expected a number", id="spec-mass-bool"),
    pytest.param("mass", [20.0], "mass", "expected a number", id="spec-mass-list"),
    pytest.param("mass", float("nan"), "mass", "expected a finite number", id="spec-mass-nan"),
    pytest.param("mass", float("inf"), "mass", "expected a finite number", id="spec-mass-inf"),
    pytest.param("mass", DELETE, "mass", "required key is missing", id="spec-mass-missing"),
    pytest.param("yaw_inertia", 0.0, "yaw_inertia", "must be > 0 kg m^2", id="spec-yaw_inertia-zero"),
    pytest.param("yaw_inertia", DELETE, "yaw_inertia", "required key is missing", id="spec-yaw_inertia-missing"),
    pytest.param("cog_height", -0.1, "cog_height", "must be >= 0 m", id="spec-cog_height-negative"),
    pytest.param("cog_height", "high", "cog_height", "expected a number", id="spec-cog_height-string"),
    pytest.param("gravity", 0.0, "gravity", "must be > 0 m/s^2", id="spec-gravity-zero"),
    pytest.param("gravity", -9.81, "gravity", "must be > 0 m/s^2", id="spec-gravity-negative"),
    pytest.param("wheel_radius", 0.0, "wheel_radius", "must be > 0 m", id="spec-wheel_radius-zero"),
    pytest.param("wheel_radius", DELETE, "wheel_radius", "required key is missing", id="spec-wheel_radius-missing"),
    pytest.param("wheel_inertia", -1e-3, "wheel_inertia", "must be >= 0 kg m^2", id="spec-wheel_inertia-negative"),
    pytest.param("cog", [0.3, 0.0], "cog", "strictly inside the wheels' support polygon", id="spec-cog-outside"),
    pytest.param("cog", [-0.125, 0.0], "cog", "strictly inside", id="spec-cog-on-edge"),
    pytest.param("cog", [0.0], "cog", "expected a list of 2 values", id="spec-cog-wrong-length"),
    pytest.param("cog", "centre", "cog", "expected a list", id="spec-cog-string"),
    pytest.param("name", 3, "name", "expected a string", id="spec-name-not-string"),
    pytest.param("colour", "red", "colour", "unknown key; valid keys are: ", id="spec-unknown-key"),
    pytest.param("motor.max_speed", -30.0, "motor.max_speed", "must be > 0 rad/s", id="spec-motor-max_speed-negative"),
    pytest.param(
        "motor.max_speed", 40.0, "motor.no_load_speed", "must be >= max_speed", id="spec-motor-no_load-below-max"
    ),
    pytest.param("motor.stall_torque", 0.0, "motor.stall_torque", "must be > 0 N m", id="spec-motor-stall_torque-zero"),
    pytest.param(
        "motor.peak_torque", -4.0, "motor.peak_torque", "must be > 0 N m", id="spec-motor-peak_torque-negative"
    ),
    pytest.param(
        "motor.peak_torque", DELETE, "motor.peak_torque", "required key is missing", id="spec-motor-key-missing"
    ),
    pytest.param(
        "motor.turbo", True, "motor.turbo", "unknown key; valid keys are: max_speed", id="spec-motor-unknown-key"
    ),
    pytest.param("motor", 5, "motor", "expected a mapping", id="spec-motor-not-mapping"),
    pytest.param("motor", DELETE, "motor", "required key is missing", id="spec-motor-missing"),
    pytest.param("ground.mu_static", 0.0, "ground.mu_static", "must be > 0", id="spec-ground-mu_static-zero"),
    pytest.param(
        "ground.mu_kinetic", 0.8, "ground.mu_kinetic", "0 < mu_kinetic <= mu_static", id="spec-ground-mu_kinetic-above"
    ),
    pytest.param("ground.mu_kinetic", 0.0, "ground.mu_kinetic", "0 < mu_kinetic", id="spec-ground-mu_kinetic-zero"),
    pytest.param("ground", DELETE, "ground", "required key is missing", id="spec-ground-missing"),
    pytest.param("wheels", DELETE, "wheels", "required key is missing", id="spec-wheels-missing"),
    pytest.param("wheels", 3, "wheels", "expected a list of wheels or {layout: kiwi", id="spec-wheels-not-list"),
    pytest.param(
        "wheels.layout", "mecanum", "wheels.layout", "the only layout is: kiwi", id="spec-wheels-layout-unknown"
    ),
    pytest.param("wheels.distance", -0.25, "wheels.distance", "must be > 0 m", id="spec-wheels-distance-negative"),
    pytest.param(
        "wheels.distance", "far", "wheels.distance", "expected a finite number", id="spec-wheels-distance-string"
    ),
    pytest.param(
        "wheels.distance", DELETE, "wheels.distance", "required key is missing", id="spec-wheels-distance-missing"
    ),
    pytest.param("wheels.spokes", 3, "wheels.spokes", "unknown key; valid keys are: ", id="spec-wheels-unknown-key"),
    pytest.param(
        "wheels",
        _three_wheels(((0.25, 0.0), 90.0), ((-0.12, 0.22), 210.0)),
        "wheels",
        "need at least 3 wheels",
        id="spec-wheels-too-few",
    ),
    pytest.param(
        "wheels",
        _three_wheels(((0.25, 0.0), 0.0), ((-0.12, 0.22), 0.0), ((-0.12, -0.22), 0.0)),
        "wheels",
        "wheel Jacobian has rank 2, needs 3",
        id="spec-wheels-rank-deficient",
    ),
    pytest.param(
        "wheels",
        _three_wheels(((0.25, 0.0), 90.0), ((0.0, 0.0), 0.0), ((-0.25, 0.0), 45.0)),
        "cog",
        "support polygon",
        id="spec-wheels-collinear-unstable",
    ),
    pytest.param(
        "wheels",
        [{"position": [float("nan"), 0.0], "drive_angle_deg": 90.0}] * 3,
        "wheels[0].position[0]",
        "expected a finite number",
        id="spec-wheel-position-nan",
    ),
    pytest.param(
        "wheels",
        [{"position": [0.25, 0.0, 0.0], "drive_angle_deg": 90.0}] * 3,
        "wheels[0].position",
        "expected a list of 2 values",
        id="spec-wheel-position-wrong-length",
    ),
    pytest.param(
        "wheels",
        [{"position": [0.25, 0.0]}] * 3,
        "wheels[0].drive_angle_deg",
        "required key is missing",
        id="spec-wheel-drive_angle-missing",
    ),
    pytest.param(
        "wheels",
        [{"position": [0.25, 0.0], "drive_angle_deg": 90.0, "radius": 0.05}] * 3,
        "wheels[0].radius",
        "unknown key; valid keys are: drive_angle_deg, position",
        id="spec-wheel-unknown-key",
    ),
    pytest.param("wheels", [1, 2, 3], "wheels[0]", "expected a mapping", id="spec-wheel-not-mapping"),
    pytest.param(
        "wheels",
        [
            {
                "position": [0.25 * math.cos(2 * math.pi * k / 13), 0.25 * math.sin(2 * math.pi * k / 13)],
                "drive_angle_deg": 360.0 * k / 13 + 90.0,
            }
            for k in range(13)
        ],
        "wheels",
        "at most 12 wheels, got 13",
        id="spec-wheels-too-many",
    ),
]


@pytest.mark.parametrize(("key", "value", "field", "allowed"), SPEC_ROWS)
def test_robot_spec_field(tmp_path: Path, key: str, value: Any, field: str, allowed: str) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(_changed(key, value)))
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: {field}: "), msg
    assert allowed in msg
    assert "\n" not in msg


# ---------------------------------------------------------------- robot files and names
FILE_ROWS = [
    pytest.param("mass: [20, 2\n", "YAML does not parse: expected ',' or ']'", id="file-yaml-does-not-parse"),
    pytest.param("mass:\t20\n", "YAML does not parse: found character '\\t'", id="file-yaml-tab"),
    pytest.param("- 1\n- 2\n", "expected a mapping at top level, got list", id="file-top-level-list"),
    pytest.param("", "wheels: required key is missing", id="file-empty"),
    pytest.param("mass: 20.0\nmass: 2.0\n", "key 'mass' is given twice at line 2", id="file-duplicate-key"),
    pytest.param(b"\xff\xfe\x00binary", "cannot read the file as UTF-8 text", id="file-not-text"),
]


@pytest.mark.parametrize(("content", "words"), FILE_ROWS)
def test_robot_file(tmp_path: Path, content: str | bytes, words: str) -> None:
    path = tmp_path / "robot.yaml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert str(err.value).startswith(f"{path}: ")
    assert words in str(err.value)
    assert "\n" not in str(err.value)


NAME_ROWS = [
    pytest.param("nosuch", f"nosuch: unknown robots preset; {PRESETS}", id="robot-unknown-preset"),
    pytest.param("missing.yaml", "missing.yaml: file not found", id="robot-path-does-not-exist"),
    pytest.param(3, "expected a preset name, a path or a RobotSpec, got 3", id="robot-wrong-type"),
]


@pytest.mark.parametrize(("robot", "words"), NAME_ROWS)
def test_robot_name(robot: Any, words: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(words)):
        load_robot(robot)


# ---------------------------------------------------------------- env options (gym.make)
ENV_ROWS = [
    pytest.param({"robot": "kiwi_tal"}, f"unknown robots preset; {PRESETS}", id="env-robot-unknown"),
    pytest.param({"robot": "nope.yaml"}, "nope.yaml: file not found", id="env-robot-file-missing"),
    pytest.param(
        {"shield": "resrve"},
        f"unknown shield 'resrve'; choose one of: {', '.join(SHIELD_NAMES)}",
        id="env-shield-unknown",
    ),
    pytest.param({"shield": 3}, "shield: expected a shield name or an object with .filter", id="env-shield-wrong-type"),
    pytest.param(
        {"shield_params": {"k_muu": 0.9}},
        "k_muu: unknown parameter; valid: margins, k_mu, k_n, k_tau, roller_damping, load_floor, end_hold, recovery, "
        "saturation",
        id="env-shield-param-unknown",
    ),
    pytest.param({"shield_params": {"k_mu": 1.5}}, "k_mu: must be in (0, 1]", id="env-shield-margin-out-of-range"),
    pytest.param(
        {"shield_params": {"feedback": "closed"}},
        "feedback: unknown feedback mode 'closed'; choose one of: estimator, open_loop, closed_loop",
        id="env-shield-feedback-unknown",
    ),
    pytest.param(
        {"shield_params": {"command_delay": -1}}, "command_delay: must be 0..50 periods", id="env-shield-delay-negative"
    ),
    pytest.param(
        {"shield_params": {"command_delay": 1.5}},
        "command_delay: expected an integer",
        id="env-shield-delay-fraction",
    ),
    pytest.param(
        {"shield_params": {"encoder_noise": float("nan")}},
        "encoder_noise: expected a finite number, got nan",
        id="env-shield-noise-nan",
    ),
    pytest.param(
        {"shield": "none", "shield_params": {"k_mu": 0.9}}, "takes no parameters", id="env-shield-none-params"
    ),
    pytest.param({"speed_kp": 0.0}, "gym.make: speed_kp: must be > 0 N m s/rad", id="env-speed_kp-zero"),
    pytest.param(
        {"chassis_radius": -0.1}, "gym.make: chassis_radius: must be >= 0 m", id="env-chassis_radius-negative"
    ),
    pytest.param({"bumper_stop": "no"}, "gym.make: bumper_stop: expected", id="env-bumper_stop-string"),
    pytest.param({"control_dt": 0.0}, "gym.make: control_dt: must be > 0 s", id="env-control_dt-zero"),
    pytest.param({"control_dt": -0.02}, "gym.make: control_dt: must be > 0 s", id="env-control_dt-negative"),
    pytest.param({"control_dt": "fast"}, "gym.make: control_dt: expected a number", id="env-control_dt-string"),
    pytest.param({"sim_dt": 0.0}, "gym.make: sim_dt: must be > 0 s", id="env-sim_dt-zero"),
    pytest.param({"sim_dt": -0.002}, "gym.make: sim_dt: must be > 0 s", id="env-sim_dt-negative"),
    pytest.param({"sim_dt": float("nan")}, "gym.make: sim_dt: expected a finite number", id="env-sim_dt-nan"),
    pytest.param({"sim_dt": 0.003}, "sim_dt: must divide control_dt (0.02 s)", id="env-substep-not-dividing"),
    pytest.param({"sim_dt": 0.04}, "sim_dt: must divide control_dt (0.02 s)", id="env-substep-longer-than-period"),
    pytest.param({"goal_tolerance": 0.0}, "gym.make: goal_tolerance: must be > 0 m", id="env-goal_tolerance-zero"),
    pytest.param(
        {"goal_tolerance": -0.05}, "gym.make: goal_tolerance: must be > 0 m", id="env-goal_tolerance-negative"
    ),
    pytest.param({"stop_speed": 0.0}, "gym.make: stop_speed: must be > 0 m/s", id="env-stop_speed-zero"),
    pytest.param({"time_limit": 0}, "gym.make: time_limit: must be > 0 s", id="env-time_limit-zero"),
    pytest.param({"goal_distance": [3.0, 1.0]}, "goal_distance: need 0 < min <= max", id="env-goal_distance-reversed"),
    pytest.param({"goal_distance": [0.0, 1.0]}, "goal_distance: need 0 < min <= max", id="env-goal_distance-zero"),
    pytest.param(
        {"arena_size": [0.5, 6.0]},
        "gym.make: arena_size: each side must be > 2 × (chassis radius + 0.2 m) = 0.96 m",
        id="env-arena_size-too-small",
    ),
    pytest.param({"arena_size": [6.0]}, "arena_size: expected a list of 2 values", id="env-arena_size-wrong-length"),
    pytest.param({"roller_damping": -0.5}, "roller_damping: must be >= 0 N s/m", id="env-roller_damping-negative"),
    pytest.param({"obstacles": [5, 2]}, "obstacles: need 0 <= min <= max", id="env-obstacles-reversed"),
    pytest.param({"n_rays": 0}, "n_rays: must be >= 1", id="env-n_rays-zero"),
    pytest.param({"ray_range": 0.0}, "ray_range: must be > 0 m", id="env-ray_range-zero"),
    pytest.param({"observe_reserves": "yes"}, "observe_reserves: expected true or false", id="env-flag-not-bool"),
    pytest.param({"warp_speed": 9}, "gym.make: warp_speed: unknown key; valid keys are: ", id="env-unknown-option"),
    pytest.param(
        {"sheild": "none"},
        "gym.make: sheild: unknown key; valid keys are: arena_size, bumper_stop, chassis_radius, config, control_dt",
        id="env-typo-lists-gym-make-arguments",
    ),
    pytest.param(
        {"reward": {"sucess": 1.0}}, "reward.sucess: unknown key; valid keys are: ", id="env-reward-unknown-key"
    ),
    pytest.param({"reward": 3}, "gym.make: reward: expected a mapping, got 3", id="env-reward-not-mapping"),
    pytest.param({"faults": {"grip": 1}}, "faults.grip: unknown key; valid keys are: ", id="env-faults-unknown-key"),
    pytest.param({"faults": 3}, "gym.make: faults: expected a mapping, got 3", id="env-faults-not-mapping"),
    pytest.param(
        {"faults": {"grip_patches": [[0.0, 0.0, 1.0]]}},
        "grip_patches[0]: expected a list of 4 values",
        id="env-faults-patch-short",
    ),
    pytest.param(
        {"faults": {"grip_patches": [[0.0, 0.0, 1.0, 1.5]]}},
        "0 <= mu_scale <= 1",
        id="env-faults-patch-mu-out-of-range",
    ),
    pytest.param(
        {"faults": {"weak_wheel": 3}},
        "faults.weak_wheel: must be a wheel index 0..2",
        id="env-faults-weak_wheel-beyond",
    ),
    pytest.param(
        {"faults": {"command_delay": -1}}, "faults.command_delay: must be 0..50 steps", id="env-faults-delay-negative"
    ),
    pytest.param(
        {"faults": {"encoder_noise": -0.1}}, "faults.encoder_noise: must be >= 0 rad/s", id="env-faults-noise-negative"
    ),
    pytest.param(
        {"render_mode": "ascii"},
        "render_mode: got 'ascii'; choose one of: human, rgb_array",
        id="env-render_mode-unknown",
    ),
    pytest.param({"config": "nope.yaml"}, "nope.yaml: file not found", id="env-config-file-missing"),
    pytest.param({"config": "nosuch"}, "nosuch: unknown envs preset", id="env-config-preset-unknown"),
]


@pytest.mark.parametrize(("kwargs", "words"), ENV_ROWS)
@pytest.mark.parametrize("env_id", ["KiwiDrive-v0", "KiwiDriveObstacles-v0"])
def test_env_option(env_id: str, kwargs: dict[str, Any], words: str) -> None:
    with pytest.raises(ConfigError) as err:
        gym.make(env_id, **kwargs)
    assert words in str(err.value)
    assert "\n" not in str(err.value)


def test_env_config_file_names_file_and_field(tmp_path: Path) -> None:
    """A config file given to gym.make is named in the error, with the field (part of env-config-* rows)."""
    path = tmp_path / "env.yaml"
    path.write_text("control_dt: 0.02\nsim_dt: 0.003\n")
    with pytest.raises(ConfigError, match=re.escape(f"{path}: sim_dt: must divide control_dt")):
        gym.make("KiwiDrive-v0", config=str(path))


# ---------------------------------------------------------------- reset options
RESET_ROWS = [
    pytest.param({"goal": (math.nan, 0.0)}, "reset option 'goal' must be 2 finite numbers", id="reset-goal-nan"),
    pytest.param({"goal": (1.0,)}, "reset option 'goal' must be 2 finite numbers", id="reset-goal-wrong-length"),
    pytest.param({"goal": (10.0, 0.0)}, "reset option 'goal' must lie inside the arena", id="reset-goal-outside-arena"),
    pytest.param(
        {"start": (0.0, math.inf, 0.0)}, "reset option 'start' must be 3 finite numbers", id="reset-start-inf"
    ),
    pytest.param(
        {"start": (-2.9, 0.0, 0.0)}, "reset option 'start' must lie inside the arena", id="reset-start-outside-arena"
    ),
]


@pytest.mark.parametrize(("options", "words"), RESET_ROWS)
def test_reset_option(options: dict[str, Any], words: str) -> None:
    env = gym.make("KiwiDrive-v0")
    with pytest.raises(ValueError, match=re.escape(words)):
        env.reset(seed=0, options=options)
    obs, _ = env.reset(seed=0)  # the env is still usable
    assert np.isfinite(obs).all()


# ---------------------------------------------------------------- actions
ACTION_ERROR_ROWS = [
    pytest.param([np.nan, 0.0, 0.0], "action must be finite", id="action-nan"),
    pytest.param([0.0, np.inf, 0.0], "action must be finite", id="action-plus-inf"),
    pytest.param([0.0, 0.0, -np.inf], "action must be finite", id="action-minus-inf"),
    pytest.param(np.zeros(2), "action must have shape (3,), got (2,)", id="action-too-short"),
    pytest.param(np.zeros(4), "action must have shape (3,), got (4,)", id="action-too-long"),
    pytest.param(np.zeros((1, 3)), "action must have shape (3,), got (1, 3)", id="action-batched"),
    pytest.param(0.5, "action must have shape (3,), got ()", id="action-scalar"),
    pytest.param(np.array(["a", "b", "c"]), "action must be real numbers of shape (3,)", id="action-text"),
    pytest.param(np.array([1 + 1j, 0, 0]), "action must be real numbers of shape (3,)", id="action-complex"),
    pytest.param(
        np.array([None, 0, 0], dtype=object), "action must be real numbers of shape (3,)", id="action-none-entry"
    ),
]


@pytest.mark.parametrize(("action", "words"), ACTION_ERROR_ROWS)
@pytest.mark.parametrize("env_id", ["KiwiDrive-v0", "KiwiDriveObstacles-v0"])
def test_bad_action_is_refused(env_id: str, action: Any, words: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=re.escape(words)):
        env.step(action)
    obs, *_ = env.step(np.zeros(3, dtype=np.float32))  # refused before it touched the state
    assert np.isfinite(obs).all()


ACTION_OK_ROWS = [
    pytest.param(np.array([0.5, -0.25, 1.0], dtype=np.float64), id="action-float64"),
    pytest.param(np.array([1, 0, -1], dtype=np.int64), id="action-int"),
    pytest.param([0.5, -0.25, 1.0], id="action-list"),
    pytest.param(np.array([5.0, -7.0, 3.0], dtype=np.float32), id="action-out-of-box"),
]


@pytest.mark.parametrize("action", ACTION_OK_ROWS)
def test_accepted_action_equals_its_float32_clip(action: Any) -> None:
    """Other real dtypes and out-of-box values act as the float32 action clipped to [-1, 1]."""
    ref = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
    e1, e2 = gym.make("KiwiDrive-v0"), gym.make("KiwiDrive-v0")
    e1.reset(seed=3)
    e2.reset(seed=3)
    o1, r1, *_ = e1.step(action)
    o2, r2, *_ = e2.step(ref)
    assert np.array_equal(o1, o2) and r1 == r2


def test_step_before_reset() -> None:
    """Gymnasium's order check (row action-before-reset)."""
    from gymnasium.error import ResetNeeded

    with pytest.raises(ResetNeeded):
        gym.make("KiwiDrive-v0").step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ResetNeeded):  # the env's own check, not an assert (gone under python -O)
        gym.make("KiwiDrive-v0").unwrapped.step(np.zeros(3, dtype=np.float32))


# ---------------------------------------------------------------- shields given bad states
def _shields() -> list[Any]:
    out = []
    for name in SHIELD_NAMES:
        try:
            make_shield(name, "kiwi_tall")
        except ModuleNotFoundError:  # an optional solver shield whose module is not there
            out.append(pytest.param(name, marks=pytest.mark.skip(reason=f"shield {name!r} not importable")))
        else:
            out.append(name)
    return out


NAN, INF = math.nan, math.inf
# (row id, twist, wheel speeds (None: from the twist), command); "state" rows must stop.
SHIELD_ROWS = [
    pytest.param((NAN, 0.0, 0.0), None, (1.0, 0.0, 0.0), True, id="shield-nan-twist"),
    pytest.param((0.0, -INF, 0.0), None, (1.0, 0.0, 0.0), True, id="shield-inf-twist"),
    pytest.param((0.5, 0.0, 0.0), (NAN, 0.0, 0.0), (1.0, 0.0, 0.0), True, id="shield-nan-wheel-speed"),
    pytest.param((0.5, 0.0, 0.0), None, (NAN, 0.0, 0.0), False, id="shield-nan-command"),
    pytest.param((0.5, 0.0, 0.0), None, (0.0, INF, -INF), False, id="shield-inf-command"),
    pytest.param((0.5, 0.0, 0.0), None, (1e300, 0.0, 0.0), False, id="shield-huge-command"),
]


def _make(name: str, spec: Any) -> Any:
    """The shield by name; a stop guard gets open readings (nothing within its reach), as the env gives each period."""
    shield = make_shield(name, spec)
    if hasattr(shield, "sense"):
        shield.sense(np.full(shield.ray_angles.shape, 3.0))
    return shield


@pytest.mark.parametrize(("twist", "wheels", "command", "unknown_state"), SHIELD_ROWS)
@pytest.mark.parametrize("name", _shields())
def test_shield_never_returns_nan_or_an_infeasible_twist(name, twist, wheels, command, unknown_state, kiwi_tall):
    shield = _make(name, kiwi_tall)
    dt = 0.02
    w = None if wheels is None else np.array(wheels)
    with np.errstate(all="ignore"):  # the inputs are meant to be absurd
        res = shield.filter(np.array(twist), w, np.array(command), dt)
    assert np.isfinite(res.twist).all() and np.isfinite(res.wheel_setpoints).all()
    assert velocity_reserve(kiwi_tall, res.twist) >= 1.0 - 1e-9  # inside the wheel-speed polytope
    assert np.all(np.abs(res.wheel_setpoints) <= kiwi_tall.motor.max_speed * (1 + 1e-9))
    if unknown_state:
        assert np.array_equal(res.twist, np.zeros(3))  # stop: the zero twist is feasible for every robot
        assert res.report.state_infeasible
    elif name == "reserve":
        q = np.array(twist)
        assert acceleration_reserve(kiwi_tall, q, (res.twist - q) / dt) >= 1.0 - 1e-9


@pytest.mark.parametrize("name", _shields())
def test_shield_batch_isolates_a_bad_row(name, kiwi_tall):
    """Row shield-nan-in-batch: one NaN robot in a batch stops; the others get what they get alone."""
    shield = _make(name, kiwi_tall)
    q = np.array([[0.5, 0.0, 0.0], [NAN, 0.0, 0.0], [0.0, 0.3, 0.5]])
    qc = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [NAN, 0.0, 0.0]])
    if hasattr(shield, "sense"):  # the stop guard has one robot's readings: a batch is refused, not guessed
        with pytest.raises(ValueError, match="one robot"):
            shield.filter(q, None, qc, 0.02)
        return
    batch = shield.filter(q, None, qc, 0.02)
    assert np.isfinite(batch.twist).all()
    assert np.array_equal(batch.twist[1], np.zeros(3))
    for k in (0, 2):
        assert np.array_equal(batch.twist[k], shield.filter(q[k], None, qc[k], 0.02).twist)


@pytest.mark.parametrize("name", _shields())
def test_shield_wrong_shape(name, kiwi_tall):
    """Row shield-wrong-shape."""
    shield = _make(name, kiwi_tall)
    with pytest.raises(ValueError, match="shape"):
        shield.filter(np.zeros(2), None, np.zeros(3), 0.02)
    with pytest.raises(ValueError, match="wheel_speeds must have shape"):
        shield.filter(np.zeros(3), np.zeros(4), np.zeros(3), 0.02)


# ---------------------------------------------------------------- training config
TRAIN_ROWS = [
    pytest.param("learning_rte: 1.0e-3\n", "learning_rte: unknown key; valid keys are: ", id="train-unknown-key"),
    pytest.param(
        "policy_kwargs: {net_arch: [64], actvation_fn: tanh}\n",
        "policy_kwargs.actvation_fn: unknown key",
        id="train-unknown-nested-key",
    ),
    pytest.param("gamma: 1.5\n", "gamma: must be in (0, 1]", id="train-value-out-of-range"),
    pytest.param(
        "n_envs: 3\nn_steps: 5\nbatch_size: 4\n",
        "batch_size: must divide n_envs * n_steps = 15",
        id="train-batch-not-dividing",
    ),
    pytest.param(
        "lr_schedule: cosine\n", "lr_schedule: got 'cosine'; choose one of: constant, linear", id="train-choice-unknown"
    ),
    pytest.param("env_options: {warp: 1}\n", "env_options.warp: unknown env option", id="train-env-option-unknown"),
    pytest.param(None, "missing.yaml: file not found", id="train-file-missing"),
]


@pytest.mark.parametrize(("text", "words"), TRAIN_ROWS)
def test_train_config(tmp_path: Path, text: str | None, words: str) -> None:
    train = pytest.importorskip("agents.train")
    if text is None:
        path = tmp_path / "missing.yaml"
    else:
        path = tmp_path / "ppo.yaml"
        path.write_text(text)
    with pytest.raises(ConfigError) as err:
        train.load_train_config(path)
    assert str(err.value).startswith(f"{path}: ")
    assert words in str(err.value)


# ---------------------------------------------------------------- benchmark config
BENCH_ROWS = [
    pytest.param("robots: [kiwi]\ndirectons: 4\n", "directons: unknown key; valid keys are: ", id="bench-unknown-key"),
    pytest.param(
        "shields: [resrve]\n", "shields: unknown shield 'resrve'; choose one of: reserve", id="bench-shield-unknown"
    ),
    pytest.param(
        "agents: [random]\n", "agents: unknown agent 'random'; use goto or ppo:PATH", id="bench-agent-unknown"
    ),
    pytest.param("directions: -1\n", "directions: must be 0..3600", id="bench-directions-negative"),
    pytest.param(
        "faults: {slick: {grip_patch: []}}\n", "faults.slick.grip_patch: unknown key", id="bench-fault-unknown-key"
    ),
    pytest.param(
        "margins: {tight: {k_mu: 0.0}}\n", "margins.tight.k_mu: must be in (0, 1]", id="bench-margin-out-of-range"
    ),
    pytest.param(None, "missing.yaml: file not found", id="bench-file-missing"),
]


@pytest.mark.parametrize(("text", "words"), BENCH_ROWS)
def test_benchmark_config(tmp_path: Path, text: str | None, words: str) -> None:
    from kiwi_tools.benchmark import BenchmarkConfig

    path = tmp_path / ("missing.yaml" if text is None else "bench.yaml")
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError) as err:
        BenchmarkConfig.load(path)
    assert str(err.value).startswith(f"{path}: ")
    assert words in str(err.value)


# ---------------------------------------------------------------- the CLI
def _bad_robot(tmp: Path) -> str:
    path = tmp / "bad_robot.yaml"
    path.write_text(yaml.safe_dump(_changed("ground.mu_kinetic", 0.9)))
    return str(path)


def _unparsable(tmp: Path) -> str:
    path = tmp / "broken.yaml"
    path.write_text("mass: [20, 2\nwheels: {layout: kiwi\n")
    return str(path)


def _bench(tmp: Path, extra: str) -> str:
    path = tmp / "bench.yaml"
    path.write_text(
        "robots: [kiwi]\nshields: [reserve, none]\ndirections: 2\ndistances: [1.0]\n"
        "obstacle_layouts: 0\nreference: false\n" + extra
    )
    return str(path)


# (argv builder, words in the one-line error)
CLI_ROWS = [
    pytest.param(
        lambda t: ["evaluate", str(ROOT / "policies" / "kiwi_tall-reserve" / "model.zip"), "--robot", "omni4"],
        "--robot: the policy reads observations of shape (13,), but 'omni4' on KiwiDrive-v0 gives (14,)",
        id="cli-evaluate-policy-robot-mismatch",
    ),
    pytest.param(
        lambda t: ["limits", "--robot", "nosuch"], f"unknown robots preset; {PRESETS}", id="cli-limits-unknown-robot"
    ),
    pytest.param(
        lambda t: ["limits", "--robot", str(t / "missing.yaml")],
        "missing.yaml: file not found",
        id="cli-limits-missing-file",
    ),
    pytest.param(
        lambda t: ["limits", "--robot", _bad_robot(t)],
        "ground.mu_kinetic: must satisfy 0 < mu_kinetic <= mu_static",
        id="cli-limits-bad-robot-field",
    ),
    pytest.param(
        lambda t: ["limits", "--robot", _unparsable(t)],
        "broken.yaml: YAML does not parse",
        id="cli-limits-yaml-does-not-parse",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", "missing.yaml"],
        "missing.yaml: file not found",
        id="cli-benchmark-missing-config",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, "directons: 3\n")],
        "directons: unknown key",
        id="cli-benchmark-unknown-key",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, ""), "--robot", _bad_robot(t)],
        "ground.mu_kinetic",
        id="cli-benchmark-bad-robot",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, ""), "--shield", "resrve"],
        "unknown shield 'resrve'",
        id="cli-benchmark-unknown-shield",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, ""), "--workers", "0"],
        "--workers: must be >= 1",
        id="cli-benchmark-workers-zero",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, ""), "--backend", "dask"],
        "--backend: unknown backend 'dask'; choose one of: local, ray",
        id="cli-benchmark-unknown-backend",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, ""), "--address", "10.0.0.1:6379"],
        "--address: is the address of a Ray cluster: give it with --backend ray",
        id="cli-benchmark-address-without-ray",
    ),
    pytest.param(
        lambda t: [
            "benchmark",
            "--config",
            _bench(t, "env_options: {goal_tolerance: 0.0}\n"),
            "--workers",
            "2",
            "--out",
            str(t / "o"),
        ],
        "env_options.goal_tolerance: must be > 0 m",
        id="cli-benchmark-bad-env-option-in-worker",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, ""), "--agent", "ppo:missing.zip"],
        "agents: ppo:missing.zip: no such file",
        id="cli-benchmark-missing-policy",
    ),
    pytest.param(
        lambda t: ["train", "--shield", "reserve", "--config", str(t / "missing.yaml")],
        "missing.yaml: file not found",
        id="cli-train-missing-config",
    ),
    pytest.param(
        lambda t: ["train", "--shield", "resrve"],
        "unknown shield 'resrve'; choose one of: reserve",
        id="cli-train-unknown-shield",
    ),
    pytest.param(
        lambda t: ["evaluate", str(t / "missing.zip")], "missing.zip not found", id="cli-evaluate-missing-model"
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, "env_options:\n" + _laughs("  "))],
        "bench.yaml: YAML aliases expand the value at line 13, column 7 to more than 100000 values",
        id="cli-benchmark-yaml-alias-bomb",
    ),
    pytest.param(
        lambda t: ["evaluate", _pickled_zip(t)],
        "model.zip holds pickled Python objects (policy_class) that SB3 would unpickle",
        id="cli-evaluate-pickled-zip",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, ""), "--agent", f"ppo:{_pickled_zip(t)}", "--workers", "2"],
        "model.zip holds pickled Python objects (policy_class)",
        id="cli-benchmark-pickled-zip",
    ),
    pytest.param(
        lambda t: ["train", "--shield", "reserve", "--out", str(t / "o"), "--resume", "--logdir", _pickled_ckpt(t)],
        "ckpt_000000512.zip holds pickled Python objects (policy_class)",
        id="cli-train-resume-pickled-checkpoint",
    ),
    pytest.param(
        lambda t: ["export-policy", _pickled_zip(t)],
        "refused: pass --trust-pickle if you trust whoever made it",
        id="cli-export-policy-untrusted",
    ),
    pytest.param(
        lambda t: ["evaluate", _tampered_policy(t)],
        "SHA-256",
        id="cli-evaluate-weights-sha256-mismatch",
    ),
    pytest.param(
        lambda t: ["evaluate", _not_a_zip(t)],
        "model.zip: not a readable zip file",
        id="cli-evaluate-not-a-zip",
    ),
]


def _pickled_zip(tmp: Path) -> str:
    """An SB3-shaped zip whose data holds one (harmless) pickle: refused before anything is unpickled."""
    import base64
    import json
    import pickle
    import zipfile

    entry = {":type:": "<class 'type'>", ":serialized:": base64.b64encode(pickle.dumps(int)).decode()}
    path = tmp / "model.zip"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps({"policy_class": entry}))
    return str(path)


def _pickled_ckpt(tmp: Path) -> str:
    folder = tmp / "logs" / "checkpoints"
    folder.mkdir(parents=True)
    Path(_pickled_zip(tmp)).rename(folder / "ckpt_000000512.zip")
    (folder / "ckpt_000000512.json").write_text('{"run": {}, "timesteps": 512}')
    return str(tmp / "logs")


def _tampered_policy(tmp: Path) -> str:
    import shutil

    folder = tmp / "kiwi_tall-reserve"
    shutil.copytree(ROOT / "policies" / "kiwi_tall-reserve", folder)
    weights = folder / "policy.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0x01
    weights.write_bytes(bytes(data))
    return str(folder)


def _not_a_zip(tmp: Path) -> str:
    path = tmp / "model.zip"
    path.write_text("not a zip\n")
    return str(path)


def assert_cli_one_line_exit_2(tmp_path: Path, args: list[str], words: str) -> None:
    """``kiwi ARGS`` in a fresh interpreter (cwd ``tmp_path``) exits 2 with one error line holding ``words``."""
    if args[0] in ("train", "evaluate"):
        pytest.importorskip(f"agents.{args[0]}")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-m", "kiwi_tools.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
    )
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    # Progress bars (tqdm, redrawn with \r) may precede it; the error is one line of its own.
    bar = re.compile(r"\d+/\d+ \[")
    lines = [ln for ln in re.split(r"[\r\n]", out.stderr) if ln.strip() and not bar.search(ln)]
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith(f"kiwi {args[0]}: error: ")
    assert words in lines[0]


@pytest.mark.parametrize(("argv", "words"), CLI_ROWS)
def test_cli_one_line_exit_2(tmp_path: Path, argv: Any, words: str) -> None:
    assert_cli_one_line_exit_2(tmp_path, argv(tmp_path), words)


# ---------------------------------------------------------------- obstacle layouts (reset)
CORRIDOR = {"start": (-2.0, 0.0, 0.0), "goal": (2.0, 0.0)}
# (env options, reset options, words in the one-line error)
LAYOUT_ROWS = [
    pytest.param(
        {"arena_size": (1.5, 1.5)},
        {},
        "obstacles: 4 to 8 obstacles do not fit in arena_size (1.5, 1.5) m: after 20000 draws",
        id="reset-obstacles-do-not-fit",
    ),
    pytest.param(
        {"arena_size": (6.0, 1.2), "obstacles": (4, 4)},
        CORRIDOR,
        "obstacles: none of 50 layouts of 4 to 4 obstacles in arena_size (6.0, 1.2) m left a path",
        id="reset-obstacles-leave-no-path",
    ),
]


@pytest.mark.parametrize(("kwargs", "options", "words"), LAYOUT_ROWS)
def test_obstacle_layout_that_cannot_fit(kwargs: dict[str, Any], options: dict[str, Any], words: str) -> None:
    """A bounded placement: the reset raises (it used to retry for ever, or fall back to no obstacles)."""
    env = gym.make("KiwiDriveObstacles-v0", **kwargs)
    with pytest.raises(ConfigError) as err:
        env.reset(seed=0, options=options)
    assert words in str(err.value)
    assert "use a larger arena_size or fewer obstacles" in str(err.value)
    assert "\n" not in str(err.value)


# ---------------------------------------------------------------- YAML reading (every config loader)
def _laughs(indent: str = "") -> str:
    """The "billion laughs": nine lines of nested aliases that expand to 9**9 strings."""
    lines = [f"{indent}l0: &l0 [{', '.join(['lol'] * 9)}]"]
    lines += [f"{indent}l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]" for k in range(1, 9)]
    return "\n".join(lines) + "\n"


def _load(kind: str, path: Path) -> Any:
    """Load ``path`` with the loader of one config kind."""
    if kind == "robot":
        return load_robot(path)
    if kind == "env":
        return gym.make("KiwiDrive-v0", config=str(path))
    if kind == "train":
        return pytest.importorskip("agents.train").load_train_config(path)
    from kiwi_tools.benchmark import BenchmarkConfig

    return BenchmarkConfig.load(path)


# (loader, file content, words in the one-line error that names the file)
YAML_ROWS = [
    pytest.param(
        "robot",
        _laughs(),
        "YAML aliases expand the value at line 6, column 5 to more than 100000",
        id="file-yaml-alias-bomb",
    ),
    pytest.param(
        "env",
        "reward: &r {progress: *r}\n",
        "YAML alias *r at line 1, column 23 is inside the value it names",
        id="env-yaml-recursive-alias",
    ),
    pytest.param(
        "train",
        "policy_kwargs: &p {net_arch: [*p]}\n",
        "YAML alias *p at line 1, column 31 is inside the value it names",
        id="train-yaml-recursive-alias",
    ),
    pytest.param(
        "bench",
        "env_options:\n" + _laughs("  "),
        "YAML aliases expand the value at line 7, column 7 to more than 100000",
        id="bench-yaml-alias-bomb",
    ),
    pytest.param(
        "robot",
        yaml.safe_dump(_changed("mass", DELETE)) + "mass: 1:30\n",
        "mass: expected a number, got '1:30'",
        id="file-yaml-sexagesimal",
    ),
    pytest.param(
        "robot",
        yaml.safe_dump(_changed("mass", DELETE)) + "mass: 1e400\n",
        "mass: 1e400 is beyond the largest float",
        id="file-yaml-float-overflow",
    ),
    pytest.param(
        "robot",
        yaml.safe_dump(_changed("mass", DELETE)) + "mass: " + "9" * 400 + "\n",
        "mass: expected a finite number, got an integer beyond 1.8e308",
        id="file-yaml-integer-overflow",
    ),
    pytest.param(
        "env",
        "observe_reserves: yes\n",
        "observe_reserves: expected true or false, got 'yes'",
        id="env-yaml-yes-not-bool",
    ),
    pytest.param(
        "train", "eval_freq: 1:30\n", "eval_freq: expected an integer, got '1:30'", id="train-yaml-sexagesimal"
    ),
    pytest.param(
        "bench", "reference: on\n", "reference: expected true or false, got 'on'", id="bench-yaml-on-not-bool"
    ),
    pytest.param(
        "bench",
        "env_options: {goal_tolerance: 1e400}\n",
        "env_options.goal_tolerance: 1e400 is beyond the largest float",
        id="bench-yaml-float-overflow",
    ),
]


@pytest.mark.parametrize(("kind", "text", "words"), YAML_ROWS)
def test_yaml_reading(tmp_path: Path, kind: str, text: str, words: str) -> None:
    path = tmp_path / f"{kind}.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        _load(kind, path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: "), msg
    assert words in msg
    assert "\n" not in msg


# ---------------------------------------------------------------- the doc table
ALL_ROWS = [
    *SPEC_ROWS,
    *FILE_ROWS,
    *NAME_ROWS,
    *ENV_ROWS,
    *RESET_ROWS,
    *ACTION_ERROR_ROWS,
    *ACTION_OK_ROWS,
    *SHIELD_ROWS,
    *TRAIN_ROWS,
    *BENCH_ROWS,
    *CLI_ROWS,
    *LAYOUT_ROWS,
    *YAML_ROWS,
]
#: rows tested by a single named test rather than a parameter list
SINGLE_ROWS = {
    "action-before-reset": test_step_before_reset,
    "shield-nan-in-batch": test_shield_batch_isolates_a_bad_row,
    "shield-wrong-shape": test_shield_wrong_shape,
    "env-config-file-field": test_env_config_file_names_file_and_field,
}


def test_every_doc_row_is_a_test() -> None:
    """The bad-input table's row ids are exactly the ids tested in this file and in test_bad_settings.py."""
    from test_bad_settings import SETTINGS_ROWS, SETTINGS_SINGLE_ROWS  # tests/ is on the path of its own tests

    table = DOC.read_text().split("<!-- bad-input-table -->")[1]
    documented = re.findall(r"^\| `([a-z0-9_.-]+)` \|", table, flags=re.MULTILINE)
    tested = [p.id for p in [*ALL_ROWS, *SETTINGS_ROWS]] + list(SINGLE_ROWS) + list(SETTINGS_SINGLE_ROWS)
    assert len(set(tested)) == len(tested), "duplicate row id in the tests"
    assert len(set(documented)) == len(documented), "duplicate row id in the doc"
    assert sorted(documented) == sorted(tested)
