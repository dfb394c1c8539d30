"""Evaluate a trained policy: ``kiwi evaluate MODEL``.

Runs ``--episodes`` deterministic episodes of ``KiwiDrive-v0`` (episode i
reset with seed ``--seed + i``, so every policy sees the same starts and
goals) and prints the success rate, the mean and median time-to-goal over the
successful episodes, and the violations: tipovers, sliding-wheel steps and
collisions.

The robot and shield default to the ones the policy was trained with (read
from the ``config.yaml`` beside the model, as ``kiwi train`` writes it), else
``kiwi_tall`` and ``reserve``; pass ``--shield`` to run a policy through
another shield.

MODEL is a policy folder (``policy.safetensors`` and the ``config.yaml`` that
rebuilds its network and records its SHA-256), its ``policy.safetensors``, or
the ``model.zip`` beside them, which is then not opened. Any other SB3 zip is
refused when it holds pickled objects (unpickling runs any code they carry):
convert one you trust with ``kiwi export-policy ZIP --trust-pickle``, or pass
``--trust-pickle`` to load it with SB3 anyway (a warning).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from agents.evaluate.policy import evaluate_model, format_result
from agents.jsonio import write_json

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``kiwi evaluate``."""
    p = sub.add_parser(
        "evaluate",
        help="success rate, time-to-goal and violations of a trained policy",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("model", metavar="MODEL", help="a policy folder, its policy.safetensors or model.zip (kiwi train)")
    p.add_argument("--episodes", type=int, default=100, help="seeded episodes (default 100)")
    p.add_argument("--robot", default=None, help="robot preset or YAML path (default: as trained)")
    p.add_argument("--shield", default=None, help="shield (default: as trained)")
    p.add_argument("--env", default=None, help="environment id (default: as trained)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    p.add_argument("--json", default=None, metavar="PATH", help="also write the result as JSON")
    p.add_argument(
        "--trust-pickle", action="store_true", help="load an SB3 zip that holds pickles (runs any code it carries)"
    )
    p.add_argument("--workers", type=int, default=1, help="processes running episodes (default 1; same result)")
    p.add_argument("--backend", default="local", help="local (a process pool, the default) or ray")
    p.add_argument("--address", default=None, help="a Ray cluster's address (with --backend ray)")
    # the kiwi command sets map_tasks to its executor (kiwi_tools.executor), which this layer cannot import
    p.set_defaults(func=_main, map_tasks=None)


def _main(args: argparse.Namespace) -> int:
    r = evaluate_model(
        args.model,
        args.episodes,
        args.robot,
        args.shield,
        args.env,
        args.seed,
        args.trust_pickle,
        workers=args.workers,
        map_tasks=args.map_tasks,
        backend=args.backend,
        address=args.address,
    )
    print(format_result(r))
    if args.json:
        write_json(Path(args.json), r)
    return 0
