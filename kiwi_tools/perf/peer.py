"""The peer env, gym-pusht's PushT-v0, measured in its own interpreter (it pins pymunk < 7)."""

from __future__ import annotations

import contextlib
import json
import queue
import subprocess
import tempfile
import textwrap
import threading
from pathlib import Path
from typing import IO

from .config import PEER_ENV, PEER_MISSING, PerfConfig, Row
from .envs import TimedEnv, in_rounds, round_ratio
from .timing import at_least, median

_PEER_SCRIPT = textwrap.dedent(
    """
    import json, sys, time, importlib.metadata as md
    import gymnasium as gym, gym_pusht  # noqa: F401
    env_id, steps, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    env = gym.make(env_id, obs_type="state")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    versions = {k: md.version(k) for k in ("gym-pusht", "pymunk", "gymnasium")}
    print(json.dumps({"versions": versions, "python": sys.version.split()[0]}), flush=True)
    for line in sys.stdin:  # one timed pass per line: the caller's rounds
        t0 = time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        print(json.dumps({"rate": steps / (time.process_time() - t0)}), flush=True)
    """
)
#: How long the peer may take to start or to answer one pass [s].
_PEER_TIMEOUT = 600.0


class Peer:
    """PushT-v0 in ``peer_python``, started once: each :meth:`run` times one pass over its actions there.

    Raises:
        PeerError: the interpreter is missing, or the peer failed, exited or timed out.
    """

    def __init__(self, peer_python: str | Path | None, steps: int, seed: int = 0) -> None:
        if peer_python is None or not Path(peer_python).is_file():
            raise PeerError(PEER_MISSING)
        cmd = [str(peer_python), "-c", _PEER_SCRIPT, PEER_ENV, str(steps), str(seed)]
        # Read when it fails (a pipe left unread could fill); it lives as long as the peer, closed by close().
        self._stderr = tempfile.TemporaryFile("w+")  # noqa: SIM115
        try:
            self._proc = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr, text=True, bufsize=1
            )
        except OSError as exc:
            self._stderr.close()
            raise PeerError(f"{PEER_MISSING}: {exc}") from None
        stdin, stdout = self._proc.stdin, self._proc.stdout
        if stdin is None or stdout is None:  # not with stdin=PIPE, stdout=PIPE; for the type checker
            raise PeerError(f"{PEER_MISSING}: no pipes to the peer")
        self._stdin: IO[str] = stdin
        self._lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, args=(stdout,), daemon=True).start()
        doc = self._answer()
        versions = ", ".join(f"{k} {v}" for k, v in doc["versions"].items())
        self.note = f"{versions}, Python {doc['python']}"

    def _read(self, stdout: IO[str]) -> None:
        for line in stdout:
            if line.startswith("{"):  # the script's answers (pygame greets on stdout when imported)
                self._lines.put(line)
        self._lines.put("")  # the peer's output ended

    def _answer(self) -> dict:
        try:
            line = self._lines.get(timeout=_PEER_TIMEOUT)
        except queue.Empty:
            self.close()
            raise PeerError(f"{PEER_MISSING}: no answer in {_PEER_TIMEOUT:g} s") from None
        if not line:
            self._proc.wait()
            self._stderr.seek(0)
            last = (self._stderr.read().strip().splitlines() or ["no output"])[-1]
            self.close()
            raise PeerError(f"{PEER_MISSING}: {last}")
        return json.loads(line)

    def run(self) -> float:
        """PushT-v0 steps/s of one pass (CPU time of the peer's process)."""
        try:
            self._stdin.write("run\n")
            self._stdin.flush()
        except OSError:  # it has exited: its answer says why
            pass
        return float(self._answer()["rate"])

    def close(self) -> None:
        """End the peer's process (idempotent)."""
        if self._proc.poll() is None:
            with contextlib.suppress(OSError):
                self._stdin.close()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._stderr.close()


class PeerError(RuntimeError):
    """The peer env cannot be measured; the message is the table's note."""


def peer_rate(peer_python: str | Path | None, steps: int, repeats: int, seed: int = 0) -> tuple[float | None, str]:
    """PushT-v0 steps/s (median of ``repeats`` passes) measured by ``peer_python``; (None, why) when it cannot run."""
    try:
        peer = Peer(peer_python, steps, seed)
    except PeerError as exc:
        return None, str(exc)
    try:
        return median([peer.run() for _ in range(repeats)]), peer.note
    except PeerError as exc:
        return None, str(exc)
    finally:
        peer.close()


#: KiwiDrive-v0 (reserve) and KiwiDriveObstacles-v0 (reserve, reserve+stop) against PushT-v0, steps/s ratios.
PEER_GOAL, OBSTACLES_PEER_GOAL = 6.0, 4.0


#: Our envs measured against the peer: (row key, what, env id, shield, goal).
_VERSUS = (
    ("ratio.env_vs_peer", "KiwiDrive-v0 (reserve) / PushT-v0", "KiwiDrive-v0", "reserve", PEER_GOAL),
    (
        "ratio.obstacles_vs_peer",
        "KiwiDriveObstacles-v0 (reserve) / PushT-v0",
        "KiwiDriveObstacles-v0",
        "reserve",
        OBSTACLES_PEER_GOAL,
    ),
    (
        "ratio.obstacles_default_vs_peer",
        "KiwiDriveObstacles-v0 (reserve+stop, its default) / PushT-v0",
        "KiwiDriveObstacles-v0",
        "reserve+stop",
        OBSTACLES_PEER_GOAL,
    ),
)


def peer_rows(cfg: PerfConfig, peer_python: str | Path | None) -> list[Row]:
    """The peer's steps/s and the ratios of our envs to it (open arena with reserve; obstacles with reserve and
    with the env's default reserve+stop).

    The three envs and the peer run in rounds (:class:`~kiwi_tools.perf.envs.TimedEnv`, each once per
    round, the peer last); a ratio is the median of the rounds' ratios.
    """
    rate: float | None = None
    ratios: dict[str, float | None] = {key: None for key, *_ in _VERSUS}
    try:
        peer = Peer(peer_python, cfg.env_steps, cfg.seed)
    except PeerError as exc:
        note = str(exc)
    else:
        note, envs = peer.note, {}
        try:
            for key, _, env_id, shield, _ in _VERSUS:
                envs[key] = TimedEnv(env_id, cfg.env_steps, cfg.seed, robot=cfg.robot, shield=shield)
            values = in_rounds({**{k: e.run for k, e in envs.items()}, "peer": peer.run}, cfg.repeats)
        except PeerError as exc:
            note = str(exc)
        else:
            rate = median([v for v in values["peer"] if v is not None])
            ratios = {k: round_ratio(values[k], values["peer"]) for k in envs}
        finally:
            peer.close()
            for e in envs.values():
                e.close()
    rows = [Row("peer.PushT-v0", "peer", "PushT-v0 (gym-pusht, pymunk, state obs)", rate, "steps/s", note=note)]
    for key, what, _, _, goal in _VERSUS:
        ratio = ratios[key]
        why = "median of the rounds' ratios" if ratio is not None else PEER_MISSING
        rows.append(Row(key, "ratio", what, ratio, "×", f"≥ {goal:g}", at_least(ratio, goal), why))
    return rows
