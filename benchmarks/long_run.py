"""Long random-action run of a kiwi env: no NaN, no tunnelling, flat memory.

    python benchmarks/long_run.py --steps 1000000 --env KiwiDrive-v0

Drives ``--steps`` uniformly random actions (seeded), resetting on termination
or truncation, and checks every step that:

* the observation, the reward and every numeric ``info`` entry hold no NaN
  (observation and reward are also finite; λ and σ may be +inf by design);
* the robot's true pose stays inside the arena walls minus the chassis radius
  (``--tolerance``), and outside every obstacle by the chassis radius: no
  tunnelling through a wall or an obstacle;

and samples the resident set size (``VmRSS`` in ``/proc/self/status``) every
``--rss-every`` steps. It prints steps/s, episodes and how they ended, the
largest |x|, |y| reached, the smallest wall clearance, and the RSS samples,
and exits 1 on the first failed check or when RSS grows more than
``--max-rss-growth-mb`` after the first sample (the warm-up: caches, pymunk
arenas). A script, not a CI test: ``tests/test_reproducibility.py`` runs it at
2,000 steps as a smoke test.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the env ids)


def rss_mb() -> float:
    """Resident set size of this process [MB], from /proc/self/status (Linux); NaN elsewhere."""
    status = Path("/proc/self/status")
    if not status.is_file():
        return math.nan
    for line in status.read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0  # the kernel reports kB
    return math.nan


def _info_nan(info: dict[str, Any]) -> str | None:
    """The first info key holding a NaN, or None."""
    for key, value in info.items():
        if isinstance(value, bool | str) or value is None:
            continue
        arr = np.asarray(value)
        if arr.dtype.kind in "fc" and np.isnan(arr).any():
            return key
    return None


class CheckFailedError(RuntimeError):
    """A check failed; the message says which, at which step and episode."""


def _check_step(obs: np.ndarray, reward: float, info: dict[str, Any], where: str) -> None:
    if not np.isfinite(obs).all():
        raise CheckFailedError(f"{where}: non-finite observation {obs.tolist()}")
    if not math.isfinite(reward):
        raise CheckFailedError(f"{where}: non-finite reward {reward}")
    key = _info_nan(info)
    if key is not None:
        raise CheckFailedError(f"{where}: NaN in info[{key!r}] = {info[key]!r}")


def _check_pose(env: Any, tolerance: float, where: str) -> tuple[float, float, float, float]:
    """Raise unless the chassis is inside the walls and outside every obstacle.

    Returns:
        (|x|, |y|, wall clearance, obstacle clearance), clearances minus the chassis radius [m].
    """
    sim = env.unwrapped.sim
    x, y, _ = sim.pose
    if not (math.isfinite(x) and math.isfinite(y)):
        raise CheckFailedError(f"{where}: non-finite pose {sim.pose.tolist()}")
    w, h = sim.config.arena_size
    radius = sim.chassis_radius
    clearance = min(w / 2 - abs(x), h / 2 - abs(y)) - radius
    if clearance < -tolerance:
        raise CheckFailedError(
            f"{where}: robot outside the arena: pose ({x:.4f}, {y:.4f}), wall clearance {clearance:.4f} m"
        )
    obstacle_clearance = math.inf
    for ob in sim.obstacles:
        c = float(ob.clearance(np.float64(x), np.float64(y))) - radius
        if c < -tolerance:
            raise CheckFailedError(f"{where}: robot inside obstacle {ob}: clearance {c:.4f} m")
        obstacle_clearance = min(obstacle_clearance, c)
    return abs(x), abs(y), clearance, obstacle_clearance


def run(
    env_id: str,
    steps: int,
    seed: int = 0,
    tolerance: float = 0.01,
    rss_every: int = 50_000,
    max_rss_growth_mb: float = 20.0,
    robot: str = "kiwi_tall",
    shield: str = "reserve",
    quiet: bool = False,
) -> dict[str, Any]:
    """Run the checks; returns the figures. Raises :class:`CheckFailedError` on the first failed check."""
    env = gym.make(env_id, robot=robot, shield=shield)
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    endings: Counter[str] = Counter()
    episodes, max_x, max_y, min_clear, min_obst = 1, 0.0, 0.0, math.inf, math.inf
    rss: list[tuple[int, float]] = [(0, rss_mb())]
    t0 = time.perf_counter()
    for k in range(1, steps + 1):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        where = f"step {k}, episode {episodes}"
        _check_step(obs, float(reward), info, where)
        ax, ay, clear, obst = _check_pose(env, tolerance, where)
        max_x, max_y, min_clear, min_obst = max(max_x, ax), max(max_y, ay), min(min_clear, clear), min(min_obst, obst)
        if terminated or truncated:
            endings[_ending(info, truncated)] += 1
            obs, info = env.reset()
            episodes += 1
        if k % rss_every == 0 or k == steps:
            rss.append((k, rss_mb()))
            if not quiet:
                rate = k / (time.perf_counter() - t0)
                print(f"  {k:>9} steps  {episodes:>6} episodes  RSS {rss[-1][1]:7.1f} MB  {rate:7.0f} steps/s")
    elapsed = time.perf_counter() - t0
    env.close()
    base = rss[1][1] if len(rss) > 2 else rss[0][1]  # the first sample after warm-up
    growth = rss[-1][1] - base
    return {
        "env": env_id,
        "robot": robot,
        "shield": shield,
        "steps": steps,
        "seed": seed,
        "elapsed_s": elapsed,
        "steps_per_s": steps / elapsed,
        "episodes": episodes,
        "endings": dict(endings),
        "max_abs_x": max_x,
        "max_abs_y": max_y,
        "min_wall_clearance": min_clear,
        "min_obstacle_clearance": min_obst,
        "rss_mb": rss,
        "rss_growth_mb": growth,
        "rss_ok": not (growth > max_rss_growth_mb),
        "max_rss_growth_mb": max_rss_growth_mb,
    }


def _ending(info: dict[str, Any], truncated: bool) -> str:
    if info.get("is_success"):
        return "success"
    if info.get("tipped"):
        return "tipover"
    if info.get("collided"):
        return f"collision ({info.get('collided_with')})"
    return "time limit" if truncated else "other"


def report(res: dict[str, Any]) -> str:
    """The figures as text."""
    rss = ", ".join(f"{k // 1000}k: {v:.1f}" for k, v in res["rss_mb"])
    endings = ", ".join(f"{k} {v}" for k, v in sorted(res["endings"].items()))
    return "\n".join(
        [
            f"{res['env']} ({res['robot']}, shield {res['shield']}, seed {res['seed']}): {res['steps']} steps "
            f"in {res['elapsed_s']:.1f} s = {res['steps_per_s']:.0f} steps/s",
            f"episodes: {res['episodes']} ({endings})",
            f"max |x| = {res['max_abs_x']:.4f} m, max |y| = {res['max_abs_y']:.4f} m, "
            f"min clearance minus chassis radius: walls {res['min_wall_clearance']:.4f} m, "
            f"obstacles {res['min_obstacle_clearance']:.4f} m",
            f"RSS [MB] at steps: {rss}",
            f"RSS growth after warm-up: {res['rss_growth_mb']:+.1f} MB "
            f"({'ok' if res['rss_ok'] else 'FAIL'}, limit {res['max_rss_growth_mb']:g} MB)",
            "no NaN, no tunnelling",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit code (0 = every check passed)."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--env", default="KiwiDrive-v0", choices=["KiwiDrive-v0", "KiwiDriveObstacles-v0"])
    p.add_argument("--robot", default="kiwi_tall")
    p.add_argument("--shield", default="reserve")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tolerance", type=float, default=0.01, help="allowed penetration [m] (default 0.01)")
    p.add_argument("--rss-every", type=int, default=50_000, help="steps between RSS samples (default 50000)")
    p.add_argument("--max-rss-growth-mb", type=float, default=20.0, help="allowed RSS growth after warm-up [MB]")
    args = p.parse_args(argv)
    if args.steps < 1 or args.rss_every < 1:
        p.error("--steps and --rss-every must be >= 1")
    try:
        res = run(
            args.env,
            args.steps,
            seed=args.seed,
            tolerance=args.tolerance,
            rss_every=args.rss_every,
            max_rss_growth_mb=args.max_rss_growth_mb,
            robot=args.robot,
            shield=args.shield,
        )
    except CheckFailedError as exc:
        print(f"FAIL: {exc}", file=sys.stderr)
        return 1
    print(report(res))
    return 0 if res["rss_ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
