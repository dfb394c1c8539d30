"""Every shield's KiwiDrive-v0 against the reserve shield's, in many short rounds on one core.

    python benchmarks/shield_envs.py                       # 40 rounds of 2,000 steps, kiwi_tall
    python benchmarks/shield_envs.py --rounds 20 --steps 5000 --robot kiwi

``kiwi perf`` takes the envs' ratios from three rounds of 20,000 steps. On a
machine whose speed drifts within a minute, three rounds leave a ratio a few
per cent either way; many short rounds (each env once per round, the ratio
taken within the round, then the median over rounds) pin it down. The same
random actions for every env (``TimedEnv``, seed 0), CPU time of this process.
Prints each shield's median steps/s, and the median and quartiles of its
ratio to the reserve env's.
"""

from __future__ import annotations

import argparse
import os
import statistics
from collections.abc import Sequence

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from kiwi_tools.perf.config import SHIELDS
from kiwi_tools.perf.envs import SHIELD_ENV_GOAL, TimedEnv, in_rounds
from kiwi_tools.perf.timing import one_core

#: The shields timed by default: every shield of ``kiwi perf`` but the QP peer (40 s a pass).
DEFAULT = tuple(s for s in SHIELDS if s != "qp")


def main(argv: Sequence[str] | None = None) -> int:
    """Time the envs in rounds and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="kiwi_tall")
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--steps", type=int, default=2000, help="env steps per env and round")
    ap.add_argument("--shields", default=",".join(DEFAULT), help="comma-separated; reserve is always timed")
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.steps < 1:
        ap.error("--rounds and --steps must be at least 1")
    shields = list(dict.fromkeys(["reserve", *[s for s in args.shields.split(",") if s]]))
    with one_core() as core:
        envs = {s: TimedEnv("KiwiDrive-v0", args.steps, 0, robot=args.robot, shield=s) for s in shields}
        try:
            rates = in_rounds({s: e.run for s, e in envs.items()}, args.rounds)
        finally:
            for e in envs.values():
                e.close()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"KiwiDrive-v0, robot {args.robot}: {args.rounds} rounds of {args.steps:,} steps, "
        f"pinned to core {core.get('pinned')}, load average {load:.2f} at the end"
    )
    print("| shield | steps/s (median) | / reserve (median of rounds) | quartiles | rounds ≥ 0.9 |")
    print("|---|---:|---:|---|---:|")
    base = rates["reserve"]
    for s in shields:
        r = [float(v) for v in rates[s] if v is not None]
        ratios = [float(a) / float(b) for a, b in zip(rates[s], base, strict=True) if a and b]
        q1, _, q3 = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else (ratios[0],) * 3
        q2 = statistics.median(ratios)
        above = sum(x >= SHIELD_ENV_GOAL for x in ratios)
        print(f"| {s} | {statistics.median(r):,.0f} | {q2:.3f} | {q1:.3f}–{q3:.3f} | {above}/{len(ratios)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
