"""The ``kiwi`` command line: ``kiwi limits``, ``kiwi benchmark``, ``kiwi train``, ``kiwi sweep``, ``kiwi stress``, ...

Each subcommand lives in its own module, which provides ``add_parser(subparsers)``
registering an ``argparse`` parser whose ``func`` default runs it. Errors in
user input (:class:`kiwi_env.ConfigError`) are printed as one line, exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import re
import sys

from kiwi_model.config import ConfigError

#: subcommand modules, in the order ``kiwi --help`` lists them.
SUBCOMMANDS: tuple[str, ...] = (
    "kiwi_tools.limits",
    "kiwi_tools.benchmark",
    "agents.train",
    "kiwi_tools.sweep",
    "agents.evaluate",
    "kiwi_tools.perf",
    "kiwi_tools.stress",
)


#: subcommands whose module keeps its own parser (``python -m MODULE`` works too): name -> (module, help).
FORWARDED: dict[str, tuple[str, str]] = {
    "validate": ("kiwi_tools.validate", "the simulator against the model's sigma, on presets or generated robots"),
    "optimal": ("agents.optimal", "precompute the time-optimal reference times"),
    "curves": ("kiwi_tools.curves", "learning curves over seeds from training records"),
    "video": ("kiwi_tools.video", "record a video of an episode, headless"),
    "render": ("kiwi_env.render", "render one frame of an episode to a PNG"),
    "export-policy": ("agents.export_policy", "convert an SB3 zip you trust into weights that load without unpickling"),
}


def plain(text: str | None) -> str | None:
    """A docstring as ``--help`` shows it: reStructuredText roles and literals as plain text."""
    if text is None:
        return None
    text = re.sub(r":[a-z]+:`~?([^`<]+?)(?: <[^>]+>)?`", r"\1", text)  # :func:`x` -> x
    text = text.replace("``", "")
    return text.replace("::\n", ":\n")


def _forward(module: str) -> object:
    def run(args: argparse.Namespace) -> int:
        return int(importlib.import_module(module).main(args.rest) or 0)

    return run


def _version() -> str:
    try:
        return importlib.metadata.version("kiwi-reserve")
    except importlib.metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The ``kiwi`` parser with every subcommand whose module is importable."""
    parser = argparse.ArgumentParser(prog="kiwi", description="kiwi-reserve: shielded control of omniwheel robots")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for mod_name in SUBCOMMANDS:
        try:
            mod = importlib.import_module(mod_name)
        except ModuleNotFoundError as exc:
            if exc.name == mod_name:
                continue  # subcommand not built yet
            raise
        mod.add_parser(sub)
    if "evaluate" in sub.choices:  # its episodes run on the tools' executor (agents cannot import it)
        from kiwi_tools.executor import map_in_session

        sub.choices["evaluate"].set_defaults(map_tasks=map_in_session)
    for p in sub.choices.values():
        p.description = plain(p.description)
    for name, (module, text) in FORWARDED.items():
        p = sub.add_parser(name, help=text, add_help=False, prefix_chars="\0")
        p.add_argument("rest", nargs=argparse.REMAINDER, help=f"arguments of python -m {module}")
        p.set_defaults(func=_forward(module))
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kiwi`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"kiwi {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"kiwi {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
