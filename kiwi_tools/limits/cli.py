"""``kiwi limits``: the command line (arguments, checking ``--twist``, printing, writing the figures or Nav2 blocks)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from kiwi_model.config import ConfigError, file_label
from kiwi_model.spec import RobotSpec, load_robot
from shields.reserve import velocity_reserve

from .plots import write_figures
from .table import limits_table
from .text import format_table, nav2_blocks, twist_text


def _check_twist(spec: RobotSpec, twist: list[float] | None) -> np.ndarray | None:
    if twist is None:
        return None
    q = np.asarray(twist, dtype=float)
    if not np.all(np.isfinite(q)):
        raise ConfigError("--twist", "", f"expected three finite numbers VX VY W, got {twist}")
    lam = float(velocity_reserve(spec, q))
    if lam < 1.0:
        raise ConfigError(
            "--twist",
            "",
            f"{twist_text(q)} is beyond the wheel speed limit (λ = {lam:.3f} < 1); "
            f"the fastest twist in that direction is {np.round(lam * q, 3).tolist()}",
        )
    return q


def _nav2(spec: RobotSpec, show: bool, out: str | None) -> None:
    """Print the boxes as Nav2 blocks (one YAML document each) and/or write one file per box."""
    blocks = nav2_blocks(spec)
    if show:
        print("---\n".join(blocks.values()), end="")
    if out is not None:
        folder = Path(out)
        if folder.exists() and not folder.is_dir():
            raise ConfigError("--nav2-out", "", f"{folder} is a file; give a folder for the YAML files")
        folder.mkdir(parents=True, exist_ok=True)
        for name, text in blocks.items():
            path = folder / f"{spec.name or 'robot'}-{name}.yaml"
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")


def run(args: argparse.Namespace) -> int:
    """Print the table and (unless ``--no-plots``) write the figures; or, with ``--nav2``/``--nav2-out``, the boxes."""
    spec = load_robot(args.robot)
    if args.nav2 or args.nav2_out is not None:
        _nav2(spec, args.nav2, args.nav2_out)
        return 0
    twist = _check_twist(spec, args.twist)
    print(format_table(limits_table(spec, twist)))
    if not args.no_plots:
        # The robot's name is a label from its file: made safe before it names a folder.
        out = Path(args.out) if args.out else Path("out") / "limits" / file_label(spec.name, "robot")
        paths = write_figures(spec, out, twist)
        print("\nFigures:")
        for p in paths:
            print(f"  {p}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``kiwi limits``."""
    p = subparsers.add_parser(
        "limits",
        help="print a robot's speed/acceleration limits and draw its velocity and acceleration spaces",
        description="Top speeds (λ), acceleration limits (σ) with what binds, tipover limits and the "
        "constant-limit boxes of a robot; writes phase-space PNGs.",
    )
    p.add_argument("--robot", required=True, metavar="NAME_OR_PATH", help="a preset name or a robot YAML path")
    p.add_argument(
        "--twist",
        nargs=3,
        type=float,
        metavar=("VX", "VY", "W"),
        help="also give acceleration limits at this twist [m/s, m/s, rad/s] (default: rest only)",
    )
    p.add_argument("--out", metavar="DIR", help="folder for the PNGs (default: out/limits/<robot>)")
    p.add_argument("--no-plots", action="store_true", help="print the table only")
    p.add_argument(
        "--nav2",
        action="store_true",
        help="print the constant-safe and constant-datasheet boxes as Nav2 velocity_smoother blocks "
        "(instead of the table and figures)",
    )
    p.add_argument(
        "--nav2-out",
        metavar="DIR",
        help="write those blocks to DIR/<robot>-constant-safe.yaml and DIR/<robot>-constant-datasheet.yaml "
        "(for kiwi benchmark --shield nav2:FILE)",
    )
    p.set_defaults(func=run)
    return p
