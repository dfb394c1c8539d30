"""Every entry point is a ``kiwi`` subcommand."""

from __future__ import annotations

import pytest

from kiwi_tools.cli import FORWARDED, SUBCOMMANDS, build_parser, main


def test_every_subcommand_is_listed():
    names = set(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    assert {m.split(".")[-1] for m in SUBCOMMANDS} | set(FORWARDED) == names


@pytest.mark.parametrize("name", sorted(FORWARDED))
def test_forwarded_subcommand_reaches_its_module_parser(name, capsys):
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_forwarded_subcommand_passes_arguments_through(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["optimal", "--robot"])  # the module's own parser: a flag without its value
    assert exc.value.code == 2
    assert "--robot" in capsys.readouterr().err


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.startswith("kiwi 0.")


@pytest.mark.parametrize("name", ["stress", "train", "benchmark", "limits", "evaluate", "perf"])
def test_help_shows_no_restructuredtext(name, capsys):
    with pytest.raises(SystemExit):
        main([name, "--help"])
    out = capsys.readouterr().out
    assert "``" not in out and ":class:`" not in out and ":func:`" not in out, out
