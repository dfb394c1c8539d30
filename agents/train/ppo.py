"""PPO through a shield: build the model, learn, save the policy and its records (:func:`train`)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.choices import check_choices, require_cli
from agents.jsonio import json_safe, write_json
from agents.policy_files import (
    SB3_ZIP,
    WEIGHTS_FILE,
    check_pickles,
    load_checkpoint,
    pickled_entries,
    save_weights,
    write_policy_config,
)
from agents.train.config import TrainConfig, default_out
from agents.train.episodes import make_env
from agents.train.features import sb3_policy_kwargs
from agents.train.run import TrainingRun, checkpoints, make_callbacks, save_model
from kiwi_env.env_config import observation_options
from kiwi_model.config import ConfigError
from shields import shield_label

__all__ = ["EVAL_SEED_OFFSET", "MIN_CHECKPOINTS", "TRAIN_SHIELDS", "checkpoint_interval", "train"]


#: shields ``kiwi train`` is documented for (any name in SHIELD_NAMES works).
TRAIN_SHIELDS: tuple[str, ...] = ("reserve", "constant-safe", "none")
#: the evaluation seeds start here, far from the training envs' seeds.
EVAL_SEED_OFFSET = 1_000_000
#: a run keeps at least this many checkpoints (checkpoint_freq shrinks for short runs).
MIN_CHECKPOINTS = 4
#: what the refusal of a pickled checkpoint suggests instead.
PICKLED_CHECKPOINT = "kiwi train writes checkpoints without pickles; remove this one to resume from an older one"


def checkpoint_interval(cfg: TrainConfig, total: int) -> int:
    """Env steps between checkpoints: ``checkpoint_freq``, but at least :data:`MIN_CHECKPOINTS` a run (0: off)."""
    if cfg.checkpoint_freq == 0:
        return 0
    return max(1, min(cfg.checkpoint_freq, total // MIN_CHECKPOINTS))


def _resume(
    logdir: Path, venv: Any, tb: str | None, run: TrainingRun, cfg: TrainConfig, seed: int, trust_pickle: bool
) -> tuple[Any, bool]:
    """The newest checkpoint that loads and belongs to this run, restored into ``run``; (None, False) if none.

    A checkpoint holds the weights, the optimizer state and the counters, and no
    pickle (:func:`agents.policy_files.save_checkpoint`): the model around them is
    built from ``cfg`` as a fresh run builds it. A checkpoint zip that holds pickles
    (SB3's own ``model.save``, a kiwi train before checkpoints lost them, or a planted
    file) is refused unless ``trust_pickle``, then loaded with ``PPO.load``. A
    checkpoint of another robot, shield, env or network is refused (one line); an
    unreadable one (a crash mid-write, a truncated file) is skipped for the next older.
    """
    found = checkpoints(logdir)
    if not found:
        print(f"kiwi train: no checkpoint in {logdir / 'checkpoints'}; starting afresh")
    for ckpt in found:
        try:
            state = json.loads(ckpt.with_suffix(".json").read_text())
            pickled = pickled_entries(ckpt, "kiwi train", "--resume")
        except Exception as exc:  # a damaged checkpoint: zipfile and json raise many kinds
            print(f"kiwi train: skipping unreadable checkpoint {ckpt.name} ({type(exc).__name__}: {exc})")
            continue
        if pickled:  # refused before anything is unpickled, unless the user trusts the file
            check_pickles(ckpt, "kiwi train", "--resume", trust_pickle, instead=PICKLED_CHECKPOINT)
        try:
            model = _load_pickled(ckpt, venv, tb) if pickled else _load_checkpoint(ckpt, cfg, venv, seed, tb)
        except Exception as exc:  # a damaged checkpoint: SB3, torch and zipfile raise many kinds
            print(f"kiwi train: skipping unreadable checkpoint {ckpt.name} ({type(exc).__name__}: {exc})")
            continue
        theirs = state.get("run", {})
        for key, mine in run.identity.items():
            if key in theirs and theirs[key] != mine:
                raise ConfigError(
                    "kiwi train",
                    "--resume",
                    f"the checkpoint in {logdir} was trained with {key} {theirs[key]!r}, this run asks for "
                    f"{mine!r}; resume with the same settings or train into another --logdir",
                )
        run.restore(state)
        print(f"kiwi train: resuming from {ckpt} at {model.num_timesteps} timesteps")
        return model, True
    if found:
        print("kiwi train: no readable checkpoint; starting afresh")
    return None, False


def _load_checkpoint(ckpt: Path, cfg: TrainConfig, venv: Any, seed: int, tb: str | None) -> Any:
    model = _new_model(cfg, venv, seed, tb)
    load_checkpoint(model, ckpt, "kiwi train", "--resume")
    return model


def _load_pickled(ckpt: Path, venv: Any, tb: str | None) -> Any:
    from stable_baselines3 import PPO

    return PPO.load(ckpt, env=venv, device="cpu", tensorboard_log=tb)


def _linear(initial: float) -> Any:
    def schedule(progress_remaining: float) -> float:
        return initial * progress_remaining

    return schedule


def _new_model(cfg: TrainConfig, venv: Any, seed: int, tb: str | None) -> Any:
    from stable_baselines3 import PPO

    lr = _linear(cfg.learning_rate) if cfg.lr_schedule == "linear" else cfg.learning_rate
    return PPO(
        cfg.policy,
        venv,
        learning_rate=lr,
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        n_epochs=cfg.n_epochs,
        gamma=cfg.gamma,
        gae_lambda=cfg.gae_lambda,
        clip_range=cfg.clip_range,
        ent_coef=cfg.ent_coef,
        vf_coef=cfg.vf_coef,
        max_grad_norm=cfg.max_grad_norm,
        target_kl=cfg.target_kl,
        policy_kwargs=sb3_policy_kwargs(cfg.policy_kwargs),
        tensorboard_log=tb,
        seed=seed,
        device="cpu",
        verbose=0,
    )


def train(
    cfg: TrainConfig,
    shield: str,
    robot: str = "kiwi_tall",
    env_id: str = "KiwiDrive-v0",
    timesteps: int | None = None,
    seed: int = 0,
    out: str | Path | None = None,
    logdir: str | Path | None = None,
    resume: bool = False,
    progress_bar: bool = True,
    tensorboard: bool = True,
    trust_pickle: bool = False,
) -> dict[str, Any]:
    """Train PPO through ``shield``; write policy.safetensors, model.zip, config.yaml, safety_record.json, curves.json.

    ``trust_pickle`` lets ``resume`` load a checkpoint zip that holds pickles (SB3's
    ``model.save`` format, as kiwi train wrote them before); refused otherwise.

    Returns:
        the safety record (as written), with the final evaluation and timing.
    """
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    check_choices(shield, env_id, robot, "kiwi train")
    total = int(timesteps if timesteps is not None else cfg.n_timesteps)
    require_cli(total > 0, "--timesteps", f"must be > 0, got {total}", "kiwi train")
    require_cli(0 <= seed < 2**32, "--seed", f"must be 0..{2**32 - 1} (numpy's seeds), got {seed}", "kiwi train")
    # nav2:PATH is labelled nav2:<its stem>; default_out makes the label a safe folder name
    out = Path(out) if out is not None else default_out(robot, shield_label(shield).replace(":", "-"), seed)
    logdir = Path(logdir) if logdir is not None else out / "logs"
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)

    def env_fn() -> gym.Env:
        return make_env(robot, shield, env_id, cfg.reward, cfg.shield_params, **cfg.env_options)

    venv = DummyVecEnv([env_fn] * cfg.n_envs)
    # default reward and options, but the observation the policy reads
    eval_env = make_env(robot, shield, env_id, shield_params=cfg.shield_params, **observation_options(cfg.env_options))
    run = TrainingRun(out, logdir, eval_env, cfg.eval_episodes, EVAL_SEED_OFFSET, verbose=not progress_bar)
    run.identity = {"robot": robot, "shield": shield, "env": env_id, "network": cfg.to_dict()["policy_kwargs"]}
    run.checkpoint_every = checkpoint_interval(cfg, total)
    tb = str(logdir / "tb") if tensorboard else None
    model, resumed = _resume(logdir, venv, tb, run, cfg, seed, trust_pickle) if resume else (None, False)
    if model is None:
        model = _new_model(cfg, venv, seed, tb)
    remaining = total - model.num_timesteps
    if remaining > 0:
        model.learn(
            remaining,
            callback=make_callbacks(cfg, run),
            progress_bar=progress_bar,
            tb_log_name="ppo",
            reset_num_timesteps=not resumed,
        )
    # The model first, then its config: an interrupted run never pairs an old model with a new config
    # (and the config's SHA-256 of the weights catches one interrupted between the two).
    save_model(model, out / SB3_ZIP)
    sha = save_weights(model.policy.state_dict(), out / WEIGHTS_FILE)
    run_block = {"shield": shield, "robot": robot, "env": env_id, "seed": seed}
    weights = {"sb3_zip": SB3_ZIP, "weights": WEIGHTS_FILE, "weights_sha256": sha}
    write_policy_config(out / "config.yaml", {**cfg.to_dict(), "n_timesteps": total}, {**run_block, **weights})
    if not run.curve or run.curve[-1]["timesteps"] != model.num_timesteps:
        run.evaluate(model, model.num_timesteps)
    record = json_safe(_safety_json(run, model.num_timesteps, shield, robot, env_id, seed))
    write_json(out / "safety_record.json", record)
    write_json(out / "curves.json", {"shield": shield, "robot": robot, "seed": seed, "points": run.curve})
    venv.close()
    eval_env.close()
    return record


def _safety_json(run: TrainingRun, t: int, shield: str, robot: str, env_id: str, seed: int) -> dict[str, Any]:
    s = run.safety
    elapsed = run.elapsed
    return {
        "schema": 1,
        "robot": robot,
        "shield": shield,
        "env": env_id,
        "seed": seed,
        "timesteps": t,
        "training": {**dataclasses.asdict(s), "violations": s.violations},
        "final_eval": run.curve[-1],
        "wall_time_s": round(elapsed, 1),
        "eval_time_s": round(run.eval_time, 1),
        "steps_per_s": round(t / elapsed, 1) if elapsed > 0 else None,
        "train_steps_per_s": round(t / (elapsed - run.eval_time), 1) if elapsed > run.eval_time else None,
    }
