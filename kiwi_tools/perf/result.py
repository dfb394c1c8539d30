"""One ``kiwi perf`` run: every measurement on one core, with the machine's state, as a result."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from .coldstart import cold_rows
from .config import PerfConfig, Row
from .costs import qp_rows, shield_rows, sim_rows
from .envs import env_rows, share_rows
from .peer import peer_rows
from .timing import one_core
from .training import training_rows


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


#: The measurements of one run, in table order (the names :func:`measure` takes in ``sections``).
SECTIONS: tuple[str, ...] = ("envs", "peer", "shields", "qp", "simulator", "step breakdown", "cold start", "training")


def _sections(cfg: PerfConfig, peer_python: str | Path | None, res: PerfResult) -> dict[str, Callable[[], list[Row]]]:
    """Each section's measurement; the QP ratio reads what an earlier section put in ``res`` (None if not run)."""
    return {
        "envs": lambda: env_rows(cfg),
        "peer": lambda: peer_rows(cfg, peer_python),  # our three envs and the peer, in rounds
        "shields": lambda: shield_rows(cfg),
        "qp": lambda: qp_rows(cfg, _value(res, "shield.reserve.1")),
        "simulator": lambda: sim_rows(cfg),
        "step breakdown": lambda: share_rows(cfg),
        "cold start": lambda: cold_rows(cfg),
        "training": lambda: training_rows(cfg),
    }


def measure(
    cfg: PerfConfig,
    peer_python: str | Path | None = None,
    log: Callable[[str], None] | None = None,
    sections: Iterable[str] = SECTIONS,
) -> PerfResult:
    """Run the measurements of ``cfg`` on one core.

    Args:
        cfg: the sizes of the run.
        peer_python: the interpreter holding gym-pusht (the peer is reported missing without it).
        log: hears progress, one line per section.
        sections: which of :data:`SECTIONS` to run (default: all); they run in table order.

    Returns:
        The rows with the machine's state (versions, cores, load average, seconds per section).

    Raises:
        ValueError: a section name not in :data:`SECTIONS`.
    """
    wanted = set(sections)
    unknown = sorted(wanted - set(SECTIONS))
    if unknown:
        raise ValueError(f"unknown perf section(s) {', '.join(map(repr, unknown))}; choose from: {', '.join(SECTIONS)}")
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
        for name, fn in _sections(cfg, peer_python, res).items():
            if name not in wanted:
                continue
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
