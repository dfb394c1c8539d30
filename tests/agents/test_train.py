"""kiwi train / kiwi evaluate / kiwi curves: smoke training, determinism, resume, shipped policies."""

from __future__ import annotations

import glob
import json
import math
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO

from agents.evaluate import evaluate_model
from agents.train import TrainConfig, latest_checkpoint, load_train_config, train
from kiwi_model.config import ConfigError, replace
from kiwi_tools.cli import main as kiwi

ROOT = Path(__file__).resolve().parents[2]
POLICIES = ROOT / "policies"
SHIPPED = ("reserve", "constant-safe", "none")

#: a few thousand steps: 2 envs x 256 steps per update, so losses are logged after every update but the last
TINY = dict(n_envs=2, n_steps=256, batch_size=128, n_epochs=2, eval_freq=1536, eval_episodes=1, checkpoint_freq=1536)


def tiny(**changes) -> TrainConfig:
    return replace(TrainConfig.load(), **{**TINY, **changes})


def _tb_scalars(logdir: Path) -> dict[str, list[float]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    (events,) = glob.glob(str(logdir / "tb" / "*" / "events.*"))
    ea = EventAccumulator(events)
    ea.Reload()
    return {tag: [e.value for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    record = train(tiny(), "reserve", timesteps=3072, seed=3, out=out, progress_bar=False)
    return out, record


def test_smoke_training_writes_everything(smoke):
    out, record = smoke
    for name in ("model.zip", "config.yaml", "safety_record.json", "curves.json"):
        assert (out / name).is_file(), name
    saved = json.loads((out / "safety_record.json").read_text())
    assert saved == record
    assert saved["timesteps"] == 3072 and saved["training"]["timesteps"] == 3072
    assert saved["training"]["tipovers"] == 0  # the reserve shield never tips
    assert saved["steps_per_s"] > 0
    points = json.loads((out / "curves.json").read_text())["points"]
    assert [p["timesteps"] for p in points] == [1536, 3072]
    cum = [p["cumulative_violations"] for p in points]
    assert cum == sorted(cum)


def test_smoke_losses_finite_and_safety_logged(smoke):
    out, _ = smoke
    scalars = _tb_scalars(out / "logs")
    for tag in ("train/loss", "train/value_loss", "train/policy_gradient_loss"):
        assert scalars[tag] and all(math.isfinite(v) for v in scalars[tag]), tag
    assert "safety/cumulative_slip_steps" in scalars and "safety/cumulative_tipovers" in scalars
    assert "eval/success_rate" in scalars


def test_saved_model_loads_and_acts(smoke):
    out, _ = smoke
    import gymnasium as gym

    model = PPO.load(out / "model.zip", device="cpu")
    env = gym.make("kiwi_env:KiwiDrive-v0", robot="kiwi_tall", shield="reserve")
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (3,) and all(math.isfinite(a) for a in action)
    assert all(torch.isfinite(p).all() for p in model.policy.parameters())
    env.step(action)


def test_saved_model_names_goal_features_by_its_stable_path(smoke):
    """The shipped policies pickle agents.train.GoalFeatures: new models keep that reference, to the one class."""
    import zipfile

    import agents.train
    from agents.train.features import goal_features_class

    out, _ = smoke
    data = json.loads(zipfile.ZipFile(out / "model.zip").read("data"))
    assert data["policy_kwargs"]["features_extractor_class"] == "<class 'agents.train.GoalFeatures'>"
    model = PPO.load(out / "model.zip", device="cpu")
    assert model.policy_kwargs["features_extractor_class"] is agents.train.GoalFeatures is goal_features_class()


def test_same_seed_same_weights(tmp_path):
    torch.set_num_threads(1)
    cfg = tiny(eval_freq=0, eval_episodes=1, checkpoint_freq=0)
    weights = []
    for run in ("a", "b", "c"):
        seed = 7 if run != "c" else 8
        train(cfg, "none", timesteps=1024, seed=seed, out=tmp_path / run, progress_bar=False, tensorboard=False)
        weights.append(PPO.load(tmp_path / run / "model.zip", device="cpu").policy.state_dict())
    a, b, c = weights
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)  # and the seed matters


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    cfg = tiny(eval_freq=512, eval_episodes=1, checkpoint_freq=512)
    train(cfg, "reserve", timesteps=1024, seed=1, out=tmp_path, progress_bar=False, tensorboard=False)
    ckpt = latest_checkpoint(tmp_path / "logs")
    assert ckpt is not None and ckpt.name == "ckpt_000001024.zip"
    rec = train(cfg, "reserve", timesteps=2048, seed=1, out=tmp_path, resume=True, progress_bar=False)
    assert rec["timesteps"] == 2048 and rec["training"]["timesteps"] == 2048
    assert PPO.load(tmp_path / "model.zip").num_timesteps == 2048
    points = json.loads((tmp_path / "curves.json").read_text())["points"]
    assert [p["timesteps"] for p in points] == [512, 1024, 1536, 2048]


def test_config_refuses_unknown_keys_naming_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("n_envs: 2\nlearning_rat: 0.001\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: learning_rat: unknown key"):
        load_train_config(bad)
    bad.write_text("reward: {sucess: 3.0}\n")
    with pytest.raises(ConfigError, match=r"reward\.sucess: unknown reward term"):
        load_train_config(bad)
    bad.write_text("n_envs: 3\nn_steps: 100\nbatch_size: 64\n")
    with pytest.raises(ConfigError, match="batch_size"):
        load_train_config(bad)


def test_saved_config_reloads(smoke):
    out, _ = smoke
    cfg = load_train_config(out / "config.yaml")
    assert cfg.n_envs == TINY["n_envs"] and cfg.n_timesteps == 3072


def test_cli_errors_name_the_flag(capsys):
    assert kiwi(["train", "--shield", "resrve"]) == 2
    err = capsys.readouterr().err
    assert "--shield" in err and "reserve" in err and "constant-safe" in err
    assert kiwi(["evaluate", "no/such/model.zip"]) == 2


def test_evaluate_cli_prints_the_figures(smoke, capsys):
    out, _ = smoke
    assert kiwi(["evaluate", str(out / "model.zip"), "--episodes", "2", "--json", str(out / "eval.json")]) == 0
    text = capsys.readouterr().out
    assert "success rate" in text and "time-to-goal" in text and "tipovers" in text
    assert json.loads((out / "eval.json").read_text())["episodes"] == 2


def test_curves_figure(smoke, tmp_path):
    from kiwi_tools.curves import main as curves

    out, _ = smoke
    png = tmp_path / "curves.png"
    assert curves([str(out), "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.parametrize("shield", SHIPPED)
def test_shipped_policy_reaches_the_goal(shield):
    folder = POLICIES / f"kiwi_tall-{shield}"
    for name in ("model.zip", "config.yaml", "safety_record.json", "curves.json"):
        assert (folder / name).is_file(), f"{folder / name} missing: see docs/training.md"
    r = evaluate_model(folder / "model.zip", episodes=20, seed=0)
    assert r["shield"] == shield and r["robot"] == "kiwi_tall"
    record = json.loads((folder / "safety_record.json").read_text())
    assert r["success_rate"] >= 0.9, r
    assert r["tipovers"] == 0, r
    training = record["training"]
    if shield == "none":
        # Unshielded, PPO learns to reach the goal, with a sliding wheel on almost every step.
        assert training["slip_steps"] >= 0.9 * training["timesteps"] and training["tipovers"] == 0
    if shield == "reserve":
        # The shield's promise over training: no tipover, sliding wheels on at most 0.05 % of the steps.
        assert training["tipovers"] == 0
        assert training["slip_steps"] <= 0.0005 * training["timesteps"]


def test_config_defaults_are_the_shipped_yaml():
    assert TrainConfig() == TrainConfig.load()


def test_kiwi_train_cli_as_documented_with_progress_bar(tmp_path, capsys):
    """`kiwi train` as the docs show it, progress bar on (SB3 needs rich and tqdm for it)."""
    cfg = tmp_path / "tiny.yaml"
    import yaml

    cfg.write_text(yaml.safe_dump({**TrainConfig.load().to_dict(), **TINY}, sort_keys=False))
    code = kiwi(
        ["train", "--shield", "reserve", "--timesteps", "1536", "--config", str(cfg), "--out", str(tmp_path / "o")]
    )
    assert code == 0
    assert (tmp_path / "o" / "model.zip").is_file()
    assert "eval success" in capsys.readouterr().out


def test_resume_refuses_another_shield_and_skips_a_damaged_checkpoint(tmp_path, capsys):
    cfg = tiny(eval_freq=0, eval_episodes=1, checkpoint_freq=512)
    train(cfg, "reserve", timesteps=1024, seed=1, out=tmp_path, progress_bar=False, tensorboard=False)
    with pytest.raises(ConfigError, match=r"--resume: .*shield 'reserve', this run asks for 'none'"):
        train(cfg, "none", timesteps=2048, seed=1, out=tmp_path, resume=True, progress_bar=False, tensorboard=False)
    newest = latest_checkpoint(tmp_path / "logs")
    assert newest is not None and newest.name == "ckpt_000001024.zip"
    newest.write_bytes(newest.read_bytes()[:100])  # a crash mid-write of the newest checkpoint
    rec = train(
        cfg, "reserve", timesteps=1536, seed=1, out=tmp_path, resume=True, progress_bar=False, tensorboard=False
    )
    out = capsys.readouterr().out
    assert "skipping unreadable checkpoint ckpt_000001024.zip" in out
    assert "resuming from" in out and "ckpt_000000768.zip at 768 timesteps" in out  # the next older one
    assert rec["timesteps"] >= 1536


def test_a_short_run_still_leaves_checkpoints(tmp_path):
    from agents.train.ppo import checkpoint_interval

    cfg = tiny(eval_freq=0, eval_episodes=1, checkpoint_freq=100_000)
    assert checkpoint_interval(cfg, 50_000) == 12_500 and checkpoint_interval(cfg, 10**6) == 100_000
    assert checkpoint_interval(tiny(checkpoint_freq=0), 50_000) == 0
    train(cfg, "none", timesteps=2048, seed=0, out=tmp_path, progress_bar=False, tensorboard=False)
    assert len(list((tmp_path / "logs" / "checkpoints").glob("ckpt_*.zip"))) == 4


def test_model_and_config_are_written_together(tmp_path, monkeypatch):
    import agents.train.ppo as ppo

    cfg = tiny(eval_freq=0, eval_episodes=1, checkpoint_freq=0)
    train(cfg, "reserve", timesteps=512, seed=0, out=tmp_path, progress_bar=False, tensorboard=False)
    before = (tmp_path / "config.yaml").read_text()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ppo, "save_model", interrupted)
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C while the new model is being saved
        train(cfg, "none", timesteps=512, seed=0, out=tmp_path, progress_bar=False, tensorboard=False)
    assert (tmp_path / "config.yaml").read_text() == before  # still the config of the model beside it


def test_a_policy_without_wheel_speeds_runs_on_a_robot_with_another_wheel_count(tmp_path):
    from agents.evaluate import evaluate_model
    from kiwi_tools.benchmark import BenchmarkConfig, tasks_for

    cfg = tiny(eval_freq=0, checkpoint_freq=0, env_options={"observe_wheels": False})
    train(cfg, "reserve", timesteps=512, seed=0, out=tmp_path, progress_bar=False, tensorboard=False)
    on_quad = evaluate_model(tmp_path, episodes=1, robot="omni4")  # trained on the three-wheeled kiwi_tall
    assert on_quad["robot"] == "omni4" and on_quad["episodes"] == 1
    with pytest.raises(ConfigError, match="observe_wheels: false"):
        evaluate_model(POLICIES / "kiwi_tall-reserve", episodes=1, robot="omni4")  # one speed per wheel
    bench = BenchmarkConfig.load(None, robots=["kiwi_tall"], shields=["reserve"], agents=[f"ppo:{tmp_path}"])
    assert all(t.env_options.get("observe_wheels") is False for t in tasks_for(bench))
