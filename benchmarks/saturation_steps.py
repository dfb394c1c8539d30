"""What a saturated shield step does under commands that jump every period: step size and pull toward rest.

    python benchmarks/saturation_steps.py            # the stress set: presets + 20 generated robots
    python benchmarks/saturation_steps.py --generated 2 --steps 300

Drives ``kiwi stress``'s random corner actions, switched every step, clean
encoders, through the reserve shield (its default line saturation and
``saturation=axis``) and ``constant-safe``, on the same action streams and
drive gains as ``kiwi stress``. Per robot and shield it prints the mean size
of one period's change of the linear twist |Δv| [m/s], its *pull toward
rest* (the mean of −Δv · v/|v|, as a share of the mean speed: how much of
its speed the twist loses every period on average, the leak of an
integrator), and the mean speed. A diagnosis, not a CI test.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from multiprocessing import get_context

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env.generate import random_robots
from kiwi_env.sim import SimConfig, drive_gain_scale
from kiwi_model.spec import RobotSpec, load_robot
from kiwi_tools.stress.config import SENSING_FAULTS
from kiwi_tools.stress.rollout import _streams

#: (label, shield, shield_params)
SHIELDS: tuple[tuple[str, str, dict[str, str]], ...] = (
    ("reserve", "reserve", {}),
    ("reserve, axis", "reserve", {"saturation": "axis"}),
    ("constant-safe", "constant-safe", {}),
)


def step_statistics(robot: RobotSpec, index: int, shield: str, params: dict[str, str], steps: int) -> tuple[float, ...]:
    """(mean |Δv| [m/s], pull toward rest [share of the mean speed per period], mean speed [m/s])."""
    gain = drive_gain_scale(robot)
    env = gym.make(
        "KiwiDrive-v0",
        robot=robot,
        shield=shield,
        shield_params=params,
        faults=SENSING_FAULTS["clean"],
        speed_kp=SimConfig.speed_kp * gain,
        speed_ki=SimConfig.speed_ki * gain,
        time_limit=1e9,
        max_episode_steps=steps + 1,
    )
    rng, reset_seed = _streams(0, index)
    env.reset(seed=reset_seed)
    before = np.zeros(2)
    change, pull, speed = 0.0, 0.0, 0.0
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(rng.integers(0, 2, size=3) * 2.0 - 1.0)
        v = np.asarray(env.unwrapped.sim.twist[:2])
        dv = v - before
        change += float(np.hypot(*dv))
        size = float(np.hypot(*before))
        pull += -float(dv @ before) / size if size > 1e-9 else 0.0
        speed += info["speed"]
        before = v
        if terminated or truncated:
            env.reset()
            before = np.zeros(2)
    env.close()
    return change / steps, pull / max(speed, 1e-12), speed / steps


def _run(task: tuple[RobotSpec, int, str, dict[str, str], int]) -> tuple[float, ...]:
    return step_statistics(*task)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generated", type=int, default=20, help="random robots besides the presets (default 20)")
    parser.add_argument("--steps", type=int, default=1500, help="control steps a rollout (default 1500)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    args = parser.parse_args(argv)
    robots = [load_robot(name) for name in ("kiwi", "kiwi_tall", "omni4")] + random_robots(0, args.generated)
    tasks = [(r, i, s, p, args.steps) for i, r in enumerate(robots) for _, s, p in SHIELDS]
    with get_context("fork").Pool(args.workers) as pool:
        stats = pool.map(_run, tasks)
    head = " | ".join(f"{label}: |Δv|, pull, speed" for label, _, _ in SHIELDS)
    print(f"| robot | {head} |")
    print("|---" * (1 + len(SHIELDS)) + "|")
    for i, robot in enumerate(robots):
        cells = [f"{c:.4f} m/s, {p:.2%}, {s:.3f} m/s" for c, p, s in stats[i * len(SHIELDS) : (i + 1) * len(SHIELDS)]]
        print(f"| {robot.name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
