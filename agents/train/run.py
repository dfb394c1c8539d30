"""One training run's state across resumes (records, learning curve, checkpoints) and its SB3 callbacks."""

from __future__ import annotations

import dataclasses
import io
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.jsonio import write_bytes, write_json
from agents.policy_files import save_checkpoint
from agents.train.config import TrainConfig
from agents.train.episodes import SafetyRecord, evaluate_policy

__all__ = ["TrainingRun", "checkpoints", "latest_checkpoint", "make_callbacks", "save_model"]


def save_model(model: Any, path: Path) -> None:
    """``model.save`` written whole or not at all (a full disk or Ctrl-C keeps the previous zip).

    SB3's own format, for SB3's tools: its ``data`` holds pickles, so the project
    itself reads the weights beside it (:mod:`agents.policy_files`) instead.
    """
    buf = io.BytesIO()
    model.save(buf)
    write_bytes(path, buf.getvalue())


@dataclass
class TrainingRun:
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
    identity: dict[str, Any] = field(default_factory=dict)  # robot, shield, env: a resume must match
    checkpoint_every: int = 0  # env steps between checkpoints (0: off)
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
        """Save the model (weights, optimizer, counters: no pickle) and this state under ``logdir/checkpoints``."""
        folder = self.logdir / "checkpoints"
        folder.mkdir(parents=True, exist_ok=True)
        save_checkpoint(model, folder / f"ckpt_{t:09d}.zip")
        state = {
            "run": self.identity,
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


def checkpoints(logdir: Path) -> list[Path]:
    """Every ``ckpt_*.zip`` with its state json under ``logdir/checkpoints``, newest first."""
    found = []
    for p in (logdir / "checkpoints").glob("ckpt_*.zip"):
        m = re.fullmatch(r"ckpt_(\d+)\.zip", p.name)
        if m and p.with_suffix(".json").is_file():
            found.append((int(m.group(1)), p))
    return [p for _, p in sorted(found, reverse=True)]


def latest_checkpoint(logdir: Path) -> Path | None:
    """The newest ``ckpt_*.zip`` (with its state json) under ``logdir/checkpoints``."""
    found = checkpoints(logdir)
    return found[0] if found else None


def make_callbacks(cfg: TrainConfig, run: TrainingRun) -> Any:
    """SB3 callbacks that count ``run``'s safety record and evaluate and checkpoint on ``cfg``'s schedule."""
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
            if run.checkpoint_every and t - run.last_checkpoint >= run.checkpoint_every:
                run.checkpoint(self.model, t)
            return True

    return [SafetyCallback(), EvalAndCheckpoint()]
