"""``kiwi limits --nav2``: paste-able velocity_smoother blocks that come back as the same box and the same episodes."""

from __future__ import annotations

import json

import pytest
import yaml

from kiwi_model import load_robot
from kiwi_model.config import parse_yaml
from kiwi_tools.cli import main
from shields import datasheet_box, read_nav2, safe_box
from shields.nav2 import parse_nav2


def test_nav2_prints_one_block_per_box_in_nav2_signs(capsys):
    assert main(["limits", "--robot", "kiwi_tall", "--nav2"]) == 0
    out = capsys.readouterr().out
    docs = out.split("---\n")
    assert len(docs) == 2 and "Top speed" not in out  # the blocks alone: nothing else to cut away
    spec = load_robot("kiwi_tall")
    boxes = (("constant-safe", safe_box(spec)), ("constant-datasheet", datasheet_box(spec)))
    for doc, (name, box) in zip(docs, boxes, strict=True):
        assert doc.splitlines()[0].startswith(f"# kiwi_tall: the {name} box")
        params = yaml.safe_load(doc)["velocity_smoother"]["ros__parameters"]  # a YAML 1.1 reader agrees
        assert all(v < 0 for v in params["max_decel"]) and all(v < 0 for v in params["min_velocity"])
        assert parse_nav2(parse_yaml(doc, name), name).box == box  # exact floats


def test_nav2_out_writes_a_file_per_box(tmp_path, capsys):
    assert main(["limits", "--robot", "kiwi", "--nav2-out", str(tmp_path)]) == 0
    spec = load_robot("kiwi")
    assert read_nav2(tmp_path / "kiwi-constant-safe.yaml").box == safe_box(spec)
    assert read_nav2(tmp_path / "kiwi-constant-datasheet.yaml").box == datasheet_box(spec)
    assert f"wrote {tmp_path / 'kiwi-constant-safe.yaml'}" in capsys.readouterr().out
    (tmp_path / "file").write_text("")
    assert main(["limits", "--robot", "kiwi", "--nav2-out", str(tmp_path / "file")]) == 2


@pytest.mark.slow
def test_nav2_block_round_trip_through_the_benchmark(tmp_path, capsys):
    """The printed safe block, given back as ``--shield nav2:FILE``, drives the same episodes as constant-safe."""
    main(["limits", "--robot", "kiwi_tall", "--nav2-out", str(tmp_path)])
    block = tmp_path / "kiwi_tall-constant-safe.yaml"
    out = tmp_path / "bench"
    args = ["benchmark", "--robot", "kiwi_tall", "--agent", "goto", "--quick", "--no-reference", "--out", str(out)]
    assert main([*args, "--shield", "constant-safe", "--shield", f"nav2:{block}"]) == 0
    episodes = json.loads((out / "results.json").read_text())["episodes"]
    by_shield: dict[str, list[dict]] = {}
    for e in episodes:
        by_shield.setdefault(e.pop("shield"), []).append(e)
    assert set(by_shield) == {"constant-safe", "nav2:kiwi_tall-constant-safe"}
    assert len(by_shield["constant-safe"]) == 18
    assert by_shield["constant-safe"] == by_shield["nav2:kiwi_tall-constant-safe"]
    assert "nav2:kiwi_tall-constant-safe" in capsys.readouterr().out


def test_benchmark_names_a_bad_nav2_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("velocity_smoother:\n  ros__parameters:\n    max_decel: [2.5, 2.5, 3.2]\n")
    assert main(["benchmark", "--robot", "kiwi", "--shield", f"nav2:{bad}", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "max_velocity: missing" in err and "Traceback" not in err


def test_benchmark_and_stress_configs_take_nav2_names(tmp_path):
    from kiwi_model.config import ConfigError
    from kiwi_tools.benchmark import BenchmarkConfig
    from kiwi_tools.stress.config import StressConfig

    main(["limits", "--robot", "kiwi", "--nav2-out", str(tmp_path / "a")])
    main(["limits", "--robot", "kiwi", "--nav2-out", str(tmp_path / "b")])
    safe_a, safe_b = tmp_path / "a" / "kiwi-constant-safe.yaml", tmp_path / "b" / "kiwi-constant-safe.yaml"
    cfg_file = tmp_path / "bench.yaml"
    cfg_file.write_text(f"robots: [kiwi]\nshields: [reserve, 'nav2:{safe_a}+stop']\n")
    assert BenchmarkConfig.load(cfg_file).shields == ("reserve", f"nav2:{safe_a}+stop")
    with pytest.raises(ConfigError, match="two shields share a results label"):
        BenchmarkConfig.load(cfg_file, shields=[f"nav2:{safe_a}", f"nav2:{safe_b}"])
    assert StressConfig(shields=(f"nav2:{safe_a}",)).shields == (f"nav2:{safe_a}",)
    with pytest.raises(ConfigError, match=r"nope.yaml: file not found"):
        BenchmarkConfig.load(cfg_file, shields=[f"nav2:{tmp_path}/nope.yaml"])
