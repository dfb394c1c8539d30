"""PPO through a shield: ``kiwi train``.

Trains a stable-baselines3 PPO policy on ``KiwiDrive-v0`` with every action
passing through the chosen shield (``reserve``, ``constant-safe`` or
``none``). The hyper-parameters live in YAML (``configs/train/ppo.yaml``,
rl-zoo3's names, loaded strictly into :class:`TrainConfig`).

Outputs in ``--out`` (default ``runs/ROBOT-SHIELD-sSEED``), small enough to
ship:

``model.zip``
    the final policy (loads with ``PPO.load``; ``kiwi evaluate`` and
    ``kiwi benchmark --agent ppo:PATH`` take it).
``config.yaml``
    the effective training config plus the command's robot, shield, env,
    seed and timesteps: enough to rerun.
``safety_record.json``
    cumulative tipovers, sliding-wheel steps and collisions counted from
    ``info`` over every training step, and the wall time and steps/s.
``curves.json``
    at every periodic evaluation: timesteps, success rate, mean time-to-goal
    and the cumulative violations so far (``kiwi curves`` draws them).

TensorBoard logs and checkpoints go to ``--logdir`` (default ``OUT/logs``,
keep it out of a shipped folder with ``--logdir runs/NAME``); ``--resume``
continues from the newest checkpoint there, timesteps and records included.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import yaml

from agents.jsonio import json_safe, write_json
from kiwi_model.config import ConfigError, build, load_yaml, require, resolve_config
from kiwi_model.spec import load_robot
from shields import SHIELD_NAMES

__all__ = [
    "TRAIN_SHIELDS",
    "PolicyKwargs",
    "SafetyRecord",
    "TrainConfig",
    "add_parser",
    "evaluate_policy",
    "make_env",
    "train",
]

#: shields ``kiwi train`` is documented for (any name in SHIELD_NAMES works).
TRAIN_SHIELDS: tuple[str, ...] = ("reserve", "constant-safe", "none")
ENV_IDS: tuple[str, ...] = ("KiwiDrive-v0",)
#: the evaluation seeds start here, far from the training envs' seeds.
EVAL_SEED_OFFSET = 1_000_000


@dataclass(frozen=True)
class PolicyKwargs:
    """The policy network (rl-zoo3's ``policy_kwargs``, as a mapping, never an eval'd string).

    Attributes:
        net_arch: hidden layer sizes, shared by the actor and the critic's separate nets.
        activation_fn: ``tanh`` or ``relu``.
        log_std_init: initial log standard deviation of the Gaussian actions.
        ortho_init: orthogonal initialisation (SB3's default).
        goal_features: append :class:`GoalFeatures` (the goal vector at finer
            scales) so the 5 cm tolerance is visible to the network.
    """

    net_arch: tuple[int, ...] = (64, 64)
    activation_fn: Literal["tanh", "relu"] = "tanh"
    log_std_init: float = -0.5
    ortho_init: bool = True
    goal_features: bool = True

    def __post_init__(self) -> None:
        require(len(self.net_arch) > 0 and all(n > 0 for n in self.net_arch), "net_arch", "need positive layer sizes")


@dataclass(frozen=True)
class TrainConfig:
    """PPO hyper-parameters and the training loop (``configs/train/*.yaml``).

    The defaults are the shipped ``configs/train/ppo.yaml`` (a test keeps them equal).

    Attributes:
        n_timesteps: default training length [env steps] (``--timesteps`` overrides).
        policy: SB3 policy name.
        n_envs: environments in the DummyVecEnv.
        n_steps: rollout length per env.
        batch_size: minibatch size.
        n_epochs: passes over each rollout.
        learning_rate: Adam step size (initial value if ``lr_schedule`` is linear).
        lr_schedule: ``constant`` or ``linear`` (to 0 at the end).
        gamma: discount per control step.
        gae_lambda: GAE λ.
        clip_range: PPO clip ε.
        ent_coef: entropy bonus.
        vf_coef: value loss weight.
        max_grad_norm: gradient clipping.
        target_kl: early stop of an update's epochs (null: off).
        policy_kwargs: the network.
        reward: :class:`kiwi_env.envs.RewardWeights` overrides for the training envs.
        env_options: other ``gym.make`` options for the training envs (not evaluation).
        shield_params: parameters for the shield (e.g. reserve margins).
        eval_freq: evaluate every this many env steps (0: only at the end).
        eval_episodes: seeded evaluation episodes each time.
        checkpoint_freq: save a checkpoint every this many env steps (0: off).
        torch_threads: ``torch.set_num_threads`` (1 is fastest for small MLPs on small machines).
    """

    n_timesteps: int = 300_000
    policy: str = "MlpPolicy"
    n_envs: int = 8
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    lr_schedule: Literal["constant", "linear"] = "linear"
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    policy_kwargs: PolicyKwargs = field(default_factory=PolicyKwargs)
    reward: dict[str, float] = field(default_factory=dict)
    env_options: dict[str, Any] = field(default_factory=dict)
    shield_params: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 50_000
    eval_episodes: int = 20
    checkpoint_freq: int = 100_000
    torch_threads: int = 1

    def __post_init__(self) -> None:
        for name in ("n_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs", "eval_episodes", "torch_threads"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        require(self.learning_rate > 0, "learning_rate", f"must be > 0, got {self.learning_rate}")
        require(0 < self.gamma <= 1, "gamma", f"must be in (0, 1], got {self.gamma}")
        require(0 < self.gae_lambda <= 1, "gae_lambda", f"must be in (0, 1], got {self.gae_lambda}")
        require(self.clip_range > 0, "clip_range", f"must be > 0, got {self.clip_range}")
        require(self.eval_freq >= 0, "eval_freq", f"must be >= 0, got {self.eval_freq}")
        require(self.checkpoint_freq >= 0, "checkpoint_freq", f"must be >= 0, got {self.checkpoint_freq}")
        require(
            (self.n_envs * self.n_steps) % self.batch_size == 0,
            "batch_size",
            f"must divide n_envs * n_steps = {self.n_envs * self.n_steps}, got {self.batch_size}",
        )
        from kiwi_env.envs import EnvConfig, RewardWeights

        for key in self.reward:
            require(
                key in RewardWeights.__dataclass_fields__,
                f"reward.{key}",
                f"unknown reward term; valid: {', '.join(RewardWeights.__dataclass_fields__)}",
            )
        for key in self.env_options:
            require(
                key in EnvConfig.option_names() and key != "reward",
                f"env_options.{key}",
                f"unknown env option; valid: {', '.join(k for k in EnvConfig.option_names() if k != 'reward')}",
            )

    @property
    def rollout_size(self) -> int:
        """Env steps per PPO update."""
        return self.n_envs * self.n_steps

    @classmethod
    def load(cls, path: str | Path | None = None) -> TrainConfig:
        """From a preset name or YAML path (default ``configs/train/ppo.yaml``)."""
        p = resolve_config("train", path or "ppo")
        return build(cls, load_yaml(p), str(p))

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists for tuples), for YAML/JSON."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


# ------------------------------------------------------------------ policy features
def _goal_features_class() -> type:
    """Build :class:`GoalFeatures` lazily so importing this module needs no torch."""
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class _GoalFeatures(BaseFeaturesExtractor):
        """The observation plus tanh(k g) of the goal vector g at scales ``SCALES``.

        The goal arrives divided by the arena diagonal (8.5 m), so the 5 cm
        success radius is 0.006 of an input: too fine for a small MLP to see.
        tanh(50 g) resolves centimetres near the goal and saturates far away.
        """

        SCALES = (5.0, 50.0)

        def __init__(self, observation_space: gym.spaces.Box) -> None:
            n = int(observation_space.shape[0])
            super().__init__(observation_space, features_dim=n + 2 * len(self.SCALES))

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            g = obs[:, :2]
            return torch.cat([obs, *(torch.tanh(k * g) for k in self.SCALES)], dim=1)

    _GoalFeatures.__name__ = _GoalFeatures.__qualname__ = "GoalFeatures"
    _GoalFeatures.__module__ = __name__
    return _GoalFeatures


def __getattr__(name: str) -> Any:
    # Saved models refer to agents.train.GoalFeatures; built on first use (torch is the train extra).
    if name == "GoalFeatures":
        cls = _goal_features_class()
        globals()["GoalFeatures"] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _sb3_policy_kwargs(pk: PolicyKwargs) -> dict[str, Any]:
    import torch

    kwargs: dict[str, Any] = {
        "net_arch": {"pi": list(pk.net_arch), "vf": list(pk.net_arch)},
        "activation_fn": {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk.activation_fn],
        "log_std_init": pk.log_std_init,
        "ortho_init": pk.ortho_init,
    }
    if pk.goal_features:
        kwargs["features_extractor_class"] = __getattr__("GoalFeatures")
    return kwargs


# ------------------------------------------------------------------ envs
def make_env(
    robot: str,
    shield: str,
    env_id: str = "KiwiDrive-v0",
    reward: dict[str, float] | None = None,
    shield_params: dict[str, Any] | None = None,
    **options: Any,
) -> gym.Env:
    """One monitored training or evaluation env (``gym.make("kiwi_env:ENV", ...)``)."""
    from stable_baselines3.common.monitor import Monitor

    kwargs: dict[str, Any] = dict(options)
    if reward:
        kwargs["reward"] = dict(reward)
    if shield_params:
        kwargs["shield_params"] = dict(shield_params)
    env = gym.make(f"kiwi_env:{env_id}", robot=robot, shield=shield, **kwargs)
    return Monitor(env, info_keywords=("is_success",))


@dataclass
class SafetyRecord:
    """Violations counted from ``info`` over every training step of every env.

    Attributes:
        timesteps: env steps seen.
        episodes: episodes finished.
        tipovers: episodes ended by a tipover.
        tipovers_on_collision: of those, the ones on a step that also hit a wall or
            obstacle (the impact tipped the robot; no shield sees walls).
        slip_steps: steps on which some wheel was sliding (``info['slipping'].any()``).
        collisions: episodes ended by a collision.
        successes: episodes ended at the goal.
    """

    timesteps: int = 0
    episodes: int = 0
    tipovers: int = 0
    tipovers_on_collision: int = 0
    slip_steps: int = 0
    collisions: int = 0
    successes: int = 0

    def add(self, info: dict[str, Any], done: bool) -> None:
        """Count one env step."""
        self.timesteps += 1
        self.slip_steps += bool(np.any(info.get("slipping", False)))
        tipped, collided = bool(info.get("tipped", False)), bool(info.get("collided", False))
        self.tipovers += tipped
        self.tipovers_on_collision += tipped and collided
        self.collisions += collided
        if done:
            self.episodes += 1
            self.successes += bool(info.get("is_success", False))

    @property
    def violations(self) -> int:
        """Tipovers + sliding-wheel steps + collisions."""
        return self.tipovers + self.slip_steps + self.collisions


def evaluate_policy(model: Any, env: gym.Env, episodes: int, seed: int) -> dict[str, Any]:
    """Run ``episodes`` deterministic episodes, episode i reset with seed ``seed + i``.

    Returns:
        success_rate, time-to-goal over successful episodes (mean, median, all,
        in s), and violations: tipovers, sliding-wheel steps and collisions.
    """
    times: list[float] = []
    successes = tipovers = slip_steps = collisions = 0
    for i in range(episodes):
        obs, info = env.reset(seed=seed + i)
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            slip_steps += bool(np.any(info["slipping"]))
            done = terminated or truncated
        tipovers += bool(info["tipped"])
        collisions += bool(info["collided"])
        if info["is_success"]:
            successes += 1
            times.append(float(info["time"]))
    return {
        "episodes": episodes,
        "seed": seed,
        "success_rate": successes / episodes,
        "time_to_goal_mean": float(np.mean(times)) if times else math.nan,
        "time_to_goal_median": float(np.median(times)) if times else math.nan,
        "times": times,
        "tipovers": tipovers,
        "slip_steps": slip_steps,
        "collisions": collisions,
    }


# ------------------------------------------------------------------ callbacks
def _callbacks(cfg: TrainConfig, run: _Run) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class SafetyCallback(BaseCallback):
        """Counts violations on every step; logs them to TensorBoard at each rollout's end."""

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
                run.safety.add(info, bool(done))
            return True

        def _on_rollout_end(self) -> None:
            s = run.safety
            for key in ("tipovers", "tipovers_on_collision", "slip_steps", "collisions"):
                self.logger.record(f"safety/cumulative_{key}", getattr(s, key))
            self.logger.record("safety/cumulative_violations", s.violations)

    class EvalAndCheckpoint(BaseCallback):
        """Seeded deterministic evaluation every ``eval_freq`` steps; checkpoints every ``checkpoint_freq``."""

        def _on_step(self) -> bool:
            t = self.num_timesteps
            if cfg.eval_freq and t - run.last_eval >= cfg.eval_freq:
                run.evaluate(self.model, t)
                for key in ("success_rate", "time_to_goal_mean"):
                    self.logger.record(f"eval/{key}", run.curve[-1][key])
                if run.verbose:
                    p = run.curve[-1]
                    print(
                        f"[{p['wall_time']:7.1f} s] {t} steps: eval success {p['success_rate']:.0%}, time-to-goal "
                        f"{p['time_to_goal_mean']:.2f} s; training violations {p['cumulative_violations']}",
                        flush=True,
                    )
            if cfg.checkpoint_freq and t - run.last_checkpoint >= cfg.checkpoint_freq:
                run.checkpoint(self.model, t)
            return True

    return [SafetyCallback(), EvalAndCheckpoint()]


@dataclass
class _Run:
    """State of one training run that survives a resume: records, curve, timers."""

    out: Path
    logdir: Path
    eval_env: gym.Env
    eval_episodes: int
    eval_seed: int
    safety: SafetyRecord = field(default_factory=SafetyRecord)
    curve: list[dict[str, Any]] = field(default_factory=list)
    last_eval: int = 0
    last_checkpoint: int = 0
    wall_time: float = 0.0  # [s] before this process started
    eval_time: float = 0.0  # [s] of it spent in periodic evaluations
    verbose: bool = False
    t_start: float = field(default_factory=time.perf_counter)

    @property
    def elapsed(self) -> float:
        """Training wall time so far, over every resume [s]."""
        return self.wall_time + time.perf_counter() - self.t_start

    def evaluate(self, model: Any, t: int) -> None:
        """Append one point to the learning curve."""
        t0 = time.perf_counter()
        r = evaluate_policy(model, self.eval_env, self.eval_episodes, self.eval_seed)
        self.eval_time += time.perf_counter() - t0
        s = self.safety
        self.curve.append(
            {
                "timesteps": t,
                "wall_time": round(self.elapsed, 2),
                "success_rate": r["success_rate"],
                "time_to_goal_mean": r["time_to_goal_mean"],
                "eval_violations": r["tipovers"] + r["slip_steps"] + r["collisions"],
                "cumulative_tipovers": s.tipovers,
                "cumulative_tipovers_on_collision": s.tipovers_on_collision,
                "cumulative_slip_steps": s.slip_steps,
                "cumulative_collisions": s.collisions,
                "cumulative_violations": s.violations,
            }
        )
        self.last_eval = t

    def checkpoint(self, model: Any, t: int) -> None:
        """Save the model and this state under ``logdir/checkpoints``."""
        folder = self.logdir / "checkpoints"
        folder.mkdir(parents=True, exist_ok=True)
        model.save(folder / f"ckpt_{t:09d}.zip")
        state = {
            "timesteps": t,
            "safety": dataclasses.asdict(self.safety),
            "curve": self.curve,
            "last_eval": self.last_eval,
            "wall_time": self.elapsed,
            "eval_time": self.eval_time,
        }
        write_json(folder / f"ckpt_{t:09d}.json", state)
        self.last_checkpoint = t

    def restore(self, state: dict[str, Any]) -> None:
        """Continue from a checkpoint's state."""
        self.safety = SafetyRecord(**state["safety"])
        self.curve = list(state["curve"])
        self.last_eval = int(state["last_eval"])
        self.last_checkpoint = int(state["timesteps"])
        self.wall_time = float(state["wall_time"])
        self.eval_time = float(state["eval_time"])
        self.t_start = time.perf_counter()


def latest_checkpoint(logdir: Path) -> Path | None:
    """The newest ``ckpt_*.zip`` (with its state json) under ``logdir/checkpoints``."""
    found = []
    for p in (logdir / "checkpoints").glob("ckpt_*.zip"):
        m = re.fullmatch(r"ckpt_(\d+)\.zip", p.name)
        if m and p.with_suffix(".json").is_file():
            found.append((int(m.group(1)), p))
    return max(found)[1] if found else None


# ------------------------------------------------------------------ training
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
        policy_kwargs=_sb3_policy_kwargs(cfg.policy_kwargs),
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
) -> dict[str, Any]:
    """Train PPO through ``shield``; write model.zip, config.yaml, safety_record.json, curves.json.

    Returns:
        the safety record (as written), with the final evaluation and timing.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    _check_choices(shield, env_id, robot)
    total = int(timesteps if timesteps is not None else cfg.n_timesteps)
    require_cli(total > 0, "--timesteps", f"must be > 0, got {total}")
    out = Path(out) if out is not None else Path("runs") / f"{Path(robot).stem}-{shield}-s{seed}"
    logdir = Path(logdir) if logdir is not None else out / "logs"
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)

    def env_fn() -> gym.Env:
        return make_env(robot, shield, env_id, cfg.reward, cfg.shield_params, **cfg.env_options)

    venv = DummyVecEnv([env_fn] * cfg.n_envs)
    eval_env = make_env(robot, shield, env_id, shield_params=cfg.shield_params)  # default reward and options
    run = _Run(out, logdir, eval_env, cfg.eval_episodes, EVAL_SEED_OFFSET, verbose=not progress_bar)
    tb = str(logdir / "tb") if tensorboard else None
    ckpt = latest_checkpoint(logdir) if resume else None
    if resume and ckpt is None:
        print(f"kiwi train: no checkpoint in {logdir / 'checkpoints'}; starting afresh")
    if ckpt is not None:
        model = PPO.load(ckpt, env=venv, device="cpu", tensorboard_log=tb)
        run.restore(json.loads(ckpt.with_suffix(".json").read_text()))
        print(f"kiwi train: resuming from {ckpt} at {model.num_timesteps} timesteps")
    else:
        model = _new_model(cfg, venv, seed, tb)
    _write_config(out / "config.yaml", cfg, shield, robot, env_id, seed, total)
    remaining = total - model.num_timesteps
    if remaining > 0:
        model.learn(
            remaining,
            callback=_callbacks(cfg, run),
            progress_bar=progress_bar,
            tb_log_name="ppo",
            reset_num_timesteps=ckpt is None,
        )
    model.save(out / "model.zip")
    if not run.curve or run.curve[-1]["timesteps"] != model.num_timesteps:
        run.evaluate(model, model.num_timesteps)
    record = json_safe(_safety_json(run, model.num_timesteps, shield, robot, env_id, seed))
    write_json(out / "safety_record.json", record)
    write_json(out / "curves.json", {"shield": shield, "robot": robot, "seed": seed, "points": run.curve})
    venv.close()
    eval_env.close()
    return record


def _safety_json(run: _Run, t: int, shield: str, robot: str, env_id: str, seed: int) -> dict[str, Any]:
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


def _write_config(path: Path, cfg: TrainConfig, shield: str, robot: str, env_id: str, seed: int, total: int) -> None:
    header = (
        "# Effective training config of this run; rerun with:\n"
        f"#   kiwi train --shield {shield} --robot {robot} --env {env_id} --seed {seed} --timesteps {total}"
        f" --config {path}\n"
        "# (the `run` block is informational; kiwi train reads the rest.)\n"
    )
    data = {**cfg.to_dict(), "n_timesteps": total}
    run = {"run": {"shield": shield, "robot": robot, "env": env_id, "seed": seed}}
    path.write_text(header + yaml.safe_dump(data, sort_keys=False) + yaml.safe_dump(run, sort_keys=False))


def require_cli(cond: bool, flag: str, problem: str, source: str = "kiwi train") -> None:
    """Raise a :class:`ConfigError` naming a command-line flag."""
    if not cond:
        raise ConfigError(source, flag, problem)


def _check_choices(shield: str, env_id: str, robot: str, source: str = "kiwi train") -> None:
    require_cli(
        shield in SHIELD_NAMES, "--shield", f"unknown shield {shield!r}; choose one of: {', '.join(SHIELD_NAMES)}"
    )
    require_cli(env_id in ENV_IDS, "--env", f"unknown env {env_id!r}; choose one of: {', '.join(ENV_IDS)}")
    load_robot(robot)  # raises ConfigError naming the presets


def load_train_config(path: str | Path | None) -> TrainConfig:
    """A :class:`TrainConfig` from a preset/YAML, tolerating the informational ``run`` block of a saved config."""
    p = resolve_config("train", path or "ppo")
    data = load_yaml(p)
    data.pop("run", None)
    return build(TrainConfig, data, str(p))


# ------------------------------------------------------------------ CLI
def add_parser(sub: Any) -> None:
    """Register ``kiwi train``."""
    p = sub.add_parser(
        "train",
        help="train PPO through a shield (reserve, constant-safe, none)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--shield", required=True, help=f"one of: {', '.join(SHIELD_NAMES)}")
    p.add_argument("--robot", default="kiwi_tall", help="robot preset or YAML path (default kiwi_tall)")
    p.add_argument("--env", default="KiwiDrive-v0", help="environment id (default KiwiDrive-v0)")
    p.add_argument("--timesteps", type=int, default=None, help="env steps (default: the config's n_timesteps)")
    p.add_argument("--seed", type=int, default=0, help="seed of torch, numpy and the envs (default 0)")
    p.add_argument("--config", default=None, help="preset name or YAML path (default configs/train/ppo.yaml)")
    p.add_argument("--out", default=None, help="output folder (default runs/ROBOT-SHIELD-sSEED)")
    p.add_argument("--logdir", default=None, help="TensorBoard logs and checkpoints (default OUT/logs)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --logdir")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    cfg = load_train_config(args.config)
    rec = train(
        cfg,
        args.shield,
        robot=args.robot,
        env_id=args.env,
        timesteps=args.timesteps,
        seed=args.seed,
        out=args.out,
        logdir=args.logdir,
        resume=args.resume,
        progress_bar=not args.no_progress,
    )
    ev, tr = rec["final_eval"], rec["training"]
    ttg = "-" if ev["time_to_goal_mean"] is None else f"{ev['time_to_goal_mean']:.3f}"
    print(
        f"{rec['shield']}: {rec['timesteps']} steps in {rec['wall_time_s']} s ({rec['steps_per_s']} steps/s); "
        f"eval success {ev['success_rate']:.0%}, time-to-goal {ttg} s; training violations: "
        f"{tr['tipovers']} tipovers, {tr['slip_steps']} sliding-wheel steps, {tr['collisions']} collisions"
    )
    return 0
