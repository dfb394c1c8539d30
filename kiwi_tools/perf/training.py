"""The PPO-training row: how much of stable-baselines3's ``learn()`` is spent in the env.

PPO on ``KiwiDrive-v0`` with the reserve shield and the default training
config (``configs/train/ppo.yaml``: its network, its ``n_envs`` envs in a
DummyVecEnv, one thread), for ``ppo_steps`` env steps (one update at the
config's 2,048; fewer shrink ``n_steps``, more take more updates). Every env's ``step`` and ``reset``
are timed; the rest of ``learn()`` is the policy's forward passes, the
rollout buffer and the gradient steps.
"""

from __future__ import annotations

from functools import partial
from typing import Any

from .config import PerfConfig, Row
from .timing import Stopwatch, clock


def _the(env: Any) -> Any:
    """A DummyVecEnv env factory's body: the env already made (and timed)."""
    return env


def _missing(why: str) -> list[Row]:
    note = f"not measured: {why}"
    return [
        Row("train.ppo_learn", "train", "PPO learn(), reserve shield", None, "s", note=note),
        Row("train.env_share", "train", "env share of PPO learn()", None, "%", note=note),
    ]


def training_rows(cfg: PerfConfig) -> list[Row]:
    """Seconds of one small PPO ``learn()`` and the env's share of them."""
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv

        from agents.train import load_train_config, make_env
        from agents.train.features import sb3_policy_kwargs
    except ImportError as exc:  # the train extra is not installed
        return _missing(str(exc))
    tc = load_train_config(None)
    n_steps = max(2, min(tc.n_steps, cfg.ppo_steps // tc.n_envs))
    batch = min(tc.batch_size, n_steps * tc.n_envs)
    envs = [
        make_env(cfg.robot, "reserve", reward=tc.reward, shield_params=tc.shield_params, **tc.env_options)
        for _ in range(tc.n_envs)
    ]
    watches: list[Stopwatch] = []
    for env in envs:  # instance attributes shadow the methods DummyVecEnv calls
        for name in ("step", "reset"):
            watch = Stopwatch(getattr(env, name))
            setattr(env, name, watch)
            watches.append(watch)
    venv = DummyVecEnv([partial(_the, env) for env in envs])
    torch.set_num_threads(tc.torch_threads)
    model: Any = PPO(
        tc.policy,
        venv,
        n_steps=n_steps,
        batch_size=batch,
        n_epochs=tc.n_epochs,
        learning_rate=tc.learning_rate,
        gamma=tc.gamma,
        gae_lambda=tc.gae_lambda,
        policy_kwargs=sb3_policy_kwargs(tc.policy_kwargs),
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    for watch in watches:
        watch.total = 0.0
    t0 = clock()
    model.learn(total_timesteps=cfg.ppo_steps)
    total = clock() - t0
    venv.close()
    env_time = sum(w.total for w in watches)
    steps = int(model.num_timesteps)
    setup = f"{steps:,} env steps: {tc.n_envs} envs × {n_steps} steps, {tc.n_epochs} epochs of batch {batch}"
    return [
        Row("train.ppo_learn", "train", "PPO learn(), reserve shield", total, "s", note=setup),
        Row(
            "train.env_share",
            "train",
            "env share of PPO learn()",
            100 * env_time / total,
            "%",
            note=f"env {env_time:.2f} s of {total:.2f} s ({env_time / steps * 1e6:.0f} µs an env step)",
        ),
    ]
