"""Settings that used to be ignored, misread, or a traceback: each row of docs/reliability.md's
"Settings" tables is a test here (``test_bad_input.py::test_every_doc_row_is_a_test`` counts them).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the env ids)
from kiwi_model import ConfigError, load_robot
from kiwi_model.config import config_dir, file_label

ROOT = Path(__file__).resolve().parents[1]
ROBOT_TEXT = (config_dir() / "robots" / "kiwi_tall.yaml").read_text()
ENV_IDS = ["KiwiDrive-v0", "KiwiDriveObstacles-v0"]
BIG = "9" * 400  # a 400-digit integer


def _one_line(err: pytest.ExceptionInfo[BaseException], words: str) -> None:
    msg = str(err.value)
    assert words in msg, msg
    assert "\n" not in msg


# ---------------------------------------------------------------- gym.make
ENV_SETTING_ROWS = [
    pytest.param(
        {"goal_distance": (100.0, 200.0)},
        "gym.make: goal_distance: the minimum 100 m is beyond the largest start-to-goal distance in arena_size "
        "(6.0, 6.0) m for this robot, 7.127 m",
        id="env-goal_distance-beyond-arena",
    ),
    pytest.param(
        {"shield_params": [1]},
        "gym.make: shield_params: expected a mapping of parameter names to values, got [1]",
        id="env-shield_params-not-mapping",
    ),
    pytest.param(
        {"config": 123},
        "gym.make: config: expected an EnvConfig, a mapping, a preset name or a YAML path, got 123",
        id="env-config-not-a-config",
    ),
    pytest.param(
        {"shield_params": {"margins": 3}},
        "margins: expected a mapping of k_mu, k_n, k_tau, roller_damping, load_floor or a Margins, got 3",
        id="env-shield-margins-not-mapping",
    ),
    pytest.param(
        {"shield": "constant-safe", "shield_params": {"scale_velocities": "no"}},
        "scale_velocities: expected true or false, got 'no'",
        id="env-shield-flag-string",
    ),
    pytest.param(
        {"shield": "constant-datasheet", "shield_params": {"scale_velocities": 1}},
        "scale_velocities: expected true or false, got 1",
        id="env-shield-flag-int",
    ),
    pytest.param(
        {"shield": "qp", "shield_params": {"k_muu": 0.9}},
        "make_shield('qp'): k_muu: unknown parameter; valid: margins, k_mu, k_n, k_tau, roller_damping, load_floor, dt",
        id="env-shield-qp-unknown-param",
    ),
]


@pytest.mark.parametrize(("kwargs", "words"), ENV_SETTING_ROWS)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_setting(env_id: str, kwargs: dict[str, Any], words: str) -> None:
    with pytest.raises(ConfigError) as err:
        gym.make(env_id, **kwargs)
    _one_line(err, words)


def _episode_steps(env: gym.Env) -> tuple[int, float]:
    """Steps and time [s] until the episode ends, standing still far from the goal."""
    env.reset(seed=0, options={"start": (-2.0, 0.0, 0.0), "goal": (2.0, 0.0)})
    steps, zero = 0, np.zeros(3, dtype=np.float32)
    while True:
        _, _, terminated, truncated, info = env.step(zero)
        steps += 1
        if terminated or truncated:
            assert truncated and not terminated
            return steps, info["time"]


# (gym.make options, control steps of an episode, its time [s])
EPISODE_ROWS = [
    pytest.param({"time_limit": 60.0}, 3000, 60.0, id="env-time_limit-past-1000-steps"),
    pytest.param({"control_dt": 0.01, "sim_dt": 0.002}, 2000, 20.0, id="env-control_dt-finer"),
    pytest.param({}, 1000, 20.0, id="env-episode-default-unchanged"),
]


@pytest.mark.parametrize(("kwargs", "steps", "seconds"), EPISODE_ROWS)
def test_episode_ends_at_the_envs_own_time_limit(kwargs: dict[str, Any], steps: int, seconds: float) -> None:
    """No registered 1000-step TimeLimit cuts it; env.spec.max_episode_steps reports the env's own."""
    env = gym.make("KiwiDrive-v0", robot="kiwi", shield="none", **kwargs)
    assert env.spec is not None and env.spec.max_episode_steps == steps
    assert _episode_steps(env) == (steps, pytest.approx(seconds))
    shorter = gym.make("KiwiDrive-v0", robot="kiwi", shield="none", max_episode_steps=50, **kwargs)
    assert shorter.spec is not None and shorter.spec.max_episode_steps == 50  # Gymnasium's TimeLimit still works
    assert _episode_steps(shorter)[0] == 50


def test_goal_distance_near_the_diagonal_is_never_shorter() -> None:
    """A minimum only corner starts can reach: goals are never shorter (they fell back to 1.35 m)."""
    env = gym.make("KiwiDrive-v0", goal_distance=(6.0, 9.0))
    for seed in range(30):
        _, info = env.reset(seed=seed)
        assert 6.0 - 1e-9 <= info["distance"] <= 7.128


# ---------------------------------------------------------------- reset
# (gym.make options, reset seed, reset options, words in the ValueError)
RESET_SETTING_ROWS = [
    pytest.param(
        {}, 0, {"gaol": (1.0, 0.0)}, "unknown reset option 'gaol'; valid options are: start, goal", id="reset-typo"
    ),
    pytest.param(
        {},
        0,
        {"obstacles": []},
        "unknown reset option 'obstacles'; valid options are: start, goal",
        id="reset-obstacles-on-open-env",
    ),
    pytest.param(
        {},
        0,
        {"start": {"x": 0.0, "y": 0.0, "theta": 0.0}},
        "reset option 'start' must be 3 finite numbers",
        id="reset-start-mapping",
    ),
    pytest.param({}, 0, {"goal": "12"}, "reset option 'goal' must be 2 finite numbers", id="reset-goal-text"),
    pytest.param(
        {}, 0, {"start": (True, False, True)}, "reset option 'start' must be 3 finite numbers", id="reset-start-bools"
    ),
    pytest.param({}, 0, [("goal", (1.0, 0.0))], "reset options must be a mapping", id="reset-options-not-mapping"),
    pytest.param({}, -1, None, "reset seed must be None or an integer >= 0, got -1", id="reset-seed-negative"),
    pytest.param({}, 1.5, None, "reset seed must be None or an integer >= 0, got 1.5", id="reset-seed-fraction"),
    pytest.param(
        {"goal_distance": (5.0, 7.0)},
        0,
        {"start": (0.0, 0.0, 0.0)},
        "reset option 'start' (0.0, 0.0, 0.0) leaves no goal goal_distance 5 m away inside the arena",
        id="reset-start-leaves-no-goal",
    ),
]


@pytest.mark.parametrize(("kwargs", "seed", "options", "words"), RESET_SETTING_ROWS)
def test_reset_setting(kwargs: dict[str, Any], seed: Any, options: Any, words: str) -> None:
    env = gym.make("KiwiDrive-v0", **kwargs)
    with pytest.raises(ValueError) as err:
        env.reset(seed=seed, options=options)
    _one_line(err, words)
    obs, _ = env.reset(seed=0)  # the env is still usable
    assert np.isfinite(obs).all()


# ---------------------------------------------------------------- actions
ACTION_SETTING_ROWS = [
    pytest.param(np.array([True, False, True]), "action must be real numbers of shape (3,)", id="action-bool"),
    pytest.param([True, False, True], "action must be real numbers of shape (3,)", id="action-bool-list"),
    pytest.param(
        np.array([0.5, 0.0, 0.0], dtype=object), "action must be real numbers of shape (3,)", id="action-object"
    ),
    pytest.param(
        np.array(["0.5", 0.0, 0.0], dtype=object), "action must be real numbers of shape (3,)", id="action-object-text"
    ),
    pytest.param(
        np.ma.masked_array([0.5, 0.2, 0.1], mask=[False, True, False]),
        "action must not be masked: entries [1] have no value",
        id="action-masked",
    ),
]


@pytest.mark.parametrize(("action", "words"), ACTION_SETTING_ROWS)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_action_setting(env_id: str, action: Any, words: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    with pytest.raises(ValueError) as err:
        env.step(action)
    _one_line(err, words)
    obs, *_ = env.step(np.zeros(3, dtype=np.float32))  # refused before it touched the state
    assert np.isfinite(obs).all()


# ---------------------------------------------------------------- robot files
ROBOT_SETTING_ROWS = [
    pytest.param(ROBOT_TEXT + "\x00\n", "YAML does not parse: unacceptable character #x0000", id="file-yaml-nul"),
    pytest.param(
        ROBOT_TEXT + "extra: " + "[" * 200 + "]" * 200 + "\n",
        "YAML lists and mappings nest deeper than 50 levels",
        id="file-yaml-deep-nesting",
    ),
    pytest.param(
        ROBOT_TEXT.replace("mass: 20.0", "mass: 1.0e+308"),
        "mass: mass × gravity = 1e+308 kg × 9.81 m/s^2 overflows a float",
        id="file-mass-weighs-inf",
    ),
    pytest.param(
        ROBOT_TEXT + 'name: "kiwi\\0tall"\n', "name: must be printable text", id="file-name-control-character"
    ),
]


@pytest.mark.parametrize(("text", "words"), ROBOT_SETTING_ROWS)
def test_robot_file_setting(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert str(err.value).startswith(f"{path}: ")
    _one_line(err, words)


# (name, its file label)
LABEL_ROWS = [
    pytest.param("/tmp/evil", "_tmp_evil", id="name-absolute-path"),
    pytest.param("../../etc/x", "_.._etc_x", id="name-parent-steps"),
    pytest.param("..", "unnamed", id="name-dot-dot"),
    pytest.param("nav2:/etc/nav2.yaml+stop", "nav2_etc_nav2.yaml+stop", id="name-nav2-shield"),
    pytest.param("kiwi_tall", "kiwi_tall", id="name-plain-unchanged"),
]


@pytest.mark.parametrize(("name", "label"), LABEL_ROWS)
def test_names_are_labels_in_file_names(name: str, label: str) -> None:
    """Wherever a robot or shield name becomes a file name (kiwi limits, validate, train): one safe part."""
    from agents.train.config import default_out

    assert file_label(name) == label
    out = default_out(name, name, 3)  # kiwi train's folder when --out is not given
    assert out.parent == Path("runs") and out.name.endswith("-s3") and not out.name.startswith(".")


def test_limits_default_folder_ignores_a_path_in_the_name(tmp_path: Path) -> None:
    """Row limits-name-absolute-path: ``name: /abs/dir`` wrote the PNGs into /abs/dir; now out/limits/_abs_dir."""
    from kiwi_tools.cli import main

    target = tmp_path / "elsewhere"
    robot = tmp_path / "robot.yaml"
    robot.write_text(ROBOT_TEXT + f"name: {target}\n")
    cwd = Path.cwd()
    os.chdir(tmp_path)
    try:
        assert main(["limits", "--robot", str(robot)]) == 0
    finally:
        os.chdir(cwd)
    assert not target.exists()
    written = sorted(p.name for p in (tmp_path / "out" / "limits" / file_label(str(target))).glob("*.png"))
    assert "velocity_space.png" in written


# ---------------------------------------------------------------- benchmark configs
def _two_kiwis(tmp: Path, preset: bool) -> str:
    for folder in ("a", "b"):
        (tmp / folder).mkdir(exist_ok=True)
        (tmp / folder / "kiwi.yaml").write_text((config_dir() / "robots" / "kiwi.yaml").read_text())
    first = "kiwi" if preset else str(tmp / "a" / "kiwi.yaml")
    return f"robots: [{first}, {tmp / 'b' / 'kiwi.yaml'}]\n"


# (config text, or a builder of it in a folder; words in the one-line error after the file name)
BENCH_SETTING_ROWS = [
    pytest.param("agents: []\n", "agents: need at least one agent", id="bench-agents-empty"),
    pytest.param("shields: []\n", "shields: need at least one shield", id="bench-shields-empty"),
    pytest.param(
        "directions: 0\nobstacle_layouts: 0\n",
        "directions: directions and obstacle_layouts are both 0: nothing to run",
        id="bench-nothing-to-run",
    ),
    pytest.param("distances: []\n", "distances: need at least one distance", id="bench-distances-empty"),
    pytest.param(
        "distances: [100]\n",
        "distances: a 100 m move does not fit arena_size (6.0, 6.0) m for robot 'kiwi' in every direction; "
        "the largest that does is 5.54 m",
        id="bench-distance-beyond-arena",
    ),
    pytest.param(
        "env_options: {time_limit: 5}\n",
        "env_options.time_limit: the benchmark sets it: give the top-level time_limit",
        id="bench-env_options-time_limit",
    ),
    pytest.param(
        "env_options: {robot: omni4}\n",
        "env_options.robot: the benchmark sets it: list robots under robots",
        id="bench-env_options-robot",
    ),
    pytest.param(
        "env_options: {shield: none}\n",
        "env_options.shield: the benchmark sets it: list shields under shields",
        id="bench-env_options-shield",
    ),
    pytest.param(
        "env_options: {gaol_tolerance: 0.1}\n",
        "env_options.gaol_tolerance: unknown key; valid keys are: ",
        id="bench-env_options-unknown",
    ),
    pytest.param(
        "faults: {slick: {encoder_noise: 0.1}}\nenv_options: {faults: {weak_wheel: 0}}\n",
        "env_options.faults: the top-level faults replace it in every run",
        id="bench-env_options-faults-with-fault-sets",
    ),
    pytest.param(
        lambda t: _two_kiwis(t, preset=False), "share the file stem 'kiwi' that labels", id="bench-robots-same-stem"
    ),
    pytest.param(
        lambda t: _two_kiwis(t, preset=True),
        "robots: 'kiwi' and '",
        id="bench-robot-named-like-a-preset",
    ),
    pytest.param(
        "agents: [ppo:a/p/model.zip, ppo:b/p/model.zip]\n",
        "agents: 'ppo:a/p/model.zip' and 'ppo:b/p/model.zip' share the label 'ppo:p'",
        id="bench-agents-same-label",
    ),
    pytest.param(
        f"directions: {BIG}\n",
        "directions: expected an integer within ±9223372036854775807 (64 bits), got 99999999999999999999...",
        id="bench-yaml-400-digit-integer",
    ),
    pytest.param("directions: 100000\n", "directions: must be 0..3600", id="bench-directions-too-many"),
    pytest.param("obstacle_seed: -1\n", "obstacle_seed: must be >= 0", id="bench-obstacle_seed-negative"),
]


@pytest.mark.parametrize(("text", "words"), BENCH_SETTING_ROWS)
def test_benchmark_setting(tmp_path: Path, text: str | Callable[[Path], str], words: str) -> None:
    from kiwi_tools.benchmark import BenchmarkConfig

    path = tmp_path / "bench.yaml"
    path.write_text(text if isinstance(text, str) else text(tmp_path))
    with pytest.raises(ConfigError) as err:
        BenchmarkConfig.load(path)
    assert str(err.value).startswith(f"{path}: ")
    _one_line(err, words)


def _bench(tmp: Path, extra: str) -> str:
    path = tmp / "bench.yaml"
    path.write_text(
        "shields: [reserve]\ndirections: 2\ndistances: [1.0]\nobstacle_layouts: 0\nreference: false\n" + extra
    )
    return str(path)


# (argv builder, words in the one-line error)
CLI_SETTING_ROWS = [
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, "robots: [kiwi]\nenv_options: {time_limit: 5}\n")],
        "env_options.time_limit: the benchmark sets it",
        id="cli-benchmark-env_options-time_limit",
    ),
    pytest.param(
        lambda t: ["benchmark", "--config", _bench(t, _two_kiwis(t, preset=False))],
        "share the file stem 'kiwi'",
        id="cli-benchmark-robots-same-stem",
    ),
    pytest.param(
        lambda t: [
            "benchmark",
            "--config",
            _bench(t, "robots: [kiwi]\nagents: [ppo:policies/kiwi_tall-reserve/model.zip]\n"),
            "--out",
            str(t / "o"),
        ],
        "agents: no episode to run: a ppo:PATH agent runs only on the open arena",
        id="cli-benchmark-nothing-to-run",
    ),
    pytest.param(
        lambda t: ["evaluate", str(ROOT / "policies" / "kiwi_tall-reserve"), "--episodes", "1", "--seed", "-1"],
        "--seed: must be >= 0",
        id="cli-evaluate-seed-negative",
    ),
    pytest.param(
        lambda t: ["train", "--shield", "reserve", "--seed", "-1", "--timesteps", "64", "--out", str(t / "o")],
        "--seed: must be 0..4294967295",
        id="cli-train-seed-negative",
    ),
]


@pytest.mark.parametrize(("argv", "words"), CLI_SETTING_ROWS)
def test_cli_setting_one_line_exit_2(tmp_path: Path, argv: Callable[[Path], list[str]], words: str) -> None:
    from test_bad_input import assert_cli_one_line_exit_2  # tests/ is on the path of its own tests

    assert_cli_one_line_exit_2(tmp_path, argv(tmp_path), words)
    assert not (tmp_path / "o" / "results.json").exists()


def test_chassis_radius_is_the_simulators() -> None:
    """The benchmark's open-move check uses the simulator's chassis radius, computed without a simulator."""
    from kiwi_env.env_config import EnvConfig, chassis_radius
    from kiwi_env.sim import Simulator

    for robot in ("kiwi", "kiwi_tall", "omni4"):
        spec = load_robot(robot)
        for sim in (EnvConfig().sim, EnvConfig.load(None, chassis_radius=0.4).sim):
            assert chassis_radius(spec, sim) == Simulator(spec, sim).chassis_radius


#: every row id of this file, for the doc-table check in test_bad_input.py
SETTINGS_ROWS = [
    *ENV_SETTING_ROWS,
    *EPISODE_ROWS,
    *RESET_SETTING_ROWS,
    *ACTION_SETTING_ROWS,
    *ROBOT_SETTING_ROWS,
    *LABEL_ROWS,
    *BENCH_SETTING_ROWS,
    *CLI_SETTING_ROWS,
]


def _run_folder_tests() -> Any:
    """tests/kiwi_tools/test_runs.py, where the rows about run folders (lock, resume) are tested."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_folder_rows", ROOT / "tests" / "kiwi_tools" / "test_runs.py")
    if spec is None or spec.loader is None:
        raise ImportError("tests/kiwi_tools/test_runs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_RUNS = _run_folder_tests()
SETTINGS_SINGLE_ROWS = {
    "env-goal_distance-near-diagonal": test_goal_distance_near_the_diagonal_is_never_shorter,
    "limits-name-absolute-path": test_limits_default_folder_ignores_a_path_in_the_name,
    "cli-benchmark-out-locked": _RUNS.test_a_second_run_into_a_locked_folder_is_one_line_exit_2,
    "cli-benchmark-resume-other-config": _RUNS.test_resume_refuses_a_stream_of_another_config,
    "cli-benchmark-unfinished-stream-without-resume": _RUNS.test_an_unfinished_stream_is_kept_unless_the_config_changed,
    "cli-benchmark-ray-missing": _RUNS.test_unknown_backend_and_missing_ray_are_one_line_exit_2,
    "cli-benchmark-ray-unreachable": _RUNS.test_an_unreachable_ray_address_fails_at_once_writing_nothing,
}
