"""Validate the simulator against the model's acceleration reserve σ (and a few other truths), on any robot.

The ``kiwi validate`` command line (also ``python -m kiwi_tools.validate``):
the argument parser and the printing loop; the work is in
:mod:`kiwi_tools.validate.verdict` and the text in :mod:`kiwi_tools.validate.report`.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

from kiwi_model.spec import load_robot
from kiwi_tools.validate.report import format_verdict, print_robot
from kiwi_tools.validate.verdict import validate_generated, validate_robot


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (0 = every check inside the model passed)."""
    ap = argparse.ArgumentParser(prog="kiwi validate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", action="append", help="robot preset or YAML (repeatable; default kiwi_tall and kiwi)")
    ap.add_argument("--generated", type=int, default=None, metavar="N", help="validate N random robots instead")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random robots (with --generated)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes for --generated")
    ap.add_argument("--out", type=Path, default=None, help="folder for the polar PNG (default: no plot)")
    ap.add_argument("--quick", action="store_true", help="8 planar directions and coarser onset search")
    ap.add_argument("--realistic", action="store_true", help="validate the realistic sim (mu_k < mu_s, rollers)")
    args = ap.parse_args(argv)
    if args.generated is not None:
        if args.robot:
            ap.error("--robot and --generated exclude each other")
        return _main_generated(args.generated, args.seed, args.quick, args.realistic, args.jobs)
    failures = 0
    for name in args.robot or ["kiwi_tall", "kiwi"]:
        v = validate_robot(load_robot(name), quick=args.quick, realistic=args.realistic, progress=True)
        print_robot(v, args.realistic, args.out)
        failures += len(v.reasons)
    print(f"\n{'all checks passed' if failures == 0 else f'{failures} check(s) FAILED'}")
    return 0 if failures == 0 else 1


def _main_generated(count: int, seed: int, quick: bool, realistic: bool, jobs: int) -> int:
    t0 = time.perf_counter()
    sim = "realistic" if realistic else "model-matching"
    print(f"validating {count} random robots (seed {seed}, {'quick' if quick else 'full'} sizes, {sim} sim)")
    verdicts = validate_generated(seed, count, jobs=jobs, quick=quick, realistic=realistic)
    for v in verdicts:
        print(format_verdict(v))
    counts = {s: sum(v.status == s for v in verdicts) for s in ("pass", "outside", "fail")}
    print(
        f"\n{counts['pass']} pass, {counts['outside']} outside the model, {counts['fail']} FAIL "
        f"of {count} robots in {time.perf_counter() - t0:.0f} s"
    )
    return 0 if counts["fail"] == 0 else 1
