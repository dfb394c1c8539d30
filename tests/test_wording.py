"""What the project ships speaks of the project only: no work-tracking words in docs, code, configs or help texts."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: words of how the work was organised, not of what the project does
INTERNAL = re.compile(
    r"closing note|\b(?:this|previous|next|last|a later) session\b|\bsession \d+|\bsessions\b|\btask \d+|\bissue #?\d+",
    re.IGNORECASE,
)
PACKAGES = ("kiwi_model", "shields", "kiwi_env", "agents", "kiwi_tools")


def _shipped_text_files() -> list[Path]:
    files = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "Makefile", ROOT / "pyproject.toml"]
    files += sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "configs").rglob("*.yaml"))
    files += sorted((ROOT / "benchmarks").glob("*.py"))
    for package in PACKAGES:
        files += sorted((ROOT / package).rglob("*.py"))
    return files


def test_docs_code_and_configs_use_no_internal_words():
    found = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in _shipped_text_files()
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
        if INTERNAL.search(line)
    ]
    assert not found, "\n".join(found)


@pytest.mark.parametrize(
    "command", ["", "benchmark", "stress", "sweep", "limits", "perf", "train", "evaluate", "validate", "curves"]
)
def test_help_texts_use_no_internal_words(command):
    argv = [sys.executable, "-m", "kiwi_tools.cli", *([command] if command else []), "--help"]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert not INTERNAL.search(out.stdout), out.stdout


def test_the_check_sees_internal_words():
    for text in ("see the closing note", "as in session 3's plan", "fixed in issue 12", "task 7 left this"):
        assert INTERNAL.search(text), text
    assert not INTERNAL.search("scope='session' fixtures and a Ray session object")
