"""kiwi sweep: the grid, bad input, resume after SIGINT equal to a fresh run, the Ray backend, the IQM band."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from kiwi_tools.cli import main as kiwi
from kiwi_tools.curves import iqm, iqm_band
from kiwi_tools.sweep import NONDETERMINISTIC, expand, load_sweep, run_sweep
from kiwi_tools.sweep.trials import DONE_FILE, TRAIN_OUTPUTS

ROOT = Path(__file__).resolve().parents[2]
SMOKE_NAMES = ["reserve-s0", "reserve-s1", "none-s0", "none-s1"]


def _yaml(tmp_path: Path, text: str, name: str = "grid.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _stream(out: Path) -> dict[str, dict]:
    """The records of ``sweep.jsonl`` by trial name, without the fields that depend on the machine's speed."""
    records = {}
    for line in (out / "sweep.jsonl").read_text().splitlines():
        obj = json.loads(line)
        if "record" in obj:
            records[obj["key"]] = {k: v for k, v in obj["record"].items() if k not in NONDETERMINISTIC}
    return records


def _curves(out: Path, name: str) -> list[dict]:
    points = json.loads((out / "trials" / name / "curves.json").read_text())["points"]
    return [{k: v for k, v in p.items() if k != "wall_time"} for p in points]  # wall time: the machine's speed


def test_shipped_sweeps_expand_in_a_stable_order():
    smoke = expand(load_sweep("smoke"))
    assert [t.name for t in smoke] == SMOKE_NAMES
    assert {(t.shield, t.seed, t.timesteps) for t in smoke} == {
        (s, n, 256) for s in ("reserve", "none") for n in (0, 1)
    }
    assert all(t.train["n_envs"] == 1 and t.train["torch_threads"] == 1 for t in smoke)
    default = expand(load_sweep("default"))
    assert len(default) == 15 and default[0].name == "reserve-s0" and default[-1].name == "none-s4"
    assert {t.timesteps for t in default} == {300_000} and {t.train["n_envs"] for t in default} == {8}


def test_grid_reaches_training_fields_and_nested_keys(tmp_path):
    p = _yaml(
        tmp_path,
        "base: {shield: reserve, timesteps: 512}\n"
        "grid:\n  learning_rate: [1.0e-3, 3.0e-4]\n  policy_kwargs.net_arch: [[32], [64, 64]]\n  seed: [7]\n",
    )
    trials = expand(load_sweep(p))
    assert [t.name for t in trials] == [
        "learning_rate=0.001-policy_kwargs.net_arch=32",
        "learning_rate=0.001-policy_kwargs.net_arch=64_64",
        "learning_rate=0.0003-policy_kwargs.net_arch=32",
        "learning_rate=0.0003-policy_kwargs.net_arch=64_64",
    ]
    assert trials[1].train["learning_rate"] == 1e-3 and trials[1].train["policy_kwargs"]["net_arch"] == [64, 64]
    assert trials[1].train["policy_kwargs"]["goal_features"] is True  # the rest of the mapping is kept
    assert {t.seed for t in trials} == {7} and {t.timesteps for t in trials} == {512}


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("grid: {shield: [reserve], sheild: [none]}\n", "grid.sheild"),
        ("grid: {shield: [reserve]}\nseeds: [0]\n", "seeds"),
        ("grid: {shield: [reserve, resrve]}\n", "grid.shield"),
        ("base: {shield: resrve}\ngrid: {seed: [0, 1]}\n", "base.shield"),
        ("base: {shield: reserve}\ngrid: {n_envs: [0]}\n", "n_envs"),
        ("base: {shield: reserve}\ngrid: {seed: []}\n", "grid.seed"),
        ("base: {shield: reserve}\ngrid: {seed: [1, 1]}\n", "grid.seed"),
        ("base: {shield: reserve, seed: 0}\ngrid: {seed: [1]}\n", "grid.seed"),
        ("base: {shield: reserve}\ngrid: {policy_kwargs.widths: [[8]]}\n", "policy_kwargs.widths"),
    ],
)
def test_a_bad_sweep_file_is_one_line_and_exit_2_with_nothing_written(tmp_path, capsys, text, field):
    out = tmp_path / "out"
    assert kiwi(["sweep", str(_yaml(tmp_path, text)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("kiwi sweep: error:") and field in err[0], err
    assert not out.exists()


def test_unknown_backend_and_workers_are_refused_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "out"
    for flags, name in ((["--backend", "dask"], "--backend"), (["--workers", "0"], "--workers")):
        assert kiwi(["sweep", "smoke", "--out", str(out), *flags]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and name in err[0] and "local, ray" * (name == "--backend") in err[0], err
    assert not out.exists()


def test_a_sweep_in_out_is_neither_overwritten_nor_resumed_with_another_grid(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    header = {"stream": "kiwi sweep", "schema": 1, "config_sha256": "0" * 64, "tasks": 4}
    (out / "sweep.jsonl").write_text(json.dumps(header) + "\n")
    before = sorted(p.name for p in out.iterdir())
    for flags, words in (([], "already holds a sweep; --resume continues it"), (["--resume"], "another config")):
        assert kiwi(["sweep", "smoke", "--out", str(out), *flags]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert (out / "sweep.jsonl").read_text() == json.dumps(header) + "\n"
    assert sorted(p.name for p in out.iterdir() if p.name != ".lock") == before


def test_help_names_the_outputs_in_plain_text(capsys):
    with pytest.raises(SystemExit) as exc:
        kiwi(["sweep", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "``" not in text and ":class:" not in text
    assert all(word in text for word in ("sweep.jsonl", "summary.csv", "trial.json", "--resume", "--backend"))


def test_iqm_and_its_bootstrap_band():
    assert iqm(np.array([1.0, 2.0, 3.0, 4.0])) == 2.5  # n = 4: one value cut at each end
    assert iqm(np.array([0.0, 1, 2, 3, 4, 5, 6, 100])) == 3.5  # the outlier does not move it
    assert math.isnan(iqm(np.array([math.nan, math.nan])))
    rng = np.random.default_rng(1)
    ys = np.column_stack([rng.normal(0.5, 0.2, 10), np.full(10, 0.3), np.full(10, math.nan)])
    mid, lo, hi = iqm_band(ys)
    assert lo[0] < mid[0] < hi[0] and hi[0] - lo[0] < 0.5
    assert lo[1] == mid[1] == hi[1] == pytest.approx(0.3)  # every seed equal: no width
    assert np.isnan([mid[2], lo[2], hi[2]]).all()
    again = iqm_band(ys)
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip((mid, lo, hi), again, strict=True))


def _interrupt_after_first_trial(out: Path) -> tuple[int, str]:
    """``kiwi sweep smoke`` in a subprocess, sent SIGINT once its first trial's done marker exists."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "kiwi_tools.cli", "sweep", "smoke", "--out", str(out)]
    proc = subprocess.Popen(
        cmd,
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # not an inherited SIG_IGN (`make test &`)
    )
    marker = out / "trials" / SMOKE_NAMES[0] / DONE_FILE
    deadline = time.monotonic() + 600  # a guard against a hang, not a timing
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert proc.poll() is None, f"the sweep ended before it could be interrupted: {proc.communicate()}"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    return proc.returncode, err


@pytest.mark.slow
def test_sweep_resumed_after_sigint_skips_finished_trials_and_equals_a_fresh_run(tmp_path, capsys):
    fresh = tmp_path / "fresh"
    result = run_sweep(load_sweep("smoke"), fresh)
    assert [r["trial"] for r in result.records] == SMOKE_NAMES
    for name in SMOKE_NAMES:  # what kiwi train writes, then the done marker
        assert all((fresh / "trials" / name / f).is_file() for f in (*TRAIN_OUTPUTS, DONE_FILE)), name
    with open(fresh / "summary.csv") as fh:
        assert [row["trial"] for row in csv.DictReader(fh)] == SMOKE_NAMES
    assert (fresh / "curves.png").stat().st_size > 0
    assert {r["tipovers"] for r in result.records if r["shield"] == "reserve"} == {0}
    capsys.readouterr()

    out = tmp_path / "interrupted"
    code, err = _interrupt_after_first_trial(out)
    assert code == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kiwi sweep: interrupted;") and "--resume" in lines[0], err
    finished = [n for n in SMOKE_NAMES if (out / "trials" / n / DONE_FILE).is_file()]
    assert SMOKE_NAMES[0] in finished and len(finished) < len(SMOKE_NAMES), "SIGINT came after the sweep ended"
    stamps = {
        n: [(out / "trials" / n / f).stat().st_mtime_ns for f in (DONE_FILE, "policy.safetensors")] for n in finished
    }

    assert kiwi(["sweep", "smoke", "--out", str(out), "--resume"]) == 0
    printed = capsys.readouterr().out
    assert f"{len(finished)} finished already, {len(SMOKE_NAMES) - len(finished)} to run" in printed
    for n in finished:  # not trained again: its files are the ones the interrupted run wrote
        assert [(out / "trials" / n / f).stat().st_mtime_ns for f in (DONE_FILE, "policy.safetensors")] == stamps[n]
    assert _stream(out) == _stream(fresh)  # weights' SHA-256 included
    assert all(_curves(out, n) == _curves(fresh, n) for n in SMOKE_NAMES)
    lines = (out / "sweep.jsonl").read_text().splitlines()
    assert len(lines) == 1 + len(SMOKE_NAMES) + 1 and json.loads(lines[-1]) == {"finished": len(SMOKE_NAMES)}


@pytest.mark.slow
def test_ray_backend_gives_the_records_of_the_local_one(tmp_path):
    ray = pytest.importorskip("ray")
    sweep = load_sweep(
        _yaml(tmp_path, (ROOT / "configs/sweep/smoke.yaml").read_text().replace("seed: [0, 1]", "seed: [0]"))
    )
    run_sweep(sweep, tmp_path / "local")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    try:
        result = run_sweep(sweep, tmp_path / "ray", backend="ray", workers=2)
    finally:
        ray.shutdown()
    assert [r["trial"] for r in result.records] == ["reserve", "none"]
    assert _stream(tmp_path / "ray") == _stream(tmp_path / "local")
