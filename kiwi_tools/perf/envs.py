"""Env steps/s of the kiwi envs (every shield) and of CartPole-v1, where a step's time goes, its profile."""

from __future__ import annotations

import cProfile
import io
import pstats
import time
from typing import Any

import gymnasium as gym

import kiwi_env  # noqa: F401  (registers the envs)

from .config import SHIELDS, PerfConfig, Row
from .timing import Stopwatch, at_least, at_most, median


# ---------------------------------------------------------------- envs
def env_rate(env_id: str, steps: int, repeats: int, seed: int = 0, **make_kw: Any) -> float:
    """Median env steps/s of ``gym.make(env_id, **make_kw)`` under random actions (resets included)."""
    env = gym.make(env_id, **make_kw)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - t0))
    env.close()
    return median(rates)


def env_rows(cfg: PerfConfig) -> list[Row]:
    """Steps/s of KiwiDrive-v0 with each shield, KiwiDriveObstacles-v0 (reserve) and CartPole-v1."""
    rows = []
    for shield in SHIELDS:
        rate = env_rate("KiwiDrive-v0", cfg.env_steps, cfg.repeats, cfg.seed, robot=cfg.robot, shield=shield)
        target, met = ("≥ 10,000", at_least(rate, 10_000)) if shield == "reserve" else ("", None)
        rows.append(
            Row(f"env.KiwiDrive-v0.{shield}", "env", f"KiwiDrive-v0, shield {shield}", rate, "steps/s", target, met)
        )
    rate = env_rate("KiwiDriveObstacles-v0", cfg.env_steps, cfg.repeats, cfg.seed, robot=cfg.robot)
    rows.append(
        Row("env.KiwiDriveObstacles-v0.reserve", "env", "KiwiDriveObstacles-v0, shield reserve", rate, "steps/s")
    )
    rate = env_rate("CartPole-v1", cfg.env_steps, cfg.repeats, cfg.seed)
    rows.append(Row("env.CartPole-v1", "floor", "CartPole-v1 (Gymnasium, no physics engine)", rate, "steps/s"))
    return rows


def step_breakdown(cfg: PerfConfig, shield: str = "reserve") -> dict[str, float]:
    """Seconds per env step spent in the shield, the simulator and the rest (random actions)."""
    env = gym.make("KiwiDrive-v0", robot=cfg.robot, shield=shield)
    env.reset(seed=cfg.seed)
    env.action_space.seed(cfg.seed)
    core: Any = env.unwrapped
    shield_sw, sim_sw = Stopwatch(core.shield.filter), Stopwatch(core.sim.step)
    core.shield.filter, core.sim.step = shield_sw, sim_sw  # instance attributes shadow the methods
    actions = [env.action_space.sample() for _ in range(cfg.share_steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    total = time.perf_counter() - t0
    env.close()
    n = cfg.share_steps
    return {"step": total / n, "shield": shield_sw.total / n, "sim": sim_sw.total / n}


def share_rows(cfg: PerfConfig) -> list[Row]:
    """Where KiwiDrive-v0's (reserve) step time goes."""
    b = step_breakdown(cfg)
    step = b["step"]
    rest = step - b["shield"] - b["sim"]
    note = f"env step {step * 1e6:.0f} µs"
    return [
        Row(
            "share.shield",
            "share",
            "shield share of the env step",
            100 * b["shield"] / step,
            "%",
            "≤ 15",
            at_most(100 * b["shield"] / step, 15.0),
            f"{b['shield'] * 1e6:.1f} µs of {note}",
        ),
        Row(
            "share.sim",
            "share",
            "simulator share of the env step",
            100 * b["sim"] / step,
            "%",
            note=f"{b['sim'] * 1e6:.0f} µs",
        ),
        Row(
            "share.rest",
            "share",
            "env rest (obs, reward, info, wrappers)",
            100 * rest / step,
            "%",
            note=f"{rest * 1e6:.0f} µs",
        ),
    ]


def profile_env(cfg: PerfConfig, top: int = 15) -> str:
    """cProfile of KiwiDrive-v0 (reserve) under random actions: the ``top`` functions by own time."""
    env = gym.make("KiwiDrive-v0", robot=cfg.robot, shield="reserve")
    env.reset(seed=cfg.seed)
    env.action_space.seed(cfg.seed)
    actions = [env.action_space.sample() for _ in range(cfg.share_steps)]
    prof = cProfile.Profile()
    prof.enable()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    prof.disable()
    env.close()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    stats.strip_dirs().sort_stats("tottime").print_stats(top)
    return buf.getvalue()
