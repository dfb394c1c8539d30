"""Cost of the shield pipeline's glue (state estimator, EstimatedShield) beside its core's; where an env step goes.

Run: ``python benchmarks/bench_pipeline.py [--robot kiwi_tall] [--steps 4000] [--reps 5]``.

Part one records what ``KiwiDrive-v0`` (random actions, resets on
termination) hands its shield pipeline each step, then replays it through a
fresh pipeline per shield and feedback mode (``open_loop``, the env's
default, and ``estimator`` with one period of delay), resetting it where the
env reset: µs per ``pipeline.filter``, µs per ``core.filter`` on the very
states the pipeline handed its core, their difference (the glue), and µs per
``pipeline.reset`` (2,000 in a row). Part two steps the env per shield: steps/s, resets, and
the shares of the time spent in ``env.reset`` and in the pipeline.

CPU time of this process on one pinned core (as ``kiwi perf``), medians of
``--reps`` runs; on a shared machine compare figures from one run. A
measurement, not a test.
"""

from __future__ import annotations

import argparse
from typing import Any

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_tools.perf.timing import clock, median, one_core
from shields import make_pipeline

SHIELDS = ("reserve", "none", "constant-datasheet")
MODES: dict[str, dict[str, Any]] = {
    "open_loop": {},
    "estimator+delay1": {"feedback": "estimator", "command_delay": 1, "encoder_noise": 0.3},
}
_Step = tuple[np.ndarray, np.ndarray, np.ndarray]


def record(robot: str, steps: int, seed: int) -> list[list[_Step]]:
    """Episodes of (twist, wheel speeds, command) as KiwiDrive-v0's shield pipeline receives them."""
    env = gym.make("KiwiDrive-v0", robot=robot, shield="reserve")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    pipe: Any = env.unwrapped.shield  # type: ignore[attr-defined]
    inner = pipe.filter
    episodes: list[list[_Step]] = [[]]

    def spy(twist: np.ndarray, wheels: np.ndarray, command: np.ndarray, dt: float) -> Any:
        episodes[-1].append((np.array(twist), np.array(wheels), np.array(command)))
        return inner(twist, wheels, command, dt)

    pipe.filter = spy  # an instance attribute shadows the method
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
            episodes.append([])
    env.close()
    return [e for e in episodes if e]


def replay(pipe: Any, episodes: list[list[_Step]], dt: float, spy: list[_Step] | None = None) -> float:
    """Seconds in ``pipe.filter`` for one pass over the episodes (reset, untimed, where the env reset)."""
    total = 0.0
    zeros = np.zeros(pipe.spec.n_wheels)
    if spy is not None:
        inner = pipe.core.filter

        def core_spy(q: np.ndarray, w: np.ndarray, c: np.ndarray, dt: float) -> Any:
            spy.append((np.array(q), np.array(w), np.array(c)))
            return inner(q, w, c, dt)

        pipe.core.filter = core_spy
    for ep in episodes:
        pipe.reset(zeros)
        t0 = clock()
        for q, w, c in ep:
            pipe.filter(q, w, c, dt)
        total += clock() - t0
    if spy is not None:
        del pipe.core.filter
    return total


def reset_us(pipe: Any, calls: int, reps: int) -> float:
    """Median µs per ``pipe.reset(zeros)`` (what the env calls at every episode start)."""
    zeros = np.zeros(pipe.spec.n_wheels)
    runs = []
    for _ in range(reps):
        t0 = clock()
        for _ in range(calls):
            pipe.reset(zeros)
        runs.append(clock() - t0)
    return median(runs) / calls * 1e6


def glue_rows(robot: str, episodes: list[list[_Step]], reps: int, dt: float) -> None:
    """Print µs per pipeline.filter, core.filter, their difference and pipeline.reset, per shield and mode."""
    calls = sum(len(e) for e in episodes)
    print(f"pipeline replay: {calls} calls in {len(episodes)} episodes (robot {robot})")
    print(f"{'shield':20s} {'mode':18s} {'pipeline':>9s} {'core':>9s} {'glue':>9s} {'reset':>9s}  (µs)")
    for shield in SHIELDS:
        for mode, params in MODES.items():
            pipe = make_pipeline(shield, robot, **params)
            seen: list[_Step] = []
            replay(pipe, episodes, dt, seen)  # also loads compiled code
            runs = [replay(pipe, episodes, dt) for _ in range(reps)]
            core: Any = pipe.core  # make_pipeline may also return a StopGuard, typed without .core
            core_runs = []
            for _ in range(reps):
                t0 = clock()
                for q, w, c in seen[:calls]:
                    core.filter(q, w, c, dt)
                core_runs.append(clock() - t0)
            f_us = median(runs) / calls * 1e6
            r_us = reset_us(pipe, 2000, reps)
            c_us = median(core_runs) / calls * 1e6
            print(f"{shield:20s} {mode:18s} {f_us:9.2f} {c_us:9.2f} {f_us - c_us:9.2f} {r_us:9.2f}")


def env_rows(robot: str, steps: int, reps: int, seed: int) -> None:
    """Print each shield's env steps/s, its resets and the shares of env.reset and of the pipeline."""
    print(f"\nKiwiDrive-v0 ({robot}), {steps} random-action steps")
    print(f"{'shield':20s} {'steps/s':>9s} {'resets':>7s} {'reset %':>8s} {'shield %':>9s} {'µs/reset':>9s}")
    for shield in SHIELDS:
        env = gym.make("KiwiDrive-v0", robot=robot, shield=shield)
        env.reset(seed=seed)
        env.step(env.action_space.sample())  # the first step may load compiled kernels
        env.action_space.seed(seed)
        actions = [env.action_space.sample() for _ in range(steps)]
        pipe: Any = env.unwrapped.shield  # type: ignore[attr-defined]
        inner = pipe.filter
        spent = [0.0]

        def timed(*args: Any, inner: Any = inner, spent: list[float] = spent) -> Any:
            t0 = clock()
            out = inner(*args)
            spent[0] += clock() - t0
            return out

        results = []
        for _ in range(reps):
            env.reset(seed=seed)
            spent[0], t_reset, resets = 0.0, 0.0, 0
            pipe.filter = timed
            t0 = clock()
            for a in actions:
                _, _, terminated, truncated, _ = env.step(a)
                if terminated or truncated:
                    t1 = clock()
                    env.reset()
                    t_reset += clock() - t1
                    resets += 1
            total = clock() - t0
            del pipe.filter
            results.append((total, t_reset, spent[0], resets))
        env.close()
        total, t_reset, shield_s = (median([r[k] for r in results]) for k in range(3))
        resets = results[0][3]
        per_reset = t_reset / resets * 1e6 if resets else float("nan")
        print(
            f"{shield:20s} {steps / total:9,.0f} {resets:7d} {100 * t_reset / total:8.1f} "
            f"{100 * shield_s / total:9.1f} {per_reset:9.1f}"
        )


def main(argv: list[str] | None = None) -> None:
    """Print both tables."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="kiwi_tall")
    ap.add_argument("--steps", type=int, default=4000, help="env steps recorded and stepped (default 4000)")
    ap.add_argument("--reps", type=int, default=5, help="runs per figure, median (default 5)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.steps < 1 or args.reps < 1:
        ap.error("--steps and --reps must be >= 1")
    with one_core() as info:
        print(f"pinned to core {info.get('pinned')}")
        episodes = record(args.robot, args.steps, args.seed)
        dt = gym.make("KiwiDrive-v0", robot=args.robot).unwrapped.cfg.sim.control_dt  # type: ignore[attr-defined]
        glue_rows(args.robot, episodes, args.reps, dt)
        env_rows(args.robot, args.steps, args.reps, args.seed)


if __name__ == "__main__":
    main()
