"""Cost of KiwiDriveObstacles-v0: env steps/s per shield, the range readings, where a step's time goes.

Usage: ``python benchmarks/bench_obstacles.py [--robot kiwi_tall] [--steps 10000] [--profile 0]``

In one process, pinned to one core, CPU time (``time.process_time``), median of three:

* env steps/s of ``KiwiDrive-v0`` (reserve) and of ``KiwiDriveObstacles-v0``
  with ``reserve`` and with its default shield ``reserve+stop``, random actions,
  resets included (``kiwi perf``'s obstacle row runs the default shield);
* one reading of the 24 rays at the env's own poses, through the compiled
  query (:mod:`kiwi_env.rays_numba`) and through pymunk's query ray by ray
  (:func:`kiwi_env.rays.query_ranges`, the specification), with the share of
  rays the kernel left to pymunk;
* with ``--profile N``, the obstacle env step's top N functions (cProfile, reserve+stop).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env.rays import FALLBACK, query_ranges
from kiwi_env.sim import _RAYS_C
from kiwi_tools.perf.envs import env_rate


def _median(f: Callable[[], float], repeats: int = 3) -> float:
    return statistics.median(f() for _ in range(repeats))


def ray_costs(robot: str, poses: int, seed: int = 0) -> tuple[float, float, float]:
    """µs per 24-ray reading, compiled and pymunk's, at poses of a random-action run; the fall-back share."""
    env = gym.make("KiwiDriveObstacles-v0", robot=robot, shield="reserve")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    u = env.unwrapped
    sim, angles, rr = u.sim, u._ray_angles, u.cfg.ray_range
    states = []
    while len(states) < poses:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        states.append((sim._body.position, sim._body.angle))
        if terminated or truncated:
            break  # a new layout: keep the poses of this one
    fallbacks = 0
    for pos, th in states:
        sim._body.position, sim._body.angle = pos, th
        sim.ray_cast(angles, rr)
        fallbacks += int(np.count_nonzero(sim._ray_scene[2].flags(len(angles)) == FALLBACK))

    def compiled() -> float:
        t0 = time.process_time()
        for pos, th in states:
            sim._body.position, sim._body.angle = pos, th
            sim.ray_cast(angles, rr)
        return (time.process_time() - t0) / len(states) * 1e6

    def reference() -> float:
        listed = angles.tolist()
        t0 = time.process_time()
        for pos, th in states:
            sim._body.position, sim._body.angle = pos, th
            np.array(query_ranges(sim._space, _RAYS_C, sim._ray_hit, (pos.x, pos.y), th, listed, rr))
        return (time.process_time() - t0) / len(states) * 1e6

    # Setting the pose costs both the same; it is measured alone and taken off.
    def poses_only() -> float:
        t0 = time.process_time()
        for pos, th in states:
            sim._body.position, sim._body.angle = pos, th
        return (time.process_time() - t0) / len(states) * 1e6

    base = _median(poses_only)
    env.close()
    return _median(compiled) - base, _median(reference) - base, fallbacks / (len(states) * len(angles))


def main() -> None:
    """Print the figures (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="kiwi_tall")
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--profile", type=int, default=0, metavar="N")
    args = ap.parse_args()
    if args.steps < 1 or args.profile < 0:
        ap.error("--steps must be >= 1 and --profile >= 0")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    for env_id, shield in (
        ("KiwiDrive-v0", "reserve"),
        ("KiwiDriveObstacles-v0", "reserve"),
        ("KiwiDriveObstacles-v0", "reserve+stop"),
    ):
        rate = env_rate(env_id, args.steps, 3, robot=args.robot, shield=shield)
        print(f"{env_id:24s} {shield:14s} {rate:10,.0f} steps/s")
    fast, slow, share = ray_costs(args.robot, 2000)
    print(f"24 rays, compiled query   {fast:8.2f} µs ({share:.2%} of the rays left to pymunk)")
    print(f"24 rays, pymunk's query   {slow:8.2f} µs ({slow / fast:.1f}× the compiled)")
    if args.profile:
        env = gym.make("KiwiDriveObstacles-v0", robot=args.robot)
        env.reset(seed=0)
        env.action_space.seed(0)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(args.steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        prof.disable()
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(args.profile)
        print(out.getvalue())


if __name__ == "__main__":
    main()
