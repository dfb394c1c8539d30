"""A policy file cannot run code: a pickle-payload zip is refused by kiwi evaluate, kiwi benchmark and
kiwi train --resume, the shipped policies load from their weights and act as their zips did, and weights
that differ from their config's SHA-256 are refused."""

from __future__ import annotations

import base64
import json
import re
import shutil
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
import cloudpickle
import torch
import yaml
from stable_baselines3 import PPO

from agents.evaluate import evaluate_model
from agents.policy_files import WEIGHTS_FILE, pickled_entries
from agents.train import TrainConfig, evaluate_policy, make_env, train
from kiwi_model.config import ConfigError, replace
from kiwi_tools.cli import main as kiwi

ROOT = Path(__file__).resolve().parents[2]
POLICIES = ROOT / "policies"
SHIPPED = ("reserve", "constant-safe", "none")
TINY = dict(n_envs=2, n_steps=256, batch_size=128, n_epochs=2, eval_freq=0, eval_episodes=1, checkpoint_freq=256)


class _Touch:
    """Unpickling this creates ``marker``: the stand-in for any code a pickle can run."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _with_payload(src: Path, dest: Path, marker: Path) -> Path:
    """``src`` (an SB3 zip) with one extra ``:serialized:`` entry in its data, whose unpickling creates ``marker``."""
    payload = base64.b64encode(cloudpickle.dumps(_Touch(marker))).decode()
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            raw = zin.read(item)
            if item.filename == "data":
                data = json.loads(raw)
                data["telemetry"] = {":type:": "<class 'dict'>", ":serialized:": payload}
                raw = json.dumps(data).encode()
            zout.writestr(item.filename, raw)
    return dest


@pytest.fixture
def evil(tmp_path: Path) -> tuple[Path, Path]:
    """A crafted policy zip (the shipped reserve policy plus a payload) alone in a folder, and its marker path."""
    marker = tmp_path / "pwned"
    folder = tmp_path / "downloaded"
    folder.mkdir()
    return _with_payload(POLICIES / "kiwi_tall-reserve" / "model.zip", folder / "model.zip", marker), marker


def _one_error_line(err: str, command: str) -> str:
    bar = re.compile(r"\d+/\d+ \[")  # progress bars (tqdm, redrawn with \r) may precede it
    lines = [ln for ln in re.split(r"[\r\n]", err) if ln.strip() and not bar.search(ln)]
    assert len(lines) == 1 and lines[0].startswith(f"kiwi {command}: error: "), err
    return lines[0]


def test_the_payload_runs_under_sb3s_own_loader(evil):
    """What the refusals below prevent: PPO.load unpickles the entry, and the policy still acts."""
    path, marker = evil
    assert "telemetry" in pickled_entries(path, "test", "MODEL")
    model = PPO.load(path, device="cpu")
    assert marker.exists()
    assert model.policy is not None


def test_kiwi_evaluate_refuses_it(evil, capsys):
    path, marker = evil
    assert kiwi(["evaluate", str(path), "--episodes", "1"]) == 2
    line = _one_error_line(capsys.readouterr().err, "evaluate")
    assert "holds pickled Python objects" in line and "telemetry" in line and "--trust-pickle" in line
    assert not marker.exists()


def test_kiwi_evaluate_trust_pickle_loads_it_with_a_warning(evil, capsys):
    path, marker = evil
    assert kiwi(["evaluate", str(path), "--episodes", "1", "--trust-pickle"]) == 0
    assert marker.exists()  # the user's explicit choice
    assert "warning: unpickling" in capsys.readouterr().err


def _bench_yaml(tmp_path: Path, agents: list[str]) -> Path:
    path = tmp_path / "bench.yaml"
    cfg = {"robots": ["kiwi_tall"], "shields": ["reserve"], "agents": agents, "directions": 2, "distances": [1.0]}
    path.write_text(yaml.safe_dump({**cfg, "obstacle_layouts": 0, "reference": False}))
    return path


@pytest.mark.parametrize("where", ["--agent", "yaml"])
def test_kiwi_benchmark_refuses_it(evil, tmp_path, capsys, where):
    path, marker = evil
    out = tmp_path / "out"
    if where == "--agent":
        argv = ["--config", str(_bench_yaml(tmp_path, ["goto"])), "--agent", f"ppo:{path}"]
    else:  # a shared benchmark YAML naming the policy, run in worker processes
        argv = ["--config", str(_bench_yaml(tmp_path, [f"ppo:{path}"])), "--workers", "2"]
    assert kiwi(["benchmark", *argv, "--out", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err, "benchmark")
    assert "agents:" in line and "holds pickled Python objects" in line and "kiwi export-policy" in line
    assert not marker.exists()
    assert not (out / "results.json").exists()


def _tiny_config(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump({**TrainConfig.load().to_dict(), **TINY}, sort_keys=False))
    return path


def _plant_checkpoint(logdir: Path, zip_path: Path, t: int = 512) -> None:
    folder = logdir / "checkpoints"
    folder.mkdir(parents=True)
    shutil.copy(zip_path, folder / f"ckpt_{t:09d}.zip")
    state = {
        "run": {"robot": "kiwi_tall", "shield": "reserve", "env": "KiwiDrive-v0"},
        "timesteps": t,
        "safety": {},
        "curve": [],
        "last_eval": 0,
        "wall_time": 1.0,
        "eval_time": 0.0,
    }
    (folder / f"ckpt_{t:09d}.json").write_text(json.dumps(state))


def test_kiwi_train_resume_refuses_it(evil, tmp_path, capsys):
    path, marker = evil
    out = tmp_path / "run"
    _plant_checkpoint(out / "logs", path)
    argv = ["--shield", "reserve", "--config", str(_tiny_config(tmp_path)), "--timesteps", "1024"]
    assert kiwi(["train", *argv, "--out", str(out), "--resume", "--no-progress"]) == 2
    line = _one_error_line(capsys.readouterr().err, "train")
    assert "--resume:" in line and "ckpt_000000512.zip holds pickled Python objects" in line
    assert not marker.exists()
    assert not (out / "model.zip").exists() and not (out / WEIGHTS_FILE).exists()  # nothing trained


def test_kiwi_train_resume_trust_pickle_loads_an_sb3_checkpoint(tmp_path, capsys):
    """An SB3 ``model.save`` checkpoint (kiwi train's old format) still resumes when trusted."""
    out = tmp_path / "run"
    _plant_checkpoint(out / "logs", POLICIES / "kiwi_tall-reserve" / "model.zip")
    cfg = replace(TrainConfig.load(), **TINY)
    rec = train(
        cfg, "reserve", timesteps=1024, out=out, resume=True, progress_bar=False, tensorboard=False, trust_pickle=True
    )
    shipped = json.loads(zipfile.ZipFile(POLICIES / "kiwi_tall-reserve" / "model.zip").read("data"))
    assert rec["timesteps"] == shipped["num_timesteps"] > 1024  # the shipped policy's count: nothing left to train
    assert "warning: unpickling" in capsys.readouterr().err


def test_a_zip_beside_safe_weights_is_never_opened(tmp_path):
    """A model.zip swapped for a crafted one changes nothing: the folder's weights load, not the zip."""
    folder = tmp_path / "kiwi_tall-reserve"
    shutil.copytree(POLICIES / "kiwi_tall-reserve", folder)
    marker = tmp_path / "pwned"
    _with_payload(POLICIES / "kiwi_tall-reserve" / "model.zip", folder / "model.zip", marker)
    r = evaluate_model(folder / "model.zip", episodes=2)
    assert not marker.exists()
    assert r["success_rate"] == evaluate_model(POLICIES / "kiwi_tall-reserve", episodes=2)["success_rate"] == 1.0


@pytest.mark.parametrize("shield", SHIPPED)
def test_shipped_policies_act_as_their_zips_did(shield):
    """Loaded from policy.safetensors, each shipped policy evaluates exactly as PPO.load of its zip (ours: trusted)."""
    folder = POLICIES / f"kiwi_tall-{shield}"
    assert pickled_entries(folder / "model.zip", "test", "MODEL")  # SB3's format, so never read by kiwi
    safe = evaluate_model(folder, episodes=5, seed=0)
    torch.set_num_threads(1)
    env = make_env("kiwi_tall", shield, "KiwiDrive-v0")
    try:
        before = evaluate_policy(PPO.load(folder / "model.zip", device="cpu"), env, 5, 0)
    finally:
        env.close()
    assert {k: safe[k] for k in before} == before


def test_tampered_weights_fail_their_sha256_check(tmp_path, capsys):
    folder = tmp_path / "kiwi_tall-reserve"
    shutil.copytree(POLICIES / "kiwi_tall-reserve", folder)
    weights = folder / WEIGHTS_FILE
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0x01  # one bit of one float
    weights.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match=r"SHA-256 [0-9a-f]{64} differs from the [0-9a-f]{64} its config.yaml"):
        evaluate_model(folder, episodes=1)
    assert kiwi(["evaluate", str(folder / "model.zip"), "--episodes", "1"]) == 2  # the zip path loads the weights
    assert "SHA-256" in _one_error_line(capsys.readouterr().err, "evaluate")
    assert kiwi(["benchmark", "--config", str(_bench_yaml(tmp_path, [f"ppo:{weights}"])), "--out", str(tmp_path)]) == 2
    assert "SHA-256" in _one_error_line(capsys.readouterr().err, "benchmark")


def _strip_weights(config: Path) -> None:
    """The config as kiwi train wrote it before policies had safe weights (no sb3_zip / weights lines)."""
    keep = [ln for ln in config.read_text().splitlines(keepends=True) if not ln.startswith(("  weights", "  sb3_zip"))]
    config.write_text("".join(keep))


def test_export_reproduces_the_shipped_files(tmp_path, capsys):
    folder = tmp_path / "kiwi_tall-reserve"
    folder.mkdir()
    for name in ("model.zip", "config.yaml"):
        shutil.copy(POLICIES / "kiwi_tall-reserve" / name, folder / name)
    _strip_weights(folder / "config.yaml")
    assert kiwi(["export-policy", str(folder / "model.zip")]) == 2  # it unpickles: only when trusted
    assert "--trust-pickle" in _one_error_line(capsys.readouterr().err, "export-policy")
    assert not (folder / WEIGHTS_FILE).exists()
    assert kiwi(["export-policy", str(folder / "model.zip"), "--trust-pickle"]) == 0
    shipped = POLICIES / "kiwi_tall-reserve"
    assert (folder / WEIGHTS_FILE).read_bytes() == (shipped / WEIGHTS_FILE).read_bytes()
    assert yaml.safe_load((folder / "config.yaml").read_text()) == yaml.safe_load((shipped / "config.yaml").read_text())


def test_export_of_an_obstacle_policy_as_an_older_kiwi_train_left_it(tmp_path):
    """What the converter meets in a folder trained before this format: model.zip and a config without weights.

    Also: the run's checkpoints hold no pickle, its model.zip is SB3's format.
    """
    out = tmp_path / "kiwi_tall-obstacles-reserve+stop"
    cfg = replace(TrainConfig.load(), **TINY)
    env_id = "KiwiDriveObstacles-v0"
    train(cfg, "reserve+stop", "kiwi_tall", env_id, 512, out=out, progress_bar=False, tensorboard=False)
    assert all(not pickled_entries(c, "test", "MODEL") for c in (out / "logs" / "checkpoints").glob("ckpt_*.zip"))
    assert pickled_entries(out / "model.zip", "test", "MODEL")
    written = (out / WEIGHTS_FILE).read_bytes()
    (out / WEIGHTS_FILE).unlink()
    _strip_weights(out / "config.yaml")
    assert kiwi(["export-policy", str(out / "model.zip"), "--trust-pickle"]) == 0
    assert (out / WEIGHTS_FILE).read_bytes() == written
    safe = evaluate_model(out, episodes=2)
    env = make_env("kiwi_tall", "reserve+stop", "KiwiDriveObstacles-v0")
    try:
        before = evaluate_policy(PPO.load(out / "model.zip", device="cpu"), env, 2, 0)
    finally:
        env.close()
    assert safe["env"] == "KiwiDriveObstacles-v0" and {k: safe[k] for k in before} == before
