"""Results are written whole or not at all, and an unwritable --out is found before any work."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from agents.jsonio import check_writable, write_json, write_text
from kiwi_model.config import ConfigError


def test_a_failed_write_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "results.json"
    write_json(path, {"episodes": [1, 2, 3]})
    before = path.read_bytes()

    real_write = Path.write_text

    def disk_full(self, text, *args, **kwargs):  # half the bytes land, then the disk is full
        real_write(self, text[: len(text) // 2], *args, **kwargs)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_text", disk_full)
    with pytest.raises(OSError, match="No space"):
        write_json(path, {"episodes": list(range(1000))})
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert json.loads(path.read_text()) == {"episodes": [1, 2, 3]}
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # no temporary left behind


def test_interrupted_write_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "summary.csv"
    write_text(path, "old\n")

    def interrupted(self, text, *args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_text(path, "new\n")
    monkeypatch.undo()
    assert path.read_text() == "old\n" and len(list(tmp_path.iterdir())) == 1


def test_check_writable(tmp_path):
    assert check_writable(tmp_path / "a" / "b", "--out", "kiwi benchmark").is_dir()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match="--out: cannot write"):
        check_writable(blocker / "sub", "--out", "kiwi benchmark")


@pytest.mark.parametrize("command", ["benchmark", "stress"])
def test_unwritable_out_fails_first_with_exit_2(tmp_path, command):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = subprocess.run(
        [sys.executable, "-m", "kiwi_tools.cli", command, "--out", str(blocker / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "--out: cannot write" in proc.stderr and "Traceback" not in proc.stderr
    assert "episodes in" not in proc.stdout and "rollouts in" not in proc.stdout  # nothing ran


def test_a_written_file_has_an_ordinary_mode(tmp_path):
    import os
    import stat

    path = tmp_path / "results.json"
    write_json(path, {})
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    path.chmod(0o640)
    write_json(path, {"again": 1})
    assert stat.S_IMODE(path.stat().st_mode) == 0o640  # a replaced file keeps its mode
