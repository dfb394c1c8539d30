"""How ``kiwi perf`` times things: medians of this process's CPU time on one pinned core, goals checked.

Every figure is a median of :func:`clock` differences: ``time.process_time``,
the CPU time of this process. On a machine shared with other jobs the wall
clock also counts the time the scheduler gives them (a load average of 6 on
2 cores doubled and tripled wall-clock figures between runs of the same
code); the CPU time does not. Measurements, not tests.
"""

from __future__ import annotations

import contextlib
import math
import os
import statistics
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

#: The clock of every in-process figure: CPU time of this process [s] (the module docstring says why).
clock = time.process_time


def median(xs: list[float]) -> float:
    """The median of ``xs`` as a float."""
    return float(statistics.median(xs))


def time_calls(fn: Callable[[], object], number: int, repeats: int) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` runs of ``number`` calls."""
    per = []
    for _ in range(repeats):
        t0 = clock()
        for _ in range(number):
            fn()
        per.append((clock() - t0) / number)
    return median(per)


def at_least(value: float | None, goal: float) -> bool | None:
    """Whether ``value`` meets a lower goal; None when there is no finite value to judge."""
    return None if value is None or not math.isfinite(value) else value >= goal


def at_most(value: float | None, goal: float) -> bool | None:
    """Whether ``value`` meets an upper goal; None when there is no finite value to judge."""
    return None if value is None or not math.isfinite(value) else value <= goal


@contextlib.contextmanager
def one_core() -> Iterator[dict[str, Any]]:
    """Pin this process to one core of its affinity set for the measurements (restored after)."""
    info: dict[str, Any] = {"cpus_available": os.cpu_count()}
    if not hasattr(os, "sched_getaffinity"):
        info["pinned"] = None
        yield info
        return
    before = os.sched_getaffinity(0)
    core = min(before)
    info.update(affinity_before=sorted(before), pinned=core)
    try:
        os.sched_setaffinity(0, {core})
    except OSError as exc:
        info["pinned"] = f"not pinned: {exc}"
    try:
        yield info
    finally:
        os.sched_setaffinity(0, before)


def single_us(
    fn: Callable[[np.ndarray, np.ndarray], object], q: np.ndarray, qc: np.ndarray, calls: int, reps: int
) -> float:
    """Median µs per call of fn(q_k, qc_k), cycling through the states (the loop's own cost taken off)."""
    pairs = [(q[i % len(q)], qc[i % len(q)]) for i in range(calls)]

    def loop(f: Callable[[np.ndarray, np.ndarray], object]) -> float:
        t0 = clock()
        for a, b in pairs:
            f(a, b)
        return (clock() - t0) / calls

    fn(*pairs[0])  # a first call may load compiled code: not part of the per-call cost
    per = [loop(fn) for _ in range(reps)]
    empty = min(loop(lambda a, b: None) for _ in range(reps))
    return (median(per) - empty) * 1e6


def filter_us(
    fn: Callable[[np.ndarray, np.ndarray, np.ndarray], object],
    q: np.ndarray,
    w: np.ndarray,
    qc: np.ndarray,
    calls: int,
    reps: int,
) -> float:
    """Median µs per call of fn(q_k, w_k, qc_k), cycling through the triples (the loop's own cost taken off)."""
    triples = [(q[i % len(q)], w[i % len(q)], qc[i % len(q)]) for i in range(calls)]

    def loop(f: Callable[[np.ndarray, np.ndarray, np.ndarray], object]) -> float:
        t0 = clock()
        for a, b, c in triples:
            f(a, b, c)
        return (clock() - t0) / calls

    fn(*triples[0])  # a first call may load compiled code: not part of the per-call cost
    per = [loop(fn) for _ in range(reps)]
    empty = min(loop(lambda a, b, c: None) for _ in range(reps))
    return (median(per) - empty) * 1e6


class Stopwatch:
    """Wraps a callable and adds up the time (:func:`clock`) spent in it."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.total = 0.0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        t0 = clock()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total += clock() - t0


def stopwatch_cost(calls: int = 20_000) -> tuple[float, float]:
    """What a :class:`Stopwatch` adds to one call it wraps [s]: (to the caller's time, to its own total).

    Measured on a no-op called the same way, wrapped and not: the wrapper's
    frame and its two clock reads (``process_time`` is a system call, a few
    hundred ns) cost the caller; the part of them between the reads lands in
    the total. A breakdown takes both out, so that it reports the unwatched step.
    """

    def noop(*args: Any) -> None:
        return None

    watch = Stopwatch(noop)
    t0 = clock()
    for _ in range(calls):
        noop(0, 1, 2, 3)
    plain = (clock() - t0) / calls
    t0 = clock()
    for _ in range(calls):
        watch(0, 1, 2, 3)
    wrapped = (clock() - t0) / calls
    return max(wrapped - plain, 0.0), max(watch.total / calls - plain, 0.0)
