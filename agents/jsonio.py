"""Strict JSON for the records ``kiwi benchmark`` and ``kiwi train`` write."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["json_safe", "write_json"]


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


def write_json(path: Path, data: Any, indent: int | None = 1) -> None:
    """Write ``json_safe(data)`` to ``path`` (with a final newline)."""
    path.write_text(json.dumps(json_safe(data), indent=indent) + "\n")
