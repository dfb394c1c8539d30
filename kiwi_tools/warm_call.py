"""One later call of a slow-to-import function, in a process forked now that imports it meanwhile.

``kiwi benchmark`` spends its first seconds on one core (loading the policies,
which imports torch) and its last ones importing matplotlib for the figures
(about a second here). A :class:`WarmCall` forked at the start imports the
figures' module on the idle core while the run checks its inputs and runs its
episodes, then makes the one call the run hands it at the end and returns what
it returned (or raises what it raised). Where processes cannot fork, where
the caller asks for no extra process, or when the forked process has died,
the call runs in this process: the same function on the same arguments.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing as mp
import signal
from multiprocessing.connection import Connection
from types import TracebackType
from typing import Any

__all__ = ["WarmCall"]

#: How long :meth:`WarmCall.close` waits for the process to end before it is terminated [s].
_JOIN_TIMEOUT = 5.0


class WarmCall:
    """``module.function(*args, **kwargs)``, called once, in a process that imported ``module`` in advance.

    Use as a context manager: the process starts on entry (``start=True``) and
    ends on exit, whether or not :meth:`call` ran.

    Args:
        module: the module to import in advance (dotted name).
        function: its function that :meth:`call` calls.
        start: fork the process (False: :meth:`call` imports and calls here).
    """

    def __init__(self, module: str, function: str, *, start: bool = True) -> None:
        self.module, self.function = module, function
        self._conn: Connection | None = None
        self._proc: Any = None
        # Where processes fork and nothing asked for another start method (as the figures' own pool decides).
        forks = "fork" in mp.get_all_start_methods() and mp.get_start_method(allow_none=True) in (None, "fork")
        self._started = start and forks

    def __enter__(self) -> WarmCall:
        if self._started:
            ctx = mp.get_context("fork")
            self._conn, child = ctx.Pipe()
            # Not a daemon: the call may start processes of its own (the figures are drawn side by side).
            self._proc = ctx.Process(
                target=_serve, args=(child, self._conn, self.module, self.function), name="kiwi-warm-call"
            )
            self._proc.start()
            child.close()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @property
    def forked(self) -> bool:
        """Whether a forked process is waiting for the call."""
        return self._proc is not None and self._proc.is_alive()

    def call(self, *args: Any, **kwargs: Any) -> Any:
        """The function's return value for these arguments (its exception, raised here, if it raised one)."""
        conn = self._conn
        if conn is None or not self.forked:
            self.close()
            return getattr(importlib.import_module(self.module), self.function)(*args, **kwargs)
        try:
            conn.send((args, kwargs))
            ok, value = conn.recv()
        except (EOFError, OSError):  # the process died before it answered: the call runs here
            self.close()
            return getattr(importlib.import_module(self.module), self.function)(*args, **kwargs)
        self.close()
        if not ok:
            raise value
        return value

    def close(self) -> None:
        """End the process (told there is no call; it also exits when the pipe closes); idempotent."""
        if self._conn is not None:
            with contextlib.suppress(OSError):  # OSError: it has ended
                self._conn.send(None)  # processes forked since hold this end too: the pipe may never close
            self._conn.close()
            self._conn = None
        if self._proc is not None:
            self._proc.join(_JOIN_TIMEOUT)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join()
            self._proc = None


def _serve(conn: Connection, parent_end: Connection, module: str, function: str) -> None:
    """The forked process: import, wait for one call (None: none comes), answer (ok, value or exception)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    parent_end.close()  # so that the pipe ends when the parent closes its end
    fn: Any = None
    failed: BaseException | None = None
    try:
        fn = getattr(importlib.import_module(module), function)
    except BaseException as exc:  # reported to the caller with the call
        failed = exc
    try:
        job = conn.recv()
    except (EOFError, OSError):  # the run ended without the call
        return
    if job is None:
        return
    args, kwargs = job
    try:
        if failed is not None:
            raise failed
        answer: tuple[bool, Any] = (True, fn(*args, **kwargs))
    except BaseException as exc:  # the caller raises it
        answer = (False, exc)
    try:
        conn.send(answer)
    except Exception as exc:  # an answer that does not pickle
        conn.send((False, RuntimeError(f"{module}.{function}: its answer could not be sent back ({exc!r})")))
    conn.close()
