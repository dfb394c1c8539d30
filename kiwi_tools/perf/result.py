"""One ``kiwi perf`` run: every measurement on one core, with the machine's state, as a result."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .config import PerfConfig, Row
from .costs import qp_rows, shield_rows, sim_rows
from .envs import env_rows, share_rows
from .peer import peer_rows
from .timing import one_core


@dataclass
class PerfResult:
    """Everything one run measured."""

    config: PerfConfig
    meta: dict[str, Any] = field(default_factory=dict)
    rows: list[Row] = field(default_factory=list)

    def get(self, key: str) -> Row | None:
        """The row with this key, if measured."""
        return next((r for r in self.rows if r.key == key), None)

    def to_json(self) -> dict[str, Any]:
        """The JSON document (rows keyed by ``Row.key``, in table order)."""
        return {"schema": 1, "config": asdict(self.config), "meta": self.meta, "rows": [asdict(r) for r in self.rows]}


def measure(
    cfg: PerfConfig, peer_python: str | Path | None = None, log: Callable[[str], None] | None = None
) -> PerfResult:
    """Run every measurement of ``cfg`` on one core; ``log`` hears progress."""
    say = log or (lambda _msg: None)
    res = PerfResult(cfg)
    res.meta = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "load_before": list(os.getloadavg()),
    }
    with one_core() as cores:
        res.meta["cores"] = cores
        steps = [
            ("envs", lambda: env_rows(cfg)),
            ("peer", lambda: peer_rows(cfg, peer_python, _value(res, "env.KiwiDrive-v0.reserve"))),
            ("shields", lambda: shield_rows(cfg)),
            ("qp", lambda: qp_rows(cfg, _value(res, "shield.reserve.1"))),
            ("simulator", lambda: sim_rows(cfg)),
            ("step breakdown", lambda: share_rows(cfg)),
        ]
        for name, fn in steps:
            say(f"measuring {name} ...")
            t0 = time.perf_counter()
            res.rows.extend(fn())
            res.meta.setdefault("seconds", {})[name] = round(time.perf_counter() - t0, 2)
    res.meta["load_after"] = list(os.getloadavg())
    return res


def _value(res: PerfResult, key: str) -> float | None:
    """The value of the row with this key, None if it was not measured."""
    row = res.get(key)
    return None if row is None else row.value
