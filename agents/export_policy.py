"""Convert an SB3 zip into weights that load without unpickling: ``kiwi export-policy ZIP --trust-pickle``.

Writes ``policy.safetensors`` (tensors only) beside the zip, or into
``--out``, and a ``config.yaml`` that rebuilds the network and records the
weights' SHA-256 (``kiwi evaluate`` and ``kiwi benchmark`` check it on every
load). The robot, shield and env come from the ``config.yaml`` already beside
the zip (``kiwi train`` writes one), else from ``--robot``, ``--shield``,
``--env`` (default kiwi_tall, reserve, KiwiDrive-v0). Nothing is written
unless the rebuilt network has the zip's observation and action spaces and
gives its actions bit for bit.

Reading the zip unpickles its ``data`` entry, which runs any code it carries:
``--trust-pickle`` says you trust whoever made the file (a ``model.zip`` from
your own ``kiwi train`` or rl-zoo3 run); without it a zip holding pickles is
refused. Do it once; then give the folder to ``kiwi evaluate`` or
``kiwi benchmark --agent ppo:FOLDER/policy.safetensors``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from agents.policy_io import export_policy
from kiwi_model.config import ConfigError

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """``kiwi export-policy ZIP [--trust-pickle] [--out DIR] [--robot R] [--shield S] [--env E]``."""
    text = (__doc__ or "").replace("``", "")  # --help shows the literals plain
    p = argparse.ArgumentParser(
        prog="kiwi export-policy", description=text, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("model", metavar="ZIP", help="an SB3 zip (model.zip)")
    p.add_argument("--trust-pickle", action="store_true", help="unpickle the zip (runs any code it carries)")
    p.add_argument("--out", default=None, help="folder to write to (default: the zip's)")
    p.add_argument("--robot", default=None, help="robot it was trained on, when no config.yaml says (kiwi_tall)")
    p.add_argument("--shield", default=None, help="shield it was trained with, when no config.yaml says (reserve)")
    p.add_argument("--env", default=None, help="env id it was trained on, when no config.yaml says (KiwiDrive-v0)")
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    folder = export_policy(args.model, args.trust_pickle, args.out, args.robot, args.shield, args.env)
    print(f"wrote {folder / 'policy.safetensors'} and {folder / 'config.yaml'}")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except ConfigError as exc:
        print(f"kiwi export-policy: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
