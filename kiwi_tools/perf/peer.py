"""The peer env, gym-pusht's PushT-v0, measured in its own interpreter (it pins pymunk < 7)."""

from __future__ import annotations

import json
import subprocess
import textwrap
from pathlib import Path

from .config import PEER_ENV, PEER_MISSING, PerfConfig, Row
from .timing import at_least

_PEER_SCRIPT = textwrap.dedent(
    """
    import json, sys, time, statistics, importlib.metadata as md
    import gymnasium as gym, gym_pusht  # noqa: F401
    env_id, steps, repeats, seed = sys.argv[1], *(int(v) for v in sys.argv[2:5])
    env = gym.make(env_id, obs_type="state")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    rates = []
    for _ in range(repeats):
        t0 = time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.process_time() - t0))
    versions = {k: md.version(k) for k in ("gym-pusht", "pymunk", "gymnasium")}
    print(json.dumps({"rate": statistics.median(rates), "versions": versions, "python": sys.version.split()[0]}))
    """
)


def peer_rate(peer_python: str | Path | None, steps: int, repeats: int, seed: int = 0) -> tuple[float | None, str]:
    """PushT-v0 steps/s measured by ``peer_python`` in a subprocess; (None, why) when it cannot run."""
    if peer_python is None or not Path(peer_python).is_file():
        return None, PEER_MISSING
    cmd = [str(peer_python), "-c", _PEER_SCRIPT, PEER_ENV, str(steps), str(repeats), str(seed)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, f"{PEER_MISSING}: {exc}"
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return None, f"{PEER_MISSING}: {last}"
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    versions = ", ".join(f"{k} {v}" for k, v in doc["versions"].items())
    return float(doc["rate"]), f"{versions}, Python {doc['python']}"


#: KiwiDrive-v0 (reserve) and KiwiDriveObstacles-v0 (reserve, reserve+stop) against PushT-v0, steps/s ratios.
PEER_GOAL, OBSTACLES_PEER_GOAL = 6.0, 4.0


def peer_rows(
    cfg: PerfConfig,
    peer_python: str | Path | None,
    ours: float | None,
    obstacles: float | None = None,
    obstacles_default: float | None = None,
) -> list[Row]:
    """The peer's steps/s and the ratios of our envs to it (open arena with reserve; obstacles with reserve and
    with the env's default reserve+stop)."""
    rate, note = peer_rate(peer_python, cfg.env_steps, cfg.repeats, cfg.seed)
    rows = [Row("peer.PushT-v0", "peer", "PushT-v0 (gym-pusht, pymunk, state obs)", rate, "steps/s", note=note)]
    for key, what, value, goal in (
        ("ratio.env_vs_peer", "KiwiDrive-v0 (reserve) / PushT-v0", ours, PEER_GOAL),
        ("ratio.obstacles_vs_peer", "KiwiDriveObstacles-v0 (reserve) / PushT-v0", obstacles, OBSTACLES_PEER_GOAL),
        (
            "ratio.obstacles_default_vs_peer",
            "KiwiDriveObstacles-v0 (reserve+stop, its default) / PushT-v0",
            obstacles_default,
            OBSTACLES_PEER_GOAL,
        ),
    ):
        ratio = value / rate if (rate and value is not None) else None
        note = "" if ratio is not None else (PEER_MISSING if not rate else "the env was not measured")
        rows.append(Row(key, "ratio", what, ratio, "×", f"≥ {goal:g}", at_least(ratio, goal), note))
    return rows
