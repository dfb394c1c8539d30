"""Cost of the σ evaluation and of one ReserveShield step, single and batched: ``kiwi perf``'s shield rows alone.

Run: ``python benchmarks/bench_reserve.py [--robot kiwi_tall] [--quick]``. Prints
the ``shield`` rows of the ``kiwi perf`` table (µs per call for one robot, µs
per robot for batches of 100, 10,000 and 100,000; wall-clock medians on one
pinned core). The measurement is :func:`kiwi_tools.perf.shield_rows`, the
same code ``kiwi perf`` runs, so the two never disagree on method. A
measurement, not a test.
"""

from __future__ import annotations

import argparse
import sys

from kiwi_tools.perf import PerfConfig, format_table, measure


def main(argv: list[str] | None = None) -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="kiwi_tall")
    ap.add_argument("--quick", action="store_true", help="kiwi perf --quick's sizes (no 100k batch)")
    args = ap.parse_args(argv)
    cfg = (PerfConfig.quick if args.quick else PerfConfig)(robot=args.robot)
    res = measure(cfg, sections=("shields",), log=lambda msg: print(msg, file=sys.stderr, flush=True))
    print(format_table(res))


if __name__ == "__main__":
    main()
