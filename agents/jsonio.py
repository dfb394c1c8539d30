"""Writing results: strict JSON, and every file written whole or not at all.

Each writer goes to a temporary file in the target's own folder and then
``os.replace``-s it over the target, so a full disk, a crash or Ctrl-C in the
middle of a write leaves the previous file as it was (a rename within one
filesystem is atomic). :func:`check_writable` lets a command find an
unwritable ``--out`` before it runs anything.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from kiwi_model.config import ConfigError

__all__ = ["atomic_path", "check_writable", "json_safe", "save_figure", "write_bytes", "write_json", "write_text"]


def json_safe(x: Any) -> Any:
    """``x`` with NaN/inf as None (no successful episode yet), tuples as lists and numpy scalars as Python ones."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, np.generic):
        return json_safe(x.item())
    return x


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path``; on a clean exit it replaces ``path``, on an error it is removed."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb") as fh:  # the bytes on disk before the name points at them
            os.fsync(fh.fileno())
        os.chmod(tmp, _mode_for(path))  # mkstemp makes it private; the result gets an ordinary file's mode
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _mode_for(path: Path) -> int:
    """The mode the replaced file had, or a new file's (0o666 less the umask)."""
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see the module docstring)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_json(path: Path, data: Any, indent: int | None = 1) -> None:
    """Write ``json_safe(data)`` to ``path`` atomically (with a final newline)."""
    write_text(path, json.dumps(json_safe(data), indent=indent) + "\n")


def save_figure(fig: Any, path: Path, **kwargs: Any) -> Path:
    """``fig.savefig`` to ``path`` atomically (the format from the suffix); returns ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kwargs)
    return path


def check_writable(out: Path, flag: str, source: str) -> Path:
    """Create ``out`` if needed and prove a file can be written there, before any work is done.

    Raises:
        ConfigError: naming ``flag``, when the folder cannot be made or written.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-check.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(source, flag, f"cannot write to {str(out)!r}: {exc.strerror or exc}") from None
    return out
