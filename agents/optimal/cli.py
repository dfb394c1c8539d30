"""Time-optimal reference moves: rest to rest, under MODEL.md's limits.

``kiwi optimal`` (also ``python -m agents.optimal``) solves the default
scenarios for each ``--robot`` into the reference cache and prints the table
of collocation against straight-line times. The first line above is its
``--help`` description.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.optimal.precompute import default_scenarios, precompute, table_text
from agents.optimal.trajectory import DEFAULT_INTERVALS

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """``kiwi optimal --robot NAME_OR_PATH ...``: precompute and print the table."""
    parser = argparse.ArgumentParser(prog="kiwi optimal", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--robot", action="append", help="preset name or YAML path (repeatable; default: kiwi, kiwi_tall)"
    )
    parser.add_argument("--n-intervals", type=int, default=DEFAULT_INTERVALS, help="collocation intervals")
    parser.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="cache file to read and write (default: the committed one, then the user's for new times)",
    )
    args = parser.parse_args(argv)
    rows = precompute(args.robot or ["kiwi", "kiwi_tall"], default_scenarios(), args.n_intervals, args.cache)
    print(table_text(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
