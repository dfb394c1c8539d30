"""kiwi perf at a tiny size: it runs, prints every row, its ratios are finite, a missing peer is said plainly.

No wall-clock assertions: speed is measured and reported, never asserted.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from kiwi_tools import cli, perf
from kiwi_tools.perf import PEER_MISSING, PerfConfig, format_table, measure
from kiwi_tools.perf import cli as perf_cli

TINY = PerfConfig(
    env_steps=20,
    repeats=1,
    batches=(10,),
    shield_calls=30,
    qp_calls=5,
    sim_steps=5,
    share_steps=20,
    timing_repeats=1,
    cold_repeats=1,
    cold_compile=False,
    ppo_steps=64,
)
PEER = Path(__file__).resolve().parents[2] / ".venv-peer" / "bin" / "python"


@pytest.fixture(scope="module")
def tiny_result():
    return measure(TINY, peer_python="/nonexistent/python")


def test_every_measurement_is_a_row(tiny_result):
    keys = [r.key for r in tiny_result.rows]
    assert len(keys) == len(set(keys))
    expected = [f"env.KiwiDrive-v0.{s}" for s in perf.SHIELDS]
    expected += [f"ratio.KiwiDrive-v0.{s}_vs_reserve" for s in perf.SHIELDS[1:]]
    expected += [
        "env.KiwiDriveObstacles-v0.reserve",
        "env.KiwiDriveObstacles-v0.reserve+stop",
        "env.CartPole-v1",
        "peer.PushT-v0",
        "ratio.env_vs_peer",
        "ratio.obstacles_vs_peer",
        "ratio.obstacles_default_vs_peer",
        "shield.acceleration_reserve.1",
        "shield.reserve.1",
        "shield.reserve.1.random",
        "shield.none.1",
        "shield.constant-safe.1",
        "shield.constant-datasheet.1",
        "shield.acceleration_reserve.10",
        "shield.reserve.10",
        "qp.1",
        "ratio.qp_vs_reserve",
        "sim.control_step",
        "sim.substep",
        "share.shield",
        "share.sim",
        "share.rest",
        "cold.compiled",
        "cold.reference",
        "train.ppo_learn",
        "train.env_share",
    ]
    assert keys == expected


def test_table_prints_every_row_and_values_are_finite(tiny_result):
    table = format_table(tiny_result)
    for row in tiny_result.rows:
        assert row.what in table
        if row.key.startswith("peer.") or row.key.endswith("_vs_peer"):
            continue
        assert row.value is not None and math.isfinite(row.value) and row.value > 0, row
    assert 0 < tiny_result.get("ratio.qp_vs_reserve").value < math.inf
    shares = [tiny_result.get(k).value for k in ("share.shield", "share.sim", "train.env_share")]
    assert all(0 < s < 100 for s in shares)


def test_goals_stand_beside_the_figures(tiny_result):
    """Each goal of the performance work has its row, and the table says met or missed from the figure."""
    goals = {
        "env.KiwiDrive-v0.reserve": "≥ 25,000",
        "ratio.env_vs_peer": "≥ 6",
        "ratio.obstacles_vs_peer": "≥ 4",
        "ratio.obstacles_default_vs_peer": "≥ 4",
        "ratio.KiwiDrive-v0.none_vs_reserve": "≥ 0.9",
        "shield.reserve.1": "≤ 5",
        "ratio.qp_vs_reserve": "≥ 50",
    }
    for key, target in goals.items():
        assert tiny_result.get(key).target == target, key
    row = tiny_result.get("shield.reserve.1")
    assert row.met is (row.value <= 5.0)
    assert tiny_result.get("ratio.KiwiDrive-v0.qp_vs_reserve").target == ""  # the QP peer is slower by design
    lines = format_table(tiny_result).splitlines()
    line = next(x for x in lines if "| ReserveShield.filter, 1 robot |" in x)
    assert ("| met |" if row.met else "| missed |") in line
    assert "issue" not in format_table(tiny_result).lower()


def test_cold_start_runs_fresh_interpreters(tiny_result):
    for key in ("cold.compiled", "cold.reference"):
        row = tiny_result.get(key)
        assert row.value > 0 and "import" in row.note and "first step" in row.note, row


def test_missing_peer_is_said_plainly(tiny_result):
    peer, ratio = tiny_result.get("peer.PushT-v0"), tiny_result.get("ratio.env_vs_peer")
    assert peer.value is None and peer.note == PEER_MISSING
    assert ratio.value is None and ratio.met is None and ratio.note == PEER_MISSING
    assert PEER_MISSING in format_table(tiny_result)
    doc = json.loads(json.dumps(tiny_result.to_json()))
    assert any(r["note"] == PEER_MISSING for r in doc["rows"])


def test_measured_on_one_core(tiny_result):
    cores = tiny_result.meta["cores"]
    if sys.platform.startswith("linux"):
        assert isinstance(cores["pinned"], int) and cores["pinned"] in cores["affinity_before"]


@pytest.mark.skipif(not PEER.is_file(), reason="no peer venv (make peer-venv)")
def test_peer_runs_in_its_own_interpreter():
    rows = perf.peer_rows(TINY, PEER)
    assert rows[0].value is not None and rows[0].value > 0, rows[0].note
    assert "gym-pusht 0.1.8" in rows[0].note
    assert math.isfinite(rows[1].value)


def test_cli_writes_table_and_json(tiny_result, tmp_path, monkeypatch, capsys):
    seen = {}

    def fake_measure(cfg, peer_python=None, log=None):
        seen.update(cfg=cfg, peer=peer_python)
        return tiny_result

    monkeypatch.setattr(perf_cli, "measure", fake_measure)  # the name the subcommand calls
    code = cli.main(["perf", "--quick", "--out", str(tmp_path), "--peer-python", str(tmp_path / "missing")])
    assert code == 0
    assert seen["cfg"] == PerfConfig.quick() and seen["cfg"].batches == (100, 10_000)
    assert seen["peer"] == str(tmp_path / "missing")
    out = capsys.readouterr().out
    assert "| env | KiwiDrive-v0, shield reserve |" in out and PEER_MISSING in out
    doc = json.loads((tmp_path / "perf.json").read_text())
    assert doc["config"]["env_steps"] == TINY.env_steps
    assert {r["key"] for r in doc["rows"]} >= {"shield.reserve.1", "qp.1", "sim.substep"}


def test_one_section_alone_gives_the_same_rows_as_the_full_run(tiny_result):
    """benchmarks/bench_reserve.py runs the shield section alone: the same rows, nothing else."""
    alone = measure(TINY, peer_python="/nonexistent/python", sections=("shields",))
    assert [r.key for r in alone.rows] == [r.key for r in tiny_result.rows if r.section == "shield"]
    assert list(alone.meta["seconds"]) == ["shields"]
    with pytest.raises(ValueError, match=r"unknown perf section.*'shield'.*choose from: envs"):
        measure(TINY, sections=("shield",))


def test_envs_run_in_rounds_and_a_ratio_is_taken_within_each_round():
    calls = []
    runs = {name: (lambda name=name: calls.append(name) or 1.0) for name in ("a", "b", "peer")}
    values = perf.envs.in_rounds(runs, 3)
    assert calls == ["a", "b", "peer"] * 3 and values == {"a": [1.0] * 3, "b": [1.0] * 3, "peer": [1.0] * 3}
    # A machine slowing down over the run slows both alike within a round: the ratio stays 2.
    assert perf.envs.round_ratio([10.0, 6.0, 2.0], [5.0, 3.0, 1.0]) == 2.0
    assert perf.envs.round_ratio([10.0, None], [5.0, 2.0]) is None
    assert perf.envs.round_ratio([10.0], [0.0]) is None


def _fake_peer(tmp_path, body):
    """An executable standing in for the peer interpreter (it ignores ``-c SCRIPT``)."""
    path = tmp_path / "python"
    path.write_text("#!/bin/sh\n" + body)
    path.chmod(0o755)
    return path


HEADER = """echo 'pygame 2.6.1 (SDL 2.28.4, Python 3.11.7)'
echo 'Hello from the pygame community.'
echo '{"versions": {"gym-pusht": "0.1.8", "pymunk": "6.11.1", "gymnasium": "1.4.0"}, "python": "3.11.7"}'
"""


@pytest.mark.skipif(sys.platform == "win32", reason="a shell script stands in for the peer")
def test_the_peer_runs_in_rounds_with_our_envs_and_its_greeting_is_skipped(tmp_path):
    peer = _fake_peer(tmp_path, HEADER + "while read line; do echo '{\"rate\": 1000.0}'; done\n")
    rows = {r.key: r for r in perf.peer_rows(TINY, peer)}
    assert rows["peer.PushT-v0"].value == 1000.0 and "gym-pusht 0.1.8" in rows["peer.PushT-v0"].note
    for key in ("ratio.env_vs_peer", "ratio.obstacles_vs_peer", "ratio.obstacles_default_vs_peer"):
        assert math.isfinite(rows[key].value) and rows[key].value > 0, key
        assert rows[key].note == "median of the rounds' ratios"


@pytest.mark.skipif(sys.platform == "win32", reason="a shell script stands in for the peer")
def test_a_peer_that_dies_mid_run_is_said_with_its_last_error_line(tmp_path):
    peer = _fake_peer(tmp_path, HEADER + "read line\necho 'ImportError: no gym_pusht' >&2\nexit 3\n")
    rate, note = perf.peer_rate(peer, 10, 2)
    assert rate is None and note == f"{PEER_MISSING}: ImportError: no gym_pusht"
    rows = {r.key: r for r in perf.peer_rows(TINY, peer)}
    assert rows["peer.PushT-v0"].value is None and rows["ratio.env_vs_peer"].note == PEER_MISSING


def test_a_stopwatch_costs_what_its_breakdown_takes_out():
    """stopwatch_cost: both parts finite, not negative, far below a step; a watch passes its call's value through."""
    from kiwi_tools.perf.timing import Stopwatch, stopwatch_cost

    added, inside = stopwatch_cost(5_000)
    assert inside >= 0.0 and added >= 0.0
    assert math.isfinite(added + inside) and added + inside < 50e-6
    watch = Stopwatch(lambda x: 2 * x)
    assert watch(7) == 14 and watch.total >= 0.0


def _benchmark_script(name: str):
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"bench_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_shield_envs_script_prints_every_shield_against_the_reserve_env(capsys):
    script = _benchmark_script("shield_envs")
    assert script.main(["--rounds", "2", "--steps", "40", "--shields", "none,constant-safe"]) == 0
    out = capsys.readouterr().out
    assert "2 rounds of 40 steps" in out
    for shield in ("reserve", "none", "constant-safe"):
        assert f"| {shield} |" in out
    with pytest.raises(SystemExit):
        script.main(["--rounds", "0"])


def test_the_substep_kernel_script_times_recorded_periods(capsys, monkeypatch):
    pytest.importorskip("numba")
    script = _benchmark_script("substep_kernel")
    with monkeypatch.context() as m:  # the Python loops never run the kernel: refused, not recorded for ever
        m.setenv("KIWI_KERNELS", "reference")
        with pytest.raises(SystemExit, match="times the compiled kernel"):
            script.record("kiwi_tall", "none", 5)
    monkeypatch.setenv("KIWI_KERNELS", "numba")
    sim, periods = script.record("kiwi_tall", "none", 25)
    assert len(periods) == 25 and all(kf.shape == sim._kf.shape for kf, _ in periods)
    # The kernel never writes its inputs: a recorded period runs again to the same floats.
    run = script._runner(script.substeps_numba, sim)
    kf, ki = periods[3]
    first, again = (kf.copy(), ki.copy()), (kf.copy(), ki.copy())
    assert run(*first) == run(*again) and np.array_equal(first[0], again[0], equal_nan=True)
    assert script.main(["--periods", "20", "--rounds", "1"]) == 0
    assert "µs a period" in capsys.readouterr().out
