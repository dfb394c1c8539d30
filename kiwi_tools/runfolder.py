"""An output folder that one run owns: its lock, the stream of finished tasks, and ``--resume``.

A :class:`RunFolder` is opened before the first task runs:

* **Lock.** ``.lock`` in the folder is held with ``fcntl.flock`` for the whole
  run and records the holder's pid. The kernel drops the lock when the
  process ends however it ends, so the lock of a crashed run never needs
  clearing; a second run into the same folder meanwhile is refused with one
  line naming the holder's pid.
* **Stream.** Each finished task is appended to a JSON-lines file as
  ``{"index": i, "key": "...", "record": {...}}``, flushed line by line
  (in the file before the next task is taken: a crash, a kill or Ctrl-C
  loses at most the tasks in flight) and fsync'd at most
  :data:`SYNC_EVERY` seconds apart and at the end (an operating-system crash
  or power loss loses at most that much more; fsync costs ~6 ms a call here,
  a tenth of an episode). The first
  line is a header with the SHA-256 of the run's config; the last one, once
  the run's outputs are written, a footer ``{"finished": N}``.
* **Resume.** With ``resume=True`` the records already in the stream are
  kept and their tasks are not run again; the stream must belong to the
  same config (same hash) and its records to the same tasks (same key at the
  same index), or the run is refused with one line. A torn last line (the
  crash hit mid-write) is cut off and its task runs again.
* **Without resume**, a stream is replaced by a fresh one (written whole,
  then renamed over it), except the stream of an unfinished run of the same
  config: that is refused with one line (``--resume`` continues it; delete
  the file to start over), so rerunning the command that was interrupted
  never throws its work away.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import shlex
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from pathlib import Path
from types import FrameType
from typing import Any, TypeVar

from agents.jsonio import json_safe, write_text
from kiwi_model.config import ConfigError

__all__ = [
    "LOCK_NAME",
    "RunFolder",
    "add_run_arguments",
    "config_hash",
    "deferred_sigint",
    "resume_hint",
    "stopped",
    "streamed",
]

_T = TypeVar("_T")
_W = TypeVar("_W")

#: Seconds between two fsyncs of a stream (every line is flushed at once).
SYNC_EVERY = 1.0

#: The lock file's name in the output folder.
LOCK_NAME = ".lock"


def config_hash(config: Any) -> str:
    """The SHA-256 of a config's canonical JSON (sorted keys): equal configs, equal hashes."""
    text = json.dumps(json_safe(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class RunFolder:
    """The lock and the stream of one run (see the module docstring).

    Args:
        out: the output folder (checked writable already).
        stream: the JSON-lines file's name (``episodes.jsonl``).
        config: the run's config as JSON-able data; its hash ties the stream to it.
        keys: each task's identity, in task order.
        source: the command named in errors (``kiwi benchmark``).
        resume: keep the records of an earlier run of the same config.
        what: what a task is called in messages (``episodes``).
    """

    def __init__(
        self,
        out: Path,
        stream: str,
        config: Any,
        keys: list[str],
        source: str,
        resume: bool = False,
        what: str = "tasks",
    ) -> None:
        self.out = Path(out)
        self.what = what
        self.path = self.out / stream
        self.source = source
        self.keys = keys
        self.hash = config_hash(config)
        self.done: dict[int, Any] = {}
        self._lock_fd: int | None = None
        self._fh: Any = None
        self._synced = -math.inf  # time.monotonic() of the last fsync
        self._lock()
        try:
            self._open(resume)
        except BaseException:
            self.close()
            raise

    # -- the lock -------------------------------------------------------------------------------------------------

    def _lock(self) -> None:
        import fcntl

        fd = os.open(self.out / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise ConfigError(
                self.source,
                "--out",
                f"another run (pid {holder}) is writing to {str(self.out)!r}; wait for it or choose another --out",
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_fd = fd

    def close(self) -> None:
        """Close the stream and release the lock (the lock file stays; the next run reuses it)."""
        if self._fh is not None:
            with contextlib.suppress(OSError):  # a full disk: what is in the file stays; close() must not raise
                self._fh.flush()
                os.fsync(self._fh.fileno())
            self._fh.close()
            self._fh = None
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing the descriptor drops the flock
            self._lock_fd = None

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the stream -----------------------------------------------------------------------------------------------

    def _header(self) -> dict[str, Any]:
        return {"stream": self.source, "schema": 1, "config_sha256": self.hash, "tasks": len(self.keys)}

    def _open(self, resume: bool) -> None:
        lines = _read_lines(self.path)
        if lines and resume:
            self._check_header(lines[0][0])
            body = lines[1:]
            if body and "finished" in body[-1][0]:
                body = body[:-1]  # the footer goes: the run goes on
            self._take_records([obj for obj, _ in body])
            keep = sum(n for _, n in lines[: 1 + len(body)])
            if keep != self.path.stat().st_size:  # a torn last line or the footer: cut so appends start clean
                os.truncate(self.path, keep)
        else:
            if len(lines) > 1 and not _is_finished(lines) and lines[0][0].get("config_sha256") == self.hash:
                raise ConfigError(
                    self.source,
                    "--out",
                    f"{self.path} holds {len(lines) - 1} finished {self.what} of a run that did not end; "
                    "add --resume to continue it, or delete the file to start over",
                )
            write_text(self.path, json.dumps(self._header()) + "\n")  # a fresh stream replaces the old one whole
        self._fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115  (held for the run; closed by close())

    def _check_header(self, line: dict[str, Any]) -> None:
        if line.get("stream") != self.source or line.get("config_sha256") != self.hash:
            raise ConfigError(
                self.source,
                "--resume",
                f"{self.path} belongs to another config (sha256 {str(line.get('config_sha256'))[:12]}…, this run "
                f"{self.hash[:12]}…); resume with the same config, or drop --resume to start over in another --out",
            )

    def _take_records(self, lines: list[dict[str, Any]]) -> None:
        for line in lines:
            i, key = line.get("index"), line.get("key")
            if not (isinstance(i, int) and 0 <= i < len(self.keys) and self.keys[i] == key and "record" in line):
                raise ConfigError(
                    self.source, "--resume", f"{self.path}: record {key!r} at index {i!r} is not a task of this run"
                )
            self.done[i] = line["record"]

    def append(self, index: int, record: Any) -> None:
        """Save one finished task's record: one line, in the file before this returns (see the module doc).

        Ctrl-C waits for the line and its count: the stopped run's "N are saved"
        is then what the file holds, never one more.
        """
        line = {"index": index, "key": self.keys[index], "record": json_safe(record)}
        text = json.dumps(line, separators=(",", ":")) + "\n"
        with deferred_sigint():
            self._fh.write(text)
            self._fh.flush()
            self.done[index] = record
        now = time.monotonic()
        if now - self._synced >= SYNC_EVERY:
            os.fsync(self._fh.fileno())
            self._synced = now

    def finish(self) -> None:
        """Mark the stream as belonging to a run whose outputs are written."""
        self._fh.write(json.dumps({"finished": len(self.done)}) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    @property
    def todo(self) -> list[int]:
        """The indices of the tasks not in the stream yet, in task order."""
        return [i for i in range(len(self.keys)) if i not in self.done]


def _read_lines(path: Path) -> list[tuple[dict[str, Any], int]]:
    """The stream's whole lines with their lengths in bytes; a torn or unparsable line ends it."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return []
    lines: list[tuple[dict[str, Any], int]] = []
    for raw in data.splitlines(keepends=True):
        if not raw.endswith(b"\n"):
            break  # torn: the crash came before its newline
        try:
            obj = json.loads(raw)
        except ValueError:
            break
        if not isinstance(obj, dict):
            break
        lines.append((obj, len(raw)))
    return lines


def _is_finished(lines: list[tuple[dict[str, Any], int]]) -> bool:
    return "finished" in lines[-1][0]


@contextlib.contextmanager
def deferred_sigint() -> Iterator[None]:
    """Hold Ctrl-C while the block runs (the outputs are written as one set), then act on it."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield  # signal handlers belong to the main thread; an ignored Ctrl-C (nohup, `cmd &`) stays ignored
        return
    caught: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        caught.append(signum)

    previous = signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt


def add_run_arguments(p: argparse.ArgumentParser, stream: str) -> None:
    """``--backend``, ``--address`` and ``--resume``, as ``kiwi benchmark`` and ``kiwi stress`` share them."""
    p.add_argument(
        "--backend",
        default="local",
        help="local (a process pool, the default) or ray (pip install 'kiwi-reserve[cluster]')",
    )
    p.add_argument("--address", default=None, help="a Ray cluster's address (with --backend ray; default: a local Ray)")
    p.add_argument(
        "--resume",
        action="store_true",
        help=f"continue the run whose {stream} is in --out: what it holds is not run again",
    )


def resume_hint() -> str:
    """The command line that continues this run: this one, with ``--resume``."""
    argv = sys.argv[1:]
    return "kiwi " + shlex.join(argv + ([] if "--resume" in argv else ["--resume"]))


def stopped(folder: RunFolder, exc: BaseException) -> int:
    """Say on one line (stderr) why the run stopped, what is saved and how to go on; returns the exit code.

    130 for Ctrl-C (:class:`KeyboardInterrupt`), 1 otherwise (worker processes kept dying).
    """
    why = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"error: {getattr(exc, 'why', exc)}"
    print(
        f"{folder.source}: {why}; {len(folder.done)} of {len(folder.keys)} {folder.what} are saved in {folder.path}; "
        f"continue with: {resume_hint()}",
        file=sys.stderr,
    )
    return 130 if isinstance(exc, KeyboardInterrupt) else 1


def streamed(
    session: AbstractContextManager[Any],
    opening: Callable[[], RunFolder],
    run: Callable[[RunFolder], _T],
    write: Callable[[_T], _W],
    source: str,
    first: str,
    stop_on: tuple[type[BaseException], ...] = (),
) -> tuple[_T, _W] | int:
    """A command's run into its folder: ``run`` streams its tasks, ``write`` writes the outputs as one set.

    ``session`` (the executor's backend) is entered before the folder is opened,
    so a cluster that cannot be reached writes nothing. Ctrl-C, or one of
    ``stop_on``, during the run ends it with :func:`stopped`'s line; Ctrl-C
    before the folder is open says, after ``source`` (the command), that no
    ``first`` (the task's name) ran. Returns
    (``run``'s result, ``write``'s), or the exit code.
    """
    stops: tuple[type[BaseException], ...] = (KeyboardInterrupt, *stop_on)
    try:
        with session, opening() as folder:
            try:
                result = run(folder)
                with deferred_sigint():  # the outputs are written as one set
                    written = write(result)
                    folder.finish()
            except stops as exc:
                return stopped(folder, exc)
    except KeyboardInterrupt:  # while the backend started or the config was checked
        print(f"{source}: interrupted before any {first} ran", file=sys.stderr)
        return 130
    return result, written
