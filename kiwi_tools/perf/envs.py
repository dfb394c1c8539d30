"""Env steps/s of the kiwi envs (every shield) and of CartPole-v1, where a step's time goes, its profile."""

from __future__ import annotations

import cProfile
import io
import pstats
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)

from .config import QP_PEER, SHIELDS, PerfConfig, Row
from .timing import Stopwatch, at_least, at_most, clock, median, stopwatch_cost

#: KiwiDrive-v0 with the reserve shield, steps/s: 6× PushT-v0 where that runs ~4,000.
ENV_GOAL = 25_000.0
#: Every shield's env (but the QP peer's) against the reserve env's.
SHIELD_ENV_GOAL = 0.9


# ---------------------------------------------------------------- envs
class TimedEnv:
    """An env made, reset and stepped once, with its random actions drawn: each :meth:`run` times one pass.

    Every env of a comparison is built first and then run in rounds (each env
    once per round), so that a machine whose speed drifts over the minutes of a
    run (a shared one does, by up to half between runs of the same code) slows
    every env of a round alike, and a ratio taken within a round cancels it.
    """

    def __init__(self, env_id: str, steps: int, seed: int = 0, **make_kw: Any) -> None:
        self.env = env = gym.make(env_id, **make_kw)
        env.reset(seed=seed)
        env.step(env.action_space.sample())  # the first step may load compiled kernels: not a step's cost
        env.reset(seed=seed)
        env.action_space.seed(seed)
        self.actions = [env.action_space.sample() for _ in range(steps)]

    def run(self) -> float:
        """Steps/s of one pass over the actions (resets included)."""
        env, t0 = self.env, clock()
        for a in self.actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return len(self.actions) / (clock() - t0)

    def close(self) -> None:
        """Close the env."""
        self.env.close()


def in_rounds(runs: dict[str, Callable[[], float | None]], rounds: int) -> dict[str, list[float | None]]:
    """Each of ``runs`` called once per round, in order, for ``rounds`` rounds: the values per name."""
    values: dict[str, list[float | None]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, run in runs.items():
            values[name].append(run())
    return values


def round_ratio(num: list[float | None], den: list[float | None]) -> float | None:
    """The median over rounds of ``num / den`` taken within each round (None if a round lacks either)."""
    if not num or any(a is None or not b for a, b in zip(num, den, strict=True)):
        return None
    return median([a / b for a, b in zip(num, den, strict=True)])  # type: ignore[operator]


def env_rate(env_id: str, steps: int, repeats: int, seed: int = 0, **make_kw: Any) -> float:
    """Median env steps/s of ``gym.make(env_id, **make_kw)`` under random actions (resets included)."""
    timed = TimedEnv(env_id, steps, seed, **make_kw)
    try:
        return median([timed.run() for _ in range(repeats)])
    finally:
        timed.close()


def env_rows(cfg: PerfConfig) -> list[Row]:
    """Steps/s of KiwiDrive-v0 with each shield (and its ratio to the reserve's), KiwiDriveObstacles-v0, CartPole-v1.

    KiwiDriveObstacles-v0 runs twice: with the reserve shield and with its default,
    reserve+stop. Every env runs once per round (:class:`TimedEnv`); a rate is the
    median over the rounds, a ratio the median of the ratios within each round.
    """
    envs = {
        f"KiwiDrive-v0.{s}": TimedEnv("KiwiDrive-v0", cfg.env_steps, cfg.seed, robot=cfg.robot, shield=s)
        for s in SHIELDS
    }
    for shield in ("reserve", "reserve+stop"):
        envs[f"KiwiDriveObstacles-v0.{shield}"] = TimedEnv(
            "KiwiDriveObstacles-v0", cfg.env_steps, cfg.seed, robot=cfg.robot, shield=shield
        )
    envs["CartPole-v1"] = TimedEnv("CartPole-v1", cfg.env_steps, cfg.seed)
    try:
        rates = in_rounds({name: timed.run for name, timed in envs.items()}, cfg.repeats)
    finally:
        for timed in envs.values():
            timed.close()
    rate = {name: median([v for v in values if v is not None]) for name, values in rates.items()}
    rows = []
    for shield in SHIELDS:
        r = rate[f"KiwiDrive-v0.{shield}"]
        target, met = (f"≥ {ENV_GOAL:,.0f}", at_least(r, ENV_GOAL)) if shield == "reserve" else ("", None)
        rows.append(
            Row(f"env.KiwiDrive-v0.{shield}", "env", f"KiwiDrive-v0, shield {shield}", r, "steps/s", target, met)
        )
    for shield in SHIELDS[1:]:
        ratio = round_ratio(rates[f"KiwiDrive-v0.{shield}"], rates["KiwiDrive-v0.reserve"])
        goal = shield != QP_PEER
        note = "" if goal else "the QP peer: an OSQP solve every step"
        rows.append(
            Row(
                f"ratio.KiwiDrive-v0.{shield}_vs_reserve",
                "ratio",
                f"KiwiDrive-v0, shield {shield} / shield reserve",
                ratio,
                "×",
                f"≥ {SHIELD_ENV_GOAL}" if goal else "",
                at_least(ratio, SHIELD_ENV_GOAL) if goal else None,
                f"{note}; " * bool(note) + "median of the rounds' ratios",
            )
        )
    for shield, note in (("reserve", ""), ("reserve+stop", "the env's default shield: the stop guard in front")):
        key, what = f"KiwiDriveObstacles-v0.{shield}", f"KiwiDriveObstacles-v0, shield {shield}"
        rows.append(Row(f"env.{key}", "env", what, rate[key], "steps/s", note=note))
    rows.append(
        Row("env.CartPole-v1", "floor", "CartPole-v1 (Gymnasium, no physics engine)", rate["CartPole-v1"], "steps/s")
    )
    return rows


_STATES: dict[tuple[str, int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def env_states(cfg: PerfConfig, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(twists, wheel speeds, commands) the reserve shield core sees in KiwiDrive-v0 under random actions.

    Recorded once per (robot, seed, count) in a process, so every shield is timed on the same states.
    """
    key = (cfg.robot, cfg.seed, count)
    if key not in _STATES:
        _STATES[key] = _record_states(cfg, count)
    return _STATES[key]


def _record_states(cfg: PerfConfig, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    env = gym.make("KiwiDrive-v0", robot=cfg.robot, shield="reserve")
    env.reset(seed=cfg.seed)
    env.action_space.seed(cfg.seed)
    pipeline: Any = env.unwrapped.shield  # type: ignore[attr-defined]
    core, seen = pipeline.core, []
    inner = core.filter

    def record(twist: np.ndarray, wheels: np.ndarray | None, command: np.ndarray, dt: float) -> Any:
        w = core.spec.jacobian @ np.asarray(twist) / core.spec.wheel_radius if wheels is None else wheels
        seen.append((np.array(twist, dtype=float), np.array(w, dtype=float), np.array(command, dtype=float)))
        return inner(twist, wheels, command, dt)

    core.filter = record  # an instance attribute shadows the method
    while len(seen) < count:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    env.close()
    q, w, qc = (np.array([s[k] for s in seen[:count]]) for k in range(3))
    return q, w, qc


def step_breakdown(cfg: PerfConfig, shield: str = "reserve") -> dict[str, float]:
    """Seconds per env step spent in the shield, the simulator and the rest (random actions).

    ``cfg.repeats`` passes of ``cfg.share_steps`` steps over the same actions;
    each part is the median over the passes, and ``"share"`` the median of the
    passes' shield shares [%]. The stopwatches' own cost is taken out
    (:func:`~kiwi_tools.perf.timing.stopwatch_cost`, ``"watch"`` in the result:
    what each adds to its total): the figures are an unwatched step's.
    """
    env = gym.make("KiwiDrive-v0", robot=cfg.robot, shield=shield)
    env.reset(seed=cfg.seed)
    env.step(env.action_space.sample())  # the first step may load compiled kernels: not a step's cost
    env.action_space.seed(cfg.seed)
    core: Any = env.unwrapped
    shield_sw, sim_sw = Stopwatch(core.shield.filter), Stopwatch(core.sim.step)
    core.shield.filter, core.sim.step = shield_sw, sim_sw  # instance attributes shadow the methods
    actions = [env.action_space.sample() for _ in range(cfg.share_steps)]
    n = cfg.share_steps
    added, inside = stopwatch_cost()
    passes: list[dict[str, float]] = []
    for _ in range(max(cfg.repeats, 1)):
        env.reset(seed=cfg.seed)
        shield_sw.total = sim_sw.total = 0.0
        t0 = clock()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        total = clock() - t0
        step, sh = total / n - 2 * added, shield_sw.total / n - inside
        passes.append({"step": step, "shield": sh, "sim": sim_sw.total / n - inside, "share": 100 * sh / step})
    env.close()
    out = {key: median([p[key] for p in passes]) for key in passes[0]}
    out["watch"] = inside
    return out


def share_rows(cfg: PerfConfig) -> list[Row]:
    """Where KiwiDrive-v0's (reserve) step time goes."""
    b = step_breakdown(cfg)
    step = b["step"]
    rest = step - b["shield"] - b["sim"]
    note = (
        f"env step {step * 1e6:.0f} µs; median of {max(cfg.repeats, 1)} passes; "
        f"the stopwatches' {b['watch'] * 1e6:.2f} µs a call taken out"
    )
    return [
        Row(
            "share.shield",
            "share",
            "shield share of the env step",
            b["share"],
            "%",
            "≤ 15",
            at_most(b["share"], 15.0),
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
