"""kiwi stress at a tiny size: its structure, worker-count independence, bad input, and a sanity check."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from kiwi_env.sim import SimConfig, drive_gain_scale
from kiwi_model import ConfigError, RobotSpec, load_robot
from kiwi_model.generate import random_robots
from kiwi_tools.cli import main
from kiwi_tools.stress import (
    RolloutTask,
    StressConfig,
    StressRow,
    format_table,
    run_rollout,
    run_stress,
    write_outputs,
)
from kiwi_tools.stress.config import SENSING_FAULTS
from kiwi_tools.stress.results import with_speed_ratios

ROOT = Path(__file__).resolve().parents[2]


def tiny(**over) -> StressConfig:
    base = dict(robots=("kiwi",), generated=1, shields=("reserve", "none"), switch_every=(1,), steps=200)
    return StressConfig(**{**base, **over})


@pytest.fixture(scope="module")
def result():
    return run_stress(tiny(), progress=False)


def test_rows_cover_every_robot_shield_and_mode_in_task_order(result):
    names = [r.name for r in result.robots]
    assert names == ["kiwi", "rand-0-0"]
    keys = [(r.robot, r.switch_every, r.sensing, r.shield) for r in result.rows]
    assert keys == [(n, 1, s, sh) for n in names for s in ("clean", "noisy") for sh in ("reserve", "none")]
    for r in result.rows:
        assert r.steps == 200 and r.episodes >= 1
        assert 0 <= r.sliding_free_steps <= r.sliding_steps <= r.steps
        assert r.tipovers + r.tipovers_collision <= r.episodes
        assert r.mean_speed >= 0 and r.speed_ratio is None  # constant-safe is not in the run
    assert [s.shield for s in result.summary] == ["reserve", "none"]
    none = result.summary[1]
    assert none.max_sliding_pct == max(r.sliding_pct for r in result.rows if r.shield == "none")
    assert none.tipovers == sum(r.tipovers for r in result.rows if r.shield == "none")


def test_results_identical_for_one_and_two_workers(result):
    again = run_stress(tiny(workers=2), progress=False)
    assert again.rows == result.rows and again.robots == result.robots
    assert again.to_json() == result.to_json()  # results.json does not say how many workers ran it


def test_outputs_hold_config_robots_and_rows(result, tmp_path):
    paths = write_outputs(tmp_path, result)
    assert [p.name for p in paths] == ["results.json", "stress.png"]
    assert (tmp_path / "stress.png").stat().st_size > 10_000
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["config"]["steps"] == 200 and doc["config"]["shields"] == ["reserve", "none"]
    assert len(doc["rows"]) == len(result.rows) and {"sliding_pct", "speed_ratio"} <= set(doc["rows"][0])
    generated = [r for r in doc["robots"] if r["generated"]]
    assert [r["name"] for r in generated] == ["rand-0-0"]
    assert RobotSpec.from_mapping(generated[0]["spec"]) == result.robots[1]
    table = format_table(result)
    assert table.count("\n| kiwi ") == 4 and "Worst case per shield" in table


def test_speed_ratio_is_against_constant_safe_on_the_same_commands():
    def row(shield: str, speed: float, switch: int = 1) -> StressRow:
        return StressRow("kiwi", 3, shield, switch, "clean", 10, 1, 0, 0, 0, 0, 0, speed)

    rows = with_speed_ratios([row("reserve", 0.6), row("constant-safe", 0.3), row("reserve", 0.5, switch=15)])
    assert rows[0].speed_ratio == pytest.approx(2.0) and rows[1].speed_ratio == pytest.approx(1.0)
    assert rows[2].speed_ratio is None  # no constant-safe rollout with switch 15


def test_without_a_shield_kiwi_tall_slides_more_than_with_reserve():
    spec = load_robot("kiwi_tall")
    slid = {
        shield: run_rollout(RolloutTask(0, 0, spec, shield, 1, "clean", 200, 0)).sliding_steps
        for shield in ("reserve", "none")
    }
    assert slid["none"] > slid["reserve"]


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("shields", ("reserve", "resrve"), "unknown shield 'resrve'; choose one of: reserve"),
        ("steps", -5, "must be >= 1"),
        ("sensing", ("foggy",), "unknown sensing mode 'foggy'; choose one of: clean, noisy"),
        ("switch_every", (0,), "each period must be an integer >= 1"),
        ("shield_params", {"qp": {}}, "parameters for 'qp', which is not run"),
    ],
)
def test_bad_config_names_the_field(field, value, words):
    with pytest.raises(ValueError) as info:  # FieldError; the CLI's build() turns it into a ConfigError
        tiny(**{field: value})
    assert str(info.value).startswith(f"{field}: ") and words in str(info.value)


def test_bad_shield_parameter_fails_before_any_rollout():
    with pytest.raises(ConfigError, match="k_mu"):
        run_stress(tiny(shield_params={"reserve": {"k_mu": -1.0}}), progress=False)


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--shields", "reserve,resrve"], "--shields: unknown shield 'resrve'; choose one of: reserve"),
        (["--steps", "-5"], "--steps: must be >= 1"),
        (["--sensing", "clean,foggy"], "--sensing: unknown sensing mode 'foggy'"),
        (["--switch", "1,x"], "--switch: expected integers"),
        (["--robots", "kiwii"], "unknown robots preset"),
        (["--shield-param", "reserve.k_mu"], "--shield-param: expected SHIELD.KEY=VALUE"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(argv, words, capsys, tmp_path):
    assert main(["stress", *argv, "--generated", "0", "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kiwi stress: error: ") and words in lines[0]


def test_cli_unknown_shield_exits_2_in_a_subprocess(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-m", "kiwi_tools.cli", "stress", "--shields", "resrve"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env=env,
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert (
        out.stderr.strip().splitlines() == [out.stderr.strip().splitlines()[0]]
        and "unknown shield 'resrve'" in out.stderr
    )


def test_cli_small_run_writes_its_outputs(tmp_path, capsys):
    argv = ["stress", "--robots", "kiwi", "--generated", "0", "--shields", "reserve,constant-safe"]
    argv += ["--switch", "15", "--sensing", "clean", "--steps", "60", "--out", str(tmp_path)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "| kiwi " in printed and "min speed / safe" in printed
    assert (tmp_path / "results.json").is_file() and (tmp_path / "stress.png").is_file()


#: The robust shield's promise at a CI size: the presets and three generated robots, both switch and sensing modes.
PROMISE = StressConfig(
    robots=("kiwi", "kiwi_tall", "omni4"), generated=3, shields=("reserve", "constant-safe"), steps=400, workers=2
)


@pytest.fixture(scope="module")
def promise():
    return run_stress(PROMISE, progress=False)


@pytest.mark.slow
@pytest.mark.parametrize(
    "robot",
    [
        "kiwi",
        "kiwi_tall",
        "omni4",
        "rand-0-0",
        "rand-0-1",
        "rand-0-2",
    ],
)
def test_reserve_keeps_its_promise_under_aggressive_commands(promise, robot):
    rows = [r for r in promise.rows if r.shield == "reserve" and r.robot == robot]
    assert len(rows) == 4
    for r in rows:
        where = f"{r.robot}, switch {r.switch_every}, {r.sensing}"
        # Sliding away from a wall crash (crashes are the stopping guard's to prevent), at most 0.5 % of steps.
        assert r.sliding_free_steps <= 0.005 * r.steps, where
        assert r.tipovers == 0, where  # no tipover without a collision
        if (
            r.switch_every == 15
        ):  # faster than the box that never slides (switching every step: see docs/reliability.md)
            assert r.speed_ratio is not None and r.speed_ratio >= 1.05, where


def _free_sliding_steps(
    spec: RobotSpec, position: int, switch: int, sensing: str, steps: int, shield_params: dict | None = None
) -> int:
    """Steps sliding away from a collision in the PROMISE rollout of ``spec`` (reserve with ``shield_params``)."""
    gain = drive_gain_scale(spec)
    env = gym.make(
        "KiwiDrive-v0",
        robot=spec,
        shield="reserve",
        shield_params=shield_params or {},
        faults=SENSING_FAULTS[sensing],
        speed_kp=SimConfig.speed_kp * gain,
        speed_ki=SimConfig.speed_ki * gain,
        time_limit=1e9,
        max_episode_steps=steps + 1,
    )
    actions, reset = np.random.SeedSequence([PROMISE.seed, position]).spawn(2)  # as kiwi stress seeds them
    rng = np.random.default_rng(actions)
    env.reset(seed=int(reset.generate_state(1)[0]))
    free, action = 0, np.zeros(3)
    for k in range(steps):
        if k % switch == 0:
            action = rng.integers(0, 2, size=3) * 2.0 - 1.0
        _, _, terminated, truncated, info = env.step(action)
        free += bool(info["slipping"].any()) and not info["collided"]
        if terminated or truncated:
            env.reset()
    env.close()
    return free


@pytest.mark.slow
@pytest.mark.parametrize("sensing", ["clean", "noisy"])
def test_rand_0_0_keeps_the_promise_through_the_roller_drag_in_the_rows(sensing):
    """rand-0-0 (6 wheels, μ_s = μ_k, one wheel with 5 % of the weight): the drag takes ~20 % of that wheel's grip."""
    spec = random_robots(0, 1)[0]
    position = len(PROMISE.robots)  # the first generated robot, after the presets
    planned = _free_sliding_steps(spec, position, 15, sensing, PROMISE.steps)
    task = RolloutTask(
        0, position, spec, "reserve", 15, sensing, PROMISE.steps, PROMISE.seed, {}, drive_gain_scale(spec)
    )
    assert planned == run_rollout(task).sliding_free_steps  # the helper drives the rollout kiwi stress drives
    ignored = _free_sliding_steps(spec, position, 15, sensing, PROMISE.steps, {"roller_damping": 0.0})
    assert planned <= 0.005 * PROMISE.steps < ignored  # the shield that plans without the drag misses


def test_a_light_wheel_keeps_its_grip_through_the_mean_load_floor():
    """rand-123-10 (3 wheels, one carrying 22 % of the weight): actions switched every step, clean encoders.

    With the floor at 30 % of each wheel's own static load, its light wheel slid on
    0.8 % of the steps (the drives' transient past the plan); with the light wheels'
    floor at 30 % of the mean load, 0.2 % (docs/reliability.md, "Robots no test has seen").
    """
    spec = random_robots(123, 11)[10]
    steps, gain = 1500, drive_gain_scale(spec)
    rows = {
        floor: run_rollout(
            RolloutTask(0, 10, spec, "reserve", 1, "clean", steps, 123, {"load_floor": floor}, gain)
        ).sliding_free_steps
        for floor in ("mean", "static")
    }
    assert rows["mean"] <= 0.005 * steps < rows["static"], rows
    default = run_rollout(RolloutTask(0, 10, spec, "reserve", 1, "clean", steps, 123, {}, gain))
    assert default.sliding_free_steps == rows["mean"]  # the default is the mean floor
