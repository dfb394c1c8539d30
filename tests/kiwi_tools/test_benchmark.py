"""kiwi benchmark at a tiny size: it runs, writes its outputs, and its numbers hang together."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from kiwi_model import ConfigError
from kiwi_tools.benchmark import RECORD_FIELDS, BenchmarkConfig, format_table, run_benchmark, tasks_for, write_outputs

ROOT = Path(__file__).resolve().parents[2]


def small_config(**over):
    base = dict(
        robots=["kiwi_tall"],
        shields=["reserve", "constant-safe"],
        agents=["goto"],
        directions=4,
        distances=[1.0],
        obstacle_layouts=1,
        trace_scenario=[180.0, 1.0],
    )
    base.update(over)
    return BenchmarkConfig.load(None, **base)


def test_suite_layout_is_symmetric_about_centre():
    cfg = small_config()
    tasks = tasks_for(cfg)
    opens = [t for t in tasks if t.suite == "open"]
    assert len(opens) == 2 * 4 and len(tasks) == 2 * 5
    for t in opens:
        assert t.start[0] == pytest.approx(-t.goal[0]) and t.start[1] == pytest.approx(-t.goal[1])
        assert math.hypot(t.goal[0] - t.start[0], t.goal[1] - t.start[1]) == pytest.approx(1.0)
        assert t.start[2] == 0.0


def test_small_benchmark_outputs(tmp_path):
    cfg = small_config()
    records, rows = run_benchmark(cfg, progress=False)
    write_outputs(tmp_path, cfg, records, rows)
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["schema"] == 1 and len(doc["episodes"]) == len(records) == 10
    assert set(doc["episodes"][0]) == set(RECORD_FIELDS)
    for r in records:
        if r["suite"] == "open":
            assert r["reference_time"] > 0
            if r["success"]:
                assert r["ratio_to_reference"] >= 1.0 - 1e-6  # nobody beats the physical optimum
    res = [r for r in records if r["shield"] == "reserve"]
    assert all(r["success"] and r["slip_steps"] == 0 and not r["tipped"] for r in res)
    with (tmp_path / "summary.csv").open() as f:
        assert len(list(csv.DictReader(f))) == len(rows)
    for png in ("time_to_goal.png", "direction.png", "trajectories.png", "reserves.png"):
        assert (tmp_path / png).stat().st_size > 10_000
    text = format_table(rows)
    assert "reserve" in text and "constant-safe" in text
    # Drawn side by side in two processes, the figures are the same files, and the paths come in the same order.
    from kiwi_tools.benchmark.outputs import PLOT_ALL
    from kiwi_tools.benchmark.plots import plot_all
    from kiwi_tools.benchmark.results import traces_of
    from kiwi_tools.warm_call import WarmCall

    serial, forked, warm = tmp_path / "serial", tmp_path / "forked", tmp_path / "warm"
    serial.mkdir(), forked.mkdir(), warm.mkdir()
    one = plot_all(serial, records, traces_of(records), workers=1)
    two = plot_all(forked, records, traces_of(records), workers=2)
    # kiwi benchmark --workers 2: drawn by the process that imported matplotlib during the run.
    with WarmCall(*PLOT_ALL) as figures:
        assert figures.forked
        three = figures.call(warm, records, traces_of(records), workers=2)
    names = ["time_to_goal.png", "direction.png", "trajectories.png", "reserves.png"]
    assert [p.name for p in one] == [p.name for p in two] == [p.name for p in three] == names
    for a, b, c in zip(one, two, three, strict=True):
        assert a.read_bytes() == b.read_bytes() == c.read_bytes(), a.name


def test_any_robot_yaml_works(tmp_path):
    src = yaml.safe_load(Path("configs/robots/kiwi.yaml").read_text())
    src["mass"] = 15.0
    src["cog_height"] = 0.18
    p = tmp_path / "custom_bot.yaml"
    p.write_text(yaml.safe_dump(src))
    cfg = small_config(robots=[str(p)], shields=["reserve"], directions=2, obstacle_layouts=0, reference=False)
    records, _ = run_benchmark(cfg, progress=False)
    assert [r["robot"] for r in records] == ["custom_bot", "custom_bot"]
    assert all(r["success"] for r in records)


def test_bad_benchmark_config(tmp_path):
    p = tmp_path / "b.yaml"
    p.write_text("robots: [kiwi]\nshieldz: [reserve]\n")
    with pytest.raises(ConfigError, match="shieldz: unknown key"):
        BenchmarkConfig.load(p)
    with pytest.raises(ConfigError, match="unknown shield 'resrve'"):
        small_config(shields=["resrve"])
    with pytest.raises(ConfigError, match="file not found"):
        BenchmarkConfig.load(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match=r"faults\.x\.encoder_nois"):
        small_config(faults={"x": {"encoder_nois": 1.0}})


def test_cli_quick_run(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "kiwi_tools.cli",
            "benchmark",
            "--robot",
            "kiwi",
            "--shield",
            "reserve",
            "--quick",
            "--no-reference",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "episodes in" in out.stdout and (tmp_path / "results.json").exists()
    bad = subprocess.run(
        [sys.executable, "-m", "kiwi_tools.cli", "benchmark", "--robot", "nosuch"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "choose one of" in bad.stderr and "Traceback" not in bad.stderr


def test_ppo_agent_runs_with_the_robot_and_shield_it_was_trained_with(tmp_path):
    policy = tmp_path / "kiwi_tall-reserve" / "model.zip"
    policy.parent.mkdir()
    policy.write_bytes(b"")  # only its config.yaml is read when the tasks are laid out
    (policy.parent / "config.yaml").write_text("run: {shield: reserve, robot: kiwi_tall, env: KiwiDrive-v0, seed: 1}\n")
    agent = f"ppo:{policy}"
    cfg = small_config(robots=["kiwi", "kiwi_tall"], agents=["goto", agent])
    tasks = tasks_for(cfg)
    ppo = [t for t in tasks if t.agent == agent]
    assert ppo and {(t.robot, t.shield, t.suite) for t in ppo} == {("kiwi_tall", "reserve", "open")}
    assert len(ppo) == 4  # the open scenarios only: the policy has no range sensors
    # without a config.yaml beside it, a policy runs with every robot and shield
    (policy.parent / "config.yaml").unlink()
    assert {(t.robot, t.shield) for t in tasks_for(cfg) if t.agent == agent} == {
        (r, s) for r in ("kiwi", "kiwi_tall") for s in ("reserve", "constant-safe")
    }


def test_agent_labels_are_short():
    from kiwi_tools.benchmark import agent_label

    assert agent_label("goto") == "goto"
    assert agent_label("ppo:policies/kiwi_tall-reserve/model.zip") == "ppo:kiwi_tall-reserve"
    assert agent_label("ppo:/x/my_policy.zip") == "ppo:my_policy"


def test_table_columns_fit_long_names():
    row = dict(
        fault="none", margins="default", robot="a_robot_with_a_long_name", suite="open", agent="goto",
        shield="nav2:kiwi_tall-constant-datasheet", episodes=2, success_rate=1.0, median_ttg=1.0, mean_ttg=1.0,
        mean_ratio=None, slip_steps=0, slip_episodes=0, tipovers=0, collisions=0, mean_odometry_error=0.0,
    )  # fmt: skip
    lines = format_table([row, dict(row, robot="kiwi", shield="reserve")]).splitlines()
    assert len({len(line) for line in lines}) == 1  # every row as wide as the header: the columns line up
    assert lines[2].index(" 2 ") == lines[3].index(" 2 ")


def test_shield_params_reach_their_shield_only():
    cfg = small_config(
        shields=["reserve+stop", "reserve+stop-const"], shield_params={"reserve+stop-const": {"stop_decel": 0.35}}
    )
    params = {t.shield: t.shield_params for t in tasks_for(cfg)}
    assert params == {"reserve+stop": {}, "reserve+stop-const": {"stop_decel": 0.35}}
    shipped = BenchmarkConfig.load(ROOT / "configs/benchmark/stop_guard_tuned.yaml")
    assert shipped.shield_params == {"reserve+stop-const": {"stop_decel": 0.35}}
    saturation = BenchmarkConfig.load(ROOT / "configs/benchmark/saturation_axis.yaml")
    (task,) = {t.shield_params["saturation"] for t in tasks_for(saturation)}
    assert task == "axis"


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"reserve+stop": {"stop_decel": 1.0}}, "shield_params.reserve+stop: only the constant model"),
        ({"constant-safe": {}}, "'constant-safe' is not among shields"),
        ({"reserve+stop-const": 3}, "expected a mapping of parameters"),
        ({"reserve+stop-const": {"stop_rays": 0}}, "shield_params.reserve+stop-const"),
    ],
)
def test_bad_shield_params_are_refused(params, message):
    with pytest.raises(ConfigError, match=message.replace("+", r"\+").replace(".", r"\.")):
        small_config(shields=["reserve+stop", "reserve+stop-const"], shield_params=params)
