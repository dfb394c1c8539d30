"""Record a video of the goto planner under a shield: ``kiwi video``.

Uses Gymnasium's ``RecordVideo`` on a headless ``rgb_array`` env, so it runs
with no display. Example::

    kiwi video --robot kiwi_tall --shield reserve --seed 3 --out out/media
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
from gymnasium.wrappers import RecordVideo

import kiwi_env  # noqa: F401  (registers the ids)
from agents.planners import make_planner


def record(robot: str, shield: str, seed: int, out: Path, obstacles: bool = False) -> Path:
    """Drive one episode with the scripted planner and return the video's path."""
    env_id = "KiwiDriveObstacles-v0" if obstacles else "KiwiDrive-v0"
    prefix = f"{robot}-{shield}-{'obstacles' if obstacles else 'open'}-seed{seed}"
    env = RecordVideo(
        gym.make(env_id, robot=robot, shield=shield, render_mode="rgb_array"),
        str(out),
        episode_trigger=lambda e: e == 0,
        name_prefix=prefix,
        disable_logger=True,
    )
    obs, _ = env.reset(seed=seed)
    planner = make_planner("path" if obstacles else "goto", env)
    planner.reset()
    while True:
        obs, _, term, trunc, info = env.step(planner(obs))
        if term or trunc:
            break
    env.close()
    print(f"success={info['is_success']} time={info['time']:.2f} s")
    return next(out.glob(f"{prefix}*.mp4"))


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(
        prog="kiwi video", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--robot", default="kiwi_tall")
    ap.add_argument("--shield", default="reserve")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--obstacles", action="store_true", help="KiwiDriveObstacles-v0 with the path planner")
    ap.add_argument("--out", default="out/video")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(record(args.robot, args.shield, args.seed, out, args.obstacles))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
