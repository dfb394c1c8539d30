"""One seam for every episode-level job: run ``fn`` over tasks in this process, a local process pool, or on Ray.

:func:`run_tasks` is what the benchmark (and its fault suite), ``kiwi stress``
and ``kiwi validate --generated`` call. Whatever the backend and the worker
count, it returns ``[fn(t) for t in tasks]`` in task order, and hands each
result to ``on_result`` as soon as it arrives (in the order tasks finish), so
a caller can save it before the next one is done.

Backends (:data:`BACKENDS`):

``local`` (default)
    ``workers`` = 1: in this process. More: a
    :class:`concurrent.futures.ProcessPoolExecutor`. A worker process that dies
    (killed, out of memory) breaks the pool; the tasks that had not finished run
    again in a new pool, up to ``max_retries`` times, then
    :class:`WorkerLostError` says how many finished.
``ray``
    Ray core tasks (``pip install 'kiwi-reserve[cluster]'``). Without
    ``address`` a local Ray with ``workers`` CPUs is started (and shut down at
    the end); with one, ``ray.init(address=...)`` joins that cluster and its
    CPUs decide how many tasks run at once. Ray retries a task whose worker
    died up to ``max_retries`` times; an exception raised by ``fn`` itself is
    not retried (it would raise again) and reaches the caller as raised.

Ctrl-C (:class:`KeyboardInterrupt`) ends the workers at once (their tasks in
flight are lost; what ``on_result`` got is kept) and is re-raised; so does an
exception raised by ``fn``. Local pool workers ignore SIGINT themselves, so a
Ctrl-C in a terminal prints no traceback from them; Ray's tasks in flight are
cancelled (``ray.cancel(force=True)``).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from kiwi_model.config import ConfigError

__all__ = [
    "BACKENDS",
    "CLUSTER_EXTRA",
    "WorkerLostError",
    "backend_session",
    "check_backend",
    "map_in_session",
    "run_tasks",
]

T = TypeVar("T")
R = TypeVar("R")

#: The backends :func:`run_tasks` knows.
BACKENDS: tuple[str, ...] = ("local", "ray")
#: How to install Ray for ``--backend ray``.
CLUSTER_EXTRA = "pip install 'kiwi-reserve[cluster]'"


class WorkerLostError(RuntimeError):
    """Worker processes kept dying: ``done`` of ``total`` tasks finished (and went to ``on_result``)."""

    def __init__(self, done: int, total: int, why: str) -> None:
        super().__init__(f"{why}; {done} of {total} tasks finished")
        self.why = why
        self.done = done
        self.total = total


def run_tasks(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    on_result: Callable[[int, R], None] | None = None,
    initializer: Callable[[], None] | None = None,
    max_retries: int = 3,
    source: str = "kiwi",
) -> list[R]:
    """``[fn(t) for t in tasks]``, run on ``backend`` (see the module docstring).

    Args:
        fn: a module-level function (worker processes import it by name).
        tasks: picklable arguments, one call each.
        workers: processes (``local``) or the local Ray's CPUs (``ray`` without ``address``).
        backend: one of :data:`BACKENDS`.
        address: a Ray cluster's address (``ray`` only).
        on_result: called in this process with (position in ``tasks``, result) as each task finishes.
        initializer: run once in each worker process before its first task (a module-level function).
        max_retries: new pools (``local``) or attempts per task (``ray``) after a worker process died.
        source: the command named in a :class:`ConfigError` (``kiwi benchmark``).

    Raises:
        ConfigError: an unknown backend, ``address`` without Ray, Ray not installed or not reachable.
        WorkerLostError: worker processes died more than ``max_retries`` times.
    """
    check_backend(backend, address, source)
    results: dict[int, R] = {}

    def keep(i: int, r: R) -> None:
        results[i] = r
        if on_result is not None:
            on_result(i, r)

    if backend == "ray":
        _run_ray(fn, tasks, workers, address, keep, initializer, max_retries, source)
    elif workers <= 1:
        if initializer is not None:
            initializer()
        for i, t in enumerate(tasks):
            keep(i, fn(t))
    else:
        _run_pool(fn, tasks, workers, keep, initializer, max_retries)
    return [results[i] for i in range(len(tasks))]


def map_in_session(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    source: str = "kiwi evaluate",
) -> list[R]:
    """:func:`run_tasks` inside :func:`backend_session`: for a command with no run folder (``kiwi evaluate``)."""
    with backend_session(backend, address, workers, source):
        return run_tasks(fn, tasks, workers=workers, backend=backend, address=address, source=source)


def check_backend(backend: str, address: str | None, source: str) -> None:
    """A known backend, ``address`` only with Ray, and Ray installed when asked for (before anything runs).

    Raises:
        ConfigError: naming ``--backend`` or ``--address``; for a missing Ray, how to install it.
    """
    if backend not in BACKENDS:
        raise ConfigError(source, "--backend", f"unknown backend {backend!r}; choose one of: {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ConfigError(source, "--address", "is the address of a Ray cluster: give it with --backend ray")
    if backend == "ray":
        _import_ray(source)


@contextlib.contextmanager
def backend_session(backend: str, address: str | None, workers: int, source: str) -> Iterator[None]:
    """Start or join Ray for the block (``ray`` only), so a bad ``address`` fails before anything is written.

    :func:`run_tasks` inside the block uses that Ray; it is shut down at the end if this started it.

    Raises:
        ConfigError: as :func:`check_backend`, and when the cluster cannot be reached.
    """
    check_backend(backend, address, source)
    if backend != "ray":
        yield
        return
    ray = _import_ray(source)
    started = _start_ray(ray, workers, address, source)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def _worker_init(initializer: Callable[[], None] | None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if initializer is not None:
        initializer()


def _run_pool(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    workers: int,
    keep: Callable[[int, R], None],
    initializer: Callable[[], None] | None,
    max_retries: int,
) -> None:
    todo = list(range(len(tasks)))
    ctx = mp.get_context("spawn" if mp.get_start_method(allow_none=True) == "spawn" else "fork")
    for _ in range(max_retries + 1):
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init, initargs=(initializer,))
        try:
            todo = _drain(pool, fn, tasks, todo, keep)
        except BaseException:
            _stop(pool)
            raise
        pool.shutdown()
        if not todo:
            return
    why = f"a worker process died in each of {max_retries + 1} pool(s) started"
    raise WorkerLostError(len(tasks) - len(todo), len(tasks), why)


def _drain(
    pool: ProcessPoolExecutor, fn: Callable[[T], R], tasks: Sequence[T], todo: list[int], keep: Callable[[int, R], None]
) -> list[int]:
    """Run ``todo`` in ``pool``; returns the positions left unfinished when a worker died (empty when all ran)."""
    futures: dict[Future[R], int] = {}
    lost: list[int] = []
    for i in todo:
        try:
            futures[pool.submit(fn, tasks[i])] = i
        except BrokenProcessPool:  # a worker died while the tasks were handed out
            lost.append(i)
    # as_completed waits on every future once; a wait(FIRST_COMPLETED) loop re-arms all pending
    # futures per result, quadratic in the task count (~0.4 s of this process's CPU for 840 episodes).
    for f in as_completed(futures):
        try:
            result = f.result()
        except BrokenProcessPool:
            lost.append(futures[f])
            continue
        keep(futures[f], result)
    return sorted(lost)


def _stop(pool: ProcessPoolExecutor) -> None:
    """End the pool now: queued tasks cancelled, running ones killed with their workers."""
    pool.shutdown(wait=False, cancel_futures=True)
    for child in mp.active_children():  # the pool's workers (this process starts no others meanwhile)
        child.terminate()
    for child in mp.active_children():
        child.join(timeout=5)


# --- Ray --------------------------------------------------------------------------------------------------------

_INITIALIZED: set[Callable[[], None] | None] = set()  # per Ray worker process: the initializers it has run


def _call_once_initialized(fn: Callable[[T], R], initializer: Callable[[], None] | None, task: T) -> R:
    """One task in a Ray worker, after ``initializer`` (once per worker process)."""
    if initializer not in _INITIALIZED:
        if initializer is not None:
            initializer()
        _INITIALIZED.add(initializer)
    return fn(task)


def _import_ray(source: str) -> Any:
    try:
        import ray
    except ImportError:
        raise ConfigError(source, "--backend", f"ray is not installed; {CLUSTER_EXTRA}") from None
    return ray


def _start_ray(ray: Any, workers: int, address: str | None, source: str) -> bool:
    """Start (no address) or join (address) Ray unless it already runs here; True when this call started it."""
    if ray.is_initialized():
        return False
    if address is not None:
        _check_reachable(address, source)
    try:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, logging_level="WARNING")
        else:
            ray.init(address=address, logging_level="WARNING")
    except (ConnectionError, ValueError, RuntimeError, TimeoutError) as exc:
        where = f"cannot reach a Ray cluster at {address!r}" if address else "cannot start a local Ray"
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(source, "--address" if address else "--backend", f"{where}: {first}") from None
    return True


def _check_reachable(address: str, source: str, timeout: float = 5.0) -> None:
    """A ``HOST:PORT`` (or ``ray://HOST:PORT``) address answers a TCP connect within ``timeout`` seconds.

    ``ray.init`` itself retries an unreachable address for minutes; this fails in
    seconds instead. Other forms (``auto``, a bare host) are left to Ray.
    """
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ConfigError(source, "--address", f"cannot reach a Ray cluster at {address!r}: {exc}") from None


def _run_ray(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    workers: int,
    address: str | None,
    keep: Callable[[int, R], None],
    initializer: Callable[[], None] | None,
    max_retries: int,
    source: str,
) -> None:
    ray = _import_ray(source)
    started = _start_ray(ray, workers, address, source)
    # retry_exceptions=False: Ray retries only system failures (the worker died), never an error fn raised.
    remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_call_once_initialized)
    refs: dict[Any, int] = {}
    pending: list[Any] = []
    try:
        fn_ref = ray.put(fn)
        init_ref = ray.put(initializer)
        refs = {remote.remote(fn_ref, init_ref, t): i for i, t in enumerate(tasks)}
        pending, done = list(refs), 0
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for ref in finished:
                keep(refs[ref], _ray_result(ray, ref, len(tasks), done))
                done += 1
    except BaseException:
        for ref in pending:  # the finished ones are left alone
            with contextlib.suppress(Exception):  # it finished meanwhile: nothing to cancel
                ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def _ray_result(ray: Any, ref: Any, total: int, done: int) -> Any:
    """The task's result; its own exception as raised; :class:`WorkerLostError` when Ray gave up on its workers."""
    from ray.exceptions import RayTaskError, WorkerCrashedError

    try:
        return ray.get(ref)
    except RayTaskError as exc:
        cause = exc.cause
        if isinstance(cause, BaseException):
            raise cause from None
        raise
    except WorkerCrashedError:
        raise WorkerLostError(done, total, "a task's worker process died on every retry") from None
