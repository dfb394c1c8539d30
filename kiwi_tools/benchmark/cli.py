"""The time-to-goal benchmark: ``kiwi benchmark``.

For every robot × shield × agent, it drives the default suite and records
per episode: success, time-to-goal, sliding-wheel steps, tipover, collision,
final odometry error, mean λ and σ use, the time-optimal reference time and
the ratio to it. The suite (``configs/benchmark/default.yaml``):

* open arena: from rest, ``directions`` goal directions (every 360°/n from
  the body's +x, i.e. from wheel 0) × ``distances``; start and goal placed
  symmetrically about the arena's centre so every move fits, heading fixed
  at 0 at the start so the direction relative to the wheels is what varies;
* ``obstacle_layouts`` seeded layouts of ``KiwiDriveObstacles-v0`` (start,
  goal and obstacles drawn from the seed).

Outputs in ``--out`` (default ``out/benchmark``):

``results.json``
    ``{"schema": 1, "config": {...}, "episodes": [record, ...]}``, one record
    per episode with the keys :data:`RECORD_FIELDS` (times in s, NaN written
    as null for episodes that did not reach the goal).
``summary.csv``
    one row per robot × shield × agent × suite (the printed table).
``time_to_goal.png``, ``direction.png``, ``trajectories.png``, ``reserves.png``
    time-to-goal by shield; time-to-goal against goal direction (the front-
    vs rear-wheel-driven effect); the same goal's path under each shield; λ
    and σ over one episode.

``episodes.jsonl``
    each episode's record as it finishes (one JSON line, on disk at once),
    after a header with the config's SHA-256: an interrupted run keeps what
    finished, and the same command with ``--resume`` runs only the rest.

Episodes run in ``--workers`` processes (``--backend local``) or as Ray
tasks (``--backend ray``, on a local Ray or the cluster at ``--address``);
records are put back in suite order, so ``results.json`` does not depend on
the worker count, the backend or the interruptions. One run at a time writes
to an ``--out`` (``.lock``); Ctrl-C stops it, says what is saved, exit 130.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from agents.jsonio import check_writable
from kiwi_model.config import ConfigError
from kiwi_tools.benchmark.config import BenchmarkConfig
from kiwi_tools.benchmark.outputs import PLOT_ALL, write_outputs
from kiwi_tools.benchmark.results import format_table
from kiwi_tools.benchmark.runner import STREAM, open_folder, run_benchmark
from kiwi_tools.executor import WorkerLostError, backend_session, check_backend
from kiwi_tools.runfolder import add_run_arguments, streamed
from kiwi_tools.warm_call import WarmCall
from shields import SHIELD_NAMES

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``kiwi benchmark``."""
    p = sub.add_parser(
        "benchmark",
        help="the time-to-goal benchmark: robots x shields x agents, in the open arena and among obstacles",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", default=None, help="preset name or YAML path (default: configs/benchmark/default.yaml)")
    p.add_argument("--robot", action="append", help="robot preset or YAML path (repeatable; replaces the config's)")
    p.add_argument(
        "--shield",
        action="append",
        help=f"shield (repeatable): {', '.join(SHIELD_NAMES)}, or nav2:PATH (a Nav2 velocity_smoother file)",
    )
    p.add_argument("--agent", action="append", help="goto or ppo:PATH (repeatable)")
    p.add_argument("--workers", type=int, default=1, help="processes running episodes (default 1)")
    p.add_argument("--out", default="out/benchmark", help="output folder (default out/benchmark)")
    p.add_argument("--no-reference", action="store_true", help="skip the time-optimal reference")
    p.add_argument("--quick", action="store_true", help="a small suite: 8 directions, 2 layouts")
    p.add_argument(
        "--faults",
        action="store_true",
        help="the fault suite (configs/benchmark/faults.yaml unless --config): faults x reserve margins",
    )
    add_run_arguments(p, STREAM)
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise ConfigError("kiwi benchmark", "--workers", f"must be >= 1, got {args.workers}")
    over: dict[str, Any] = {
        "robots": args.robot,
        "shields": args.shield,
        "agents": args.agent,
    }
    if args.no_reference:
        over["reference"] = False
    if args.quick:
        over.update(directions=8, obstacle_layouts=2)
    config = args.config or ("faults" if args.faults else None)
    cfg = BenchmarkConfig.load(config, **over)
    check_backend(args.backend, args.address, "kiwi benchmark")
    out = check_writable(Path(args.out), "--out", "kiwi benchmark")  # before any episode runs
    t0 = time.perf_counter()
    session = backend_session(args.backend, args.address, args.workers, "kiwi benchmark")
    # With workers to spare, matplotlib is imported in a process of its own while the policies load (one
    # core) and the episodes run; it draws the figures at the end. Forked before the run folder is locked.
    with WarmCall(*PLOT_ALL, start=args.workers > 1) as figures:
        outcome = streamed(
            session,
            lambda: open_folder(cfg, out, args.resume),
            lambda folder: run_benchmark(
                cfg, workers=args.workers, backend=args.backend, address=args.address, folder=folder
            ),
            lambda res: write_outputs(out, cfg, *res, workers=args.workers, figures=figures),
            "kiwi benchmark",
            "episode",
            (WorkerLostError,),
        )
    if isinstance(outcome, int):
        return outcome
    (records, rows), _ = outcome
    print(format_table(rows))
    print(f"\n{len(records)} episodes in {time.perf_counter() - t0:.1f} s; results in {out}/")
    return 0
