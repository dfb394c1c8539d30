"""PPO training runs over a grid: ``kiwi sweep CONFIG``.

CONFIG (a preset in ``configs/sweep/`` or a YAML path) gives the grid:
shields × robots × seeds × any field of the training config
(``configs/train/ppo.yaml``), on top of a ``base`` of settings shared by
every trial. Each trial runs what ``kiwi train`` runs, one thread and one
DummyVecEnv each, on ``--backend local`` (this process, or a pool of
``--workers`` processes) or ``--backend ray`` (a local Ray, or the cluster at
``--address``; on a cluster ``--out`` must be a filesystem every node sees).

Outputs in ``--out`` (default ``out/sweep/CONFIG``):

``trials/NAME/``
    what ``kiwi train`` writes (policy.safetensors, model.zip, config.yaml,
    safety_record.json, curves.json, logs/), its printed log (train.log) and,
    written last, the done marker ``trial.json`` (the trial's settings and record).
``sweep.jsonl``
    one record per finished trial, appended as each finishes: its grid point,
    the final evaluation's success rate and time-to-goal, the training's
    tipovers, sliding-wheel steps and collisions, the weights' SHA-256, the wall time.
``summary.csv``
    the records as a table, in trial order (printed too, with the means over seeds).
``curves.png`` (``curves-GROUP.png`` for each robot or other grid value)
    learning curves over seeds per shield: each seed thin, the IQM thick, with
    its 95 % bootstrap confidence band.

Ctrl-C stops the sweep (exit 130); ``--resume`` continues it: finished
trials are kept, the others run again from the start, and the records are
those of an uninterrupted sweep (all but the wall times).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from kiwi_model.config import resolve_config
from kiwi_tools.runfolder import add_run_arguments, stopped
from kiwi_tools.sweep.config import load_sweep
from kiwi_tools.sweep.outputs import format_tables
from kiwi_tools.sweep.runner import RECORDS_FILE, SweepStoppedError, run_sweep

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``kiwi sweep``."""
    p = sub.add_parser(
        "sweep",
        help="PPO training runs over a grid of shields, robots, seeds and training settings",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("config", metavar="CONFIG", help="sweep preset (configs/sweep/: smoke, default) or YAML path")
    p.add_argument("--workers", type=int, default=1, help="trials at once (local processes, or a local Ray's CPUs)")
    p.add_argument("--out", default=None, help="output folder (default out/sweep/CONFIG)")
    add_run_arguments(p, RECORDS_FILE)
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    sweep = load_sweep(args.config)
    out = Path(args.out) if args.out else Path("out/sweep") / resolve_config("sweep", args.config).stem
    try:
        result = run_sweep(
            sweep, out, backend=args.backend, address=args.address, workers=args.workers, resume=args.resume
        )
    except SweepStoppedError as exc:
        return stopped(exc.folder, exc.cause)
    print(format_tables(result.trials, result.records))
    for path in result.written:
        print(f"wrote {path}")
    return 0
