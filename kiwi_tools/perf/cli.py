"""``kiwi perf``: the command line (arguments, the run, the table, ``DIR/perf.json``, the profile)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .config import PerfConfig
from .envs import profile_env
from .result import measure
from .text import format_table


def run(args: argparse.Namespace) -> int:
    """``kiwi perf``."""
    make = PerfConfig.quick if args.quick else PerfConfig
    cfg = make(robot=args.robot)
    res = measure(cfg, args.peer_python, log=lambda msg: print(msg, file=sys.stderr, flush=True))
    table = format_table(res)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "perf.json").write_text(json.dumps(res.to_json(), indent=2, allow_nan=True) + "\n")
    print(f"\nwrote {out / 'perf.json'}")
    if args.profile:
        print("\ncProfile of KiwiDrive-v0 (reserve), by own time:\n")
        print(profile_env(cfg, args.profile))
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``kiwi perf``."""
    p = subparsers.add_parser(
        "perf",
        help="measure env steps/s, shield and simulator costs beside a peer env and a QP shield",
        description="One run: env steps/s (every shield, obstacles, CartPole-v1, gym-pusht PushT-v0 in a "
        "peer interpreter), λ/σ and every shield's µs per call (1 robot and batches), QPShield, the "
        "simulator per step and substep, the shield's share of an env step, the cold start (a fresh "
        "interpreter's imports and first step) and the env's share of a small PPO learn(); each goal "
        "beside its figure. Prints a table, writes DIR/perf.json.",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="2k env steps, one repeat, no 100k batch, no compiling cold start (a minute or two)",
    )
    p.add_argument("--out", default="out/perf", metavar="DIR", help="folder for perf.json (default: out/perf)")
    p.add_argument(
        "--peer-python",
        default=".venv-peer/bin/python",
        metavar="PATH",
        help="interpreter with gym-pusht 0.1.8 for the PushT-v0 peer (default: .venv-peer/bin/python, "
        "made by `make peer-venv`)",
    )
    p.add_argument("--robot", default="kiwi_tall", metavar="NAME", help="robot preset (default: kiwi_tall)")
    p.add_argument(
        "--profile", type=int, default=0, metavar="N", help="also print the env step's top N functions (cProfile)"
    )
    p.set_defaults(func=run)
    return p
