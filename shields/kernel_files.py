"""The check that keeps numba's cache honest about the files a kernel compiles in.

numba's cache checks only the file of each cached function, while a kernel
module compiles the helpers of other files into its own cached code. Each
such module records those files' SHA-256 and calls :func:`check_recorded`
at import: when a file changed, it refuses to load and says which line to
set, which renews the module's cache.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["check_recorded", "file_sha256"]

_ROOT = Path(__file__).resolve().parent.parent


def file_sha256(path: str) -> str:
    """SHA-256 of a file of the project, ``path`` relative to its root (``shields/sigma_numba.py``)."""
    return hashlib.sha256((_ROOT / path).read_bytes()).hexdigest()


def check_recorded(recorded: str, path: str, constant: str, module: str) -> None:
    """Refuse to load ``module`` if it recorded another SHA-256 of ``path`` in ``constant`` than the file's.

    Raises:
        RuntimeError: the file changed since (the message says which line to set).
    """
    actual = file_sha256(path)
    if recorded != actual:
        raise RuntimeError(
            f"{path} changed since {module} recorded it: set {constant} = {actual!r} "
            f"in {module} (numba checks only a kernel's own file, so its cached code would be stale)"
        )
