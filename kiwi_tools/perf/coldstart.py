"""Cold start: a fresh interpreter's imports and first env step, with the compiled kernels and without.

Each measurement runs in its own interpreter (this one, ``sys.executable``):
import Gymnasium and the envs, ``gym.make("KiwiDrive-v0")`` with the reserve
shield and ``reset``, then one ``step``; the row is the sum, its note the
parts. Three ways: the compiled kernels with numba's cache warm (what a
user sees after the first run), the reference implementations
(``KIWI_KERNELS=reference``), and the compiled kernels with an empty numba
cache (``NUMBA_CACHE_DIR`` set to a new folder: every kernel compiles).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import textwrap

from .config import PerfConfig, Row
from .timing import median

_SCRIPT = textwrap.dedent(
    """
    import json, sys, time
    t0 = time.perf_counter()
    import gymnasium as gym
    import kiwi_env  # noqa: F401
    t1 = time.perf_counter()
    env = gym.make(sys.argv[1], robot=sys.argv[2], shield="reserve")
    env.reset(seed=0)
    env.action_space.seed(0)
    action = env.action_space.sample()
    t2 = time.perf_counter()
    env.step(action)
    t3 = time.perf_counter()
    print(json.dumps({"import": t1 - t0, "make and reset": t2 - t1, "first step": t3 - t2}))
    """
)


def cold_start(
    robot: str, env_vars: dict[str, str], env_id: str = "KiwiDrive-v0"
) -> tuple[dict[str, float] | None, str]:
    """Seconds of each part in a fresh interpreter with ``env_vars`` set; (None, why) when it fails."""
    env = {**os.environ, **env_vars}
    try:
        out = subprocess.run(
            [sys.executable, "-c", _SCRIPT, env_id, robot], env=env, capture_output=True, text=True, timeout=900
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, f"did not run: {exc}"
    if out.returncode != 0:
        return None, (out.stderr.strip().splitlines() or ["no output"])[-1]
    return json.loads(out.stdout.strip().splitlines()[-1]), ""


def _row(key: str, what: str, parts: list[dict[str, float]], why: str) -> Row:
    if not parts:
        return Row(key, "cold start", what, None, "s", note=f"not measured: {why}")
    totals = [sum(p.values()) for p in parts]
    mid = parts[totals.index(sorted(totals)[len(totals) // 2])]  # the run whose total is the median
    note = ", ".join(f"{k} {v:.2f} s" for k, v in mid.items())
    return Row(key, "cold start", what, median(totals), "s", note=note)


def _measure(robot: str, env_vars: dict[str, str], repeats: int) -> tuple[list[dict[str, float]], str]:
    parts, why = [], ""
    for _ in range(repeats):
        got, why = cold_start(robot, env_vars)
        if got is None:
            return [], why
        parts.append(got)
    return parts, why


def cold_rows(cfg: PerfConfig) -> list[Row]:
    """Import + first step in fresh interpreters: compiled (cache warm), reference, compiled from an empty cache."""
    compiled = {"KIWI_KERNELS": "numba"}
    cold_start(cfg.robot, compiled)  # fills numba's cache if this is the first run since a change
    rows = []
    for key, what, env_vars in (
        ("cold.compiled", "import + first env step, compiled kernels (numba cache warm)", compiled),
        ("cold.reference", "import + first env step, reference kernels", {"KIWI_KERNELS": "reference"}),
    ):
        rows.append(_row(key, what, *_measure(cfg.robot, env_vars, cfg.cold_repeats)))
    if cfg.cold_compile:
        with tempfile.TemporaryDirectory(prefix="kiwi-numba-cache-") as empty:
            parts, why = _measure(cfg.robot, {**compiled, "NUMBA_CACHE_DIR": empty}, 1)
        rows.append(_row("cold.compile", "import + first env step, compiled kernels, empty numba cache", parts, why))
    return rows
