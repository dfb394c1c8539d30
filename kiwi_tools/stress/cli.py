"""``kiwi stress``: every shield against random full-stick commands, on presets and on random robots.

One rollout drives ``KiwiDrive-v0`` (``--env KiwiDriveObstacles-v0``: among
obstacles; no time limit) for ``steps`` control
steps with random corner actions: each axis of the action is ±1, redrawn
every ``switch_every`` steps (1: bang-bang every step, the hardest case for
the acceleration limits; 15: held long enough to reach top speed). The action
stream is seeded by (seed, robot) only, so every shield and both sensing
modes see the same commands. A tipover, a collision or a success ends the
episode and the env is reset (only the first reset is seeded); the rollout
goes on until ``steps``.

Robots: presets (``kiwi``, ``kiwi_tall``, ``omni4``) and ``generated`` random
ones from :func:`kiwi_env.generate.random_robots`. Sensing: ``clean``, or
``noisy`` (the env faults ``encoder_noise`` 0.3 rad/s and ``command_delay`` 1
step; the shield keeps its nominal model).

Per (robot, shield, switch, sensing) the table gives the share of steps with
a sliding wheel (and of those that were not collision steps), tipovers
without and with a collision, collisions, the mean speed and its ratio to
``constant-safe`` on the same commands; a worst case per shield follows.
``DIR/results.json`` holds the config, every robot (generated ones as
mappings :meth:`RobotSpec.from_mapping` reads back) and the rows;
``DIR/stress.png`` plots sliding, collisions, tipovers and speed per robot; ``DIR/rollouts.jsonl``
holds each rollout's row as it finished (``--resume`` runs only the rest of
an interrupted run). Results are identical for any ``--workers`` and
``--backend`` (``local`` process pool, or ``ray`` at ``--address``); one run
at a time writes to a ``--out``; Ctrl-C says what is saved, exit 130.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.jsonio import check_writable
from kiwi_model.config import ConfigError, FieldError, build, parse_yaml
from kiwi_tools.executor import WorkerLostError, backend_session, check_backend
from kiwi_tools.runfolder import add_run_arguments, streamed
from kiwi_tools.stress.config import DEFAULT_SHIELDS, ENVS, PRESETS, SENSING_FAULTS, StressConfig
from kiwi_tools.stress.outputs import write_outputs
from kiwi_tools.stress.results import format_table
from kiwi_tools.stress.runner import STREAM, open_folder, run_stress
from shields import SHIELD_NAMES

__all__ = ["add_parser", "config_from_args"]

#: StressConfig fields by the flag that sets them, for error messages.
_FLAGS = {
    "robots": "--robots",
    "generated": "--generated",
    "shields": "--shields",
    "switch_every": "--switch",
    "sensing": "--sensing",
    "steps": "--steps",
    "seed": "--seed",
    "workers": "--workers",
    "shield_params": "--shield-param",
    "tune_drives": "--default-drives",
    "env": "--env",
}


def add_parser(sub: Any) -> None:
    """Register ``kiwi stress``."""
    p = sub.add_parser(
        "stress",
        help="every shield against random full-stick commands, on presets and random robots",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--robots",
        action="append",
        help=f"robot presets or YAML paths, comma list or repeated (default {','.join(PRESETS)}; '' for none)",
    )
    p.add_argument("--generated", type=int, default=None, help="random robots (default 20; 2 with --quick)")
    p.add_argument(
        "--shields",
        action="append",
        help=f"comma list or repeated (default {','.join(DEFAULT_SHIELDS)}; any of: {', '.join(SHIELD_NAMES)}, "
        "nav2:PATH)",
    )
    p.add_argument("--switch", action="append", help="action periods in steps, comma list (default 1,15)")
    p.add_argument("--sensing", action="append", help=f"comma list of: {', '.join(SENSING_FAULTS)} (default both)")
    p.add_argument("--steps", type=int, default=None, help="control steps per rollout (default 1500; 300 with --quick)")
    p.add_argument("--seed", type=int, default=0, help="seeds robots, actions and resets (default 0)")
    p.add_argument("--workers", type=int, default=1, help="processes running rollouts (default 1)")
    p.add_argument(
        "--shield-param",
        action="append",
        default=[],
        metavar="SHIELD.KEY=VALUE",
        help="a shield parameter, e.g. reserve.k_mu=0.8 (repeatable; VALUE is YAML)",
    )
    p.add_argument(
        "--default-drives",
        action="store_true",
        help="every robot with the simulator's default drive gains (default: tuned to each robot, as kiwi validate)",
    )
    p.add_argument(
        "--env", default=None, help=f"one of: {', '.join(ENVS)} (default KiwiDrive-v0; obstacles: a layout per episode)"
    )
    p.add_argument("--out", default="out/stress", help="output folder (default out/stress)")
    p.add_argument("--quick", action="store_true", help="a small run: 2 generated robots, 300 steps")
    add_run_arguments(p, STREAM)
    p.set_defaults(func=_main)


def _split(values: Sequence[str] | None) -> list[str] | None:
    if values is None:
        return None
    return [v.strip() for text in values for v in text.split(",") if v.strip()]


def _periods(values: Sequence[str] | None) -> list[int] | None:
    items = _split(values)
    if items is None:
        return None
    try:
        return [int(v) for v in items]
    except ValueError:
        raise ConfigError("kiwi stress", "--switch", f"expected integers like 1,15, got {','.join(items)!r}") from None


def _shield_params(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    params: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        shield, dot, name = key.strip().partition(".")
        if not (sep and dot and shield and name):
            raise ConfigError("kiwi stress", "--shield-param", f"expected SHIELD.KEY=VALUE, got {item!r}")
        try:
            params.setdefault(shield, {})[name] = parse_yaml(value, f"--shield-param {item}")
        except ConfigError:
            raise ConfigError("kiwi stress", "--shield-param", f"{item!r}: VALUE does not parse as YAML") from None
    return params


def config_from_args(args: argparse.Namespace) -> StressConfig:
    """The :class:`StressConfig` the flags describe.

    Raises:
        ConfigError: naming the flag.
    """
    data: dict[str, Any] = {
        "robots": _split(args.robots),
        "shields": _split(args.shields),
        "switch_every": _periods(args.switch),
        "sensing": _split(args.sensing),
        "generated": args.generated if args.generated is not None else (2 if args.quick else None),
        "steps": args.steps if args.steps is not None else (300 if args.quick else None),
        "seed": args.seed,
        "workers": args.workers,
        "shield_params": _shield_params(args.shield_param),
        "tune_drives": not args.default_drives,
        "env": args.env,
    }
    data = {k: v for k, v in data.items() if v is not None}
    try:
        return build(StressConfig, data, "kiwi stress")
    except (ConfigError, FieldError) as exc:
        head = exc.field.split("[")[0].split(".")[0]
        raise ConfigError("kiwi stress", _FLAGS.get(head, exc.field), exc.problem) from None


def _main(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    check_backend(args.backend, args.address, "kiwi stress")
    out = check_writable(Path(args.out), "--out", "kiwi stress")  # before any rollout runs
    t0 = time.perf_counter()
    session = backend_session(args.backend, args.address, cfg.workers, "kiwi stress")
    outcome = streamed(
        session,
        lambda: open_folder(cfg, out, args.resume),
        lambda folder: run_stress(cfg, backend=args.backend, address=args.address, folder=folder),
        lambda res: write_outputs(out, res),  # results and figure
        "kiwi stress",
        "rollout",
        (WorkerLostError,),
    )
    if isinstance(outcome, int):
        return outcome
    result, paths = outcome
    print(format_table(result))
    print(f"\n{len(result.rows)} rollouts in {time.perf_counter() - t0:.1f} s; wrote {', '.join(map(str, paths))}")
    return 0
