"""WarmCall: one call in a process forked in advance, or here when there is none; the same answers either way."""

from __future__ import annotations

import os
import signal

import pytest

from kiwi_tools.warm_call import WarmCall


def test_the_call_runs_in_the_forked_process_and_returns_its_value():
    with WarmCall("os", "getpid") as warm:
        assert warm.forked
        pid = warm.call()
        assert pid != os.getpid()
        assert not warm.forked  # one call: the process has ended
    with WarmCall("math", "hypot") as warm:
        assert warm.call(3.0, 4.0) == 5.0
    with WarmCall("os", "getpid") as warm:
        # A process forked after it holds its pipe's end too; it still ends when the run does.
        import multiprocessing as mp

        other = mp.get_context("fork").Process(target=os.getpid)
        other.start()
        other.join()
        proc = warm._proc
    assert not proc.is_alive() and proc.exitcode == 0


def test_without_a_process_the_call_runs_here():
    with WarmCall("os", "getpid", start=False) as warm:
        assert not warm.forked
        assert warm.call() == os.getpid()


def test_an_exception_of_the_function_is_raised_by_the_call():
    with WarmCall("math", "sqrt") as warm, pytest.raises(ValueError, match="math domain error"):
        warm.call(-1.0)
    with WarmCall("math", "sqrt", start=False) as warm, pytest.raises(ValueError, match="math domain error"):
        warm.call(-1.0)


def test_a_module_that_does_not_import_fails_at_the_call_like_an_import_here():
    with WarmCall("no_such_module_anywhere", "f") as warm, pytest.raises(ModuleNotFoundError):
        warm.call()
    with WarmCall("math", "no_such_function") as warm, pytest.raises(AttributeError):
        warm.call()


def test_a_process_that_died_leaves_the_call_to_this_process():
    with WarmCall("os", "getpid") as warm:
        os.kill(warm._proc.pid, signal.SIGKILL)
        warm._proc.join()
        assert not warm.forked
        assert warm.call() == os.getpid()


def test_leaving_without_the_call_ends_the_process():
    with WarmCall("math", "sqrt") as warm:
        proc = warm._proc
        assert proc.is_alive()
    assert not proc.is_alive() and proc.exitcode == 0
    warm.close()  # idempotent


def test_an_answer_that_does_not_pickle_is_an_error_naming_the_function():
    # A lock cannot be pickled: the process says so instead of leaving the caller waiting.
    with WarmCall("threading", "Lock") as warm, pytest.raises(RuntimeError, match=r"threading\.Lock"):
        warm.call()


def test_where_another_start_method_is_chosen_the_call_runs_here(monkeypatch):
    import multiprocessing as mp

    monkeypatch.setattr(mp, "get_start_method", lambda allow_none=False: "spawn")
    with WarmCall("os", "getpid") as warm:
        assert not warm.forked
        assert warm.call() == os.getpid()
