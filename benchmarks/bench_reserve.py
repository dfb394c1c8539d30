"""Cost of one λ/σ evaluation and of one ReserveShield step, single and batched.

Run: ``python benchmarks/bench_reserve.py [--robot kiwi_tall]``. Prints µs per
call (median of several repeats). A measurement, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import timeit

import numpy as np

from kiwi_model import load_robot
from shields import ReserveShield, acceleration_reserve, velocity_reserve


def _median_us(fn, number: int, repeat: int = 5) -> float:
    return statistics.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robot", default="kiwi_tall")
    args = ap.parse_args()
    spec = load_robot(args.robot)
    rng = np.random.default_rng(0)
    shield = ReserveShield(spec)
    print(f"robot {spec.name}: µs per call (median of 5)")
    print(f"{'what':<34}{'N':>8}{'per call':>12}{'per robot':>12}")
    for n in (1, 100, 10_000, 100_000):
        shape = (3,) if n == 1 else (n, 3)
        q = rng.normal(size=shape) * 0.3
        xi = rng.normal(size=shape)
        reps = max(1, 20_000 // n)
        for label, fn in (
            ("velocity_reserve", lambda q=q: velocity_reserve(spec, q)),
            ("acceleration_reserve", lambda q=q, xi=xi: acceleration_reserve(spec, q, xi)),
            ("ReserveShield.filter", lambda q=q, xi=xi: shield.filter(q, None, xi, 0.02)),
        ):
            us = _median_us(fn, reps)
            print(f"{label:<34}{n:>8}{us:>12.1f}{us / n:>12.3f}")


if __name__ == "__main__":
    main()
