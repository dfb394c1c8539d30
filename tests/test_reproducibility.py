"""Same seed, same results, bit for bit: env rollouts, the benchmark's results.json and a short PPO run.

See docs/reliability.md ("Reproducibility") for what does and does not carry
across machines.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kiwi_env  # noqa: F401  (registers the env ids)
from shields import SHIELD_NAMES

ROOT = Path(__file__).resolve().parents[1]
IDS = ["KiwiDrive-v0", "KiwiDriveObstacles-v0"]
FAULTS = {"grip_patches": [[0.0, 0.0, 1.0, 0.6]], "encoder_noise": 0.3, "command_delay": 1, "payload_time": 0.5}


def _shield_names() -> list[Any]:
    out = []
    for name in SHIELD_NAMES:
        try:
            gym.make("KiwiDrive-v0", shield=name)
        except ModuleNotFoundError:  # an optional solver shield whose module is not there
            out.append(pytest.param(name, marks=pytest.mark.skip(reason=f"shield {name!r} not importable")))
        else:
            out.append(name)
    return out


def _as_bytes(x: Any) -> Any:
    """A value in a form that compares bit for bit (NaN equal to itself, -0.0 unequal to 0.0)."""
    if isinstance(x, np.ndarray):
        return (x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, float | np.floating):
        return ("f", np.float64(x).tobytes())
    if isinstance(x, dict):
        return {k: _as_bytes(v) for k, v in x.items()}
    return x


def _rollout(env_id: str, seed: int, steps: int, **kwargs: Any) -> list[Any]:
    """Every obs, reward, flag and info of ``steps`` random steps (actions from their own seeded RNG)."""
    env = gym.make(env_id, **kwargs)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, 3)).astype(np.float32)
    obs, info = env.reset(seed=seed)
    trace = [_as_bytes(obs), _as_bytes(info)]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        trace.append((_as_bytes(obs), _as_bytes(reward), terminated, truncated, _as_bytes(info)))
        if terminated or truncated:
            obs, info = env.reset()  # unseeded: continues the episode RNG
            trace.append((_as_bytes(obs), _as_bytes(info)))
    env.close()
    return trace


@pytest.mark.parametrize("shield", _shield_names())
@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(env_id: str, shield: str) -> None:
    a = _rollout(env_id, 11, 300, shield=shield)
    b = _rollout(env_id, 11, 300, shield=shield)
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        assert x == y, f"step {k} differs"
    c = _rollout(env_id, 12, 30, shield=shield)
    assert a[:30] != c[:30]  # the seed matters (so the comparison above can fail)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout_with_faults(env_id: str) -> None:
    """Encoder noise draws from the env's np_random; grip patch, payload and delay are deterministic."""
    a = _rollout(env_id, 5, 300, faults=FAULTS)
    assert a == _rollout(env_id, 5, 300, faults=FAULTS)
    assert a != _rollout(env_id, 5, 300)


def test_fresh_interpreters_agree(tmp_path: Path) -> None:
    """Two separate processes (fresh hash seeds, fresh caches) write the same rollout bytes."""
    code = (
        "import sys, pickle, numpy as np, gymnasium as gym\n"
        "from tests.test_reproducibility import _rollout\n"
        "pickle.dump(_rollout('KiwiDriveObstacles-v0', 3, 200), open(sys.argv[1], 'wb'))\n"
    )
    outs = []
    for k in range(2):
        path = tmp_path / f"r{k}.pkl"
        env = {**os.environ, "PYTHONHASHSEED": str(k + 1), "PYTHONPATH": str(ROOT)}
        subprocess.run([sys.executable, "-c", code, str(path)], check=True, cwd=ROOT, env=env, timeout=300)
        outs.append(path.read_bytes())
    assert outs[0] == outs[1]


SMALL_BENCHMARK = """\
robots: [kiwi_tall]
shields: [reserve, constant-safe]
agents: [goto]
directions: 4
distances: [1.0]
obstacle_layouts: 1
reference: false
"""


def test_benchmark_results_identical_across_worker_counts(tmp_path: Path) -> None:
    cfg = tmp_path / "small.yaml"
    cfg.write_text(SMALL_BENCHMARK)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    results = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        cmd = [sys.executable, "-m", "kiwi_tools.cli", "benchmark", "--config", str(cfg), "--workers", str(workers)]
        subprocess.run([*cmd, "--out", str(out)], check=True, capture_output=True, env=env, timeout=600)
        results.append((out / "results.json").read_bytes())
    assert results[0] == results[1]
    assert len(json.loads(results[0])["episodes"]) == 10  # 2 shields x (4 directions + 1 layout)


def _weights(model: Any) -> dict[str, bytes]:
    return {k: v.detach().cpu().numpy().tobytes() for k, v in model.policy.state_dict().items()}


def _sb3_ppo(seed: int, steps: int) -> dict[str, bytes]:
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = gym.make("kiwi_env:KiwiDrive-v0")
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=seed, device="cpu", verbose=0)
    model.learn(steps)
    return _weights(model)


def test_short_sb3_ppo_run_gives_identical_weights() -> None:
    """SB3 PPO directly on gym.make("kiwi_env:KiwiDrive-v0"), one torch thread, 256 steps."""
    a = _sb3_ppo(0, 256)
    assert a == _sb3_ppo(0, 256)
    assert a != _sb3_ppo(1, 256)


def test_short_kiwi_train_run_gives_identical_weights(tmp_path: Path) -> None:
    """The same through agents.train (its config: one torch thread, DummyVecEnv), 256 steps."""
    train = pytest.importorskip("agents.train")
    from stable_baselines3 import PPO

    from kiwi_model.config import build

    cfg = build(
        train.TrainConfig,
        {
            "n_envs": 2,
            "n_steps": 64,
            "batch_size": 64,
            "n_epochs": 2,
            "eval_freq": 0,
            "eval_episodes": 1,
            "checkpoint_freq": 0,
            "torch_threads": 1,
        },
    )
    weights = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        train.train(cfg, "reserve", timesteps=256, seed=0, out=out, progress_bar=False, tensorboard=False)
        weights.append(_weights(PPO.load(out / "model.zip", device="cpu")))
    assert weights[0] == weights[1]


def test_long_run_smoke() -> None:
    """benchmarks/long_run.py at 2,000 steps: every check passes (the 1,000,000-step runs are in the doc)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import long_run
    finally:
        sys.path.pop(0)
    res = long_run.run("KiwiDriveObstacles-v0", 2000, seed=1, rss_every=1000, quiet=True)
    assert res["episodes"] >= 1 and res["rss_ok"]
    assert res["min_wall_clearance"] > -0.01 and res["max_abs_x"] < 3.0
