"""Runs that survive: streamed records, Ctrl-C then --resume, one run per folder, dead workers retried.

The Ray tests start one local Ray (2 CPUs, no dashboard) for the module and shut it down after;
they are skipped where ray is not installed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kiwi_model import ConfigError, load_robot
from kiwi_tools.cli import main
from kiwi_tools.executor import WorkerLostError, run_tasks
from kiwi_tools.runfolder import LOCK_NAME, RunFolder, deferred_sigint, stopped
from kiwi_tools.stress import RolloutTask, run_rollout

#: A benchmark of a few episodes (no reference times: those are the benchmark tests' business).
TINY = """\
robots: [kiwi_tall]
shields: [reserve]
agents: [goto]
directions: 3
distances: [1.0]
obstacle_layouts: 1
reference: false
trace_scenario: [0.0, 1.0]
"""
#: Long enough to interrupt: 2 shields x (16 directions x 2 distances + 2 layouts) = 68 episodes.
SMALL = TINY.replace("shields: [reserve]", "shields: [reserve, none]").replace("directions: 3", "directions: 16")
SMALL = SMALL.replace("distances: [1.0]", "distances: [1.0, 3.0]").replace("obstacle_layouts: 1", "obstacle_layouts: 2")


def sigint_by_default() -> None:
    """In the child before exec: Ctrl-C's default, so Python raises KeyboardInterrupt there.

    A test run started in the background by a non-interactive shell (``make test &``)
    inherits SIGINT ignored, and Python keeps an inherited SIG_IGN.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _config(tmp_path: Path, text: str, name: str = "bench.yaml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _bench(cfg: str, out: Path, *extra: str) -> list[str]:
    return ["benchmark", "--config", cfg, "--out", str(out), *extra]


def _kiwi(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "kiwi_tools.cli", *argv], capture_output=True, text=True, timeout=600)


def _records(out: Path, stream: str = "episodes.jsonl") -> list[dict]:
    lines = [json.loads(line) for line in (out / stream).read_text().splitlines()]
    return [line for line in lines if "index" in line]


def test_sigint_then_resume_gives_the_results_of_an_uninterrupted_run(tmp_path):
    cfg = _config(tmp_path, SMALL)
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert _kiwi(_bench(cfg, whole, "--workers", "1")).returncode == 0

    proc = subprocess.Popen(
        [sys.executable, "-m", "kiwi_tools.cli", *_bench(cfg, cut, "--workers", "2")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=sigint_by_default,
    )
    stream = cut / "episodes.jsonl"
    while proc.poll() is None and not (stream.exists() and len(stream.read_text().splitlines()) > 2):
        time.sleep(0.005)  # the header and two episodes
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert proc.returncode == 130 and "Traceback" not in err, err[-3000:]
    saved = _records(cut)
    assert 2 <= len(saved) < 68
    assert last.startswith(f"kiwi benchmark: interrupted; {len(saved)} of 68 episodes are saved in {stream}")
    assert last.endswith("--workers 2 --resume")
    assert not (cut / "results.json").exists()
    before = stream.read_bytes()

    again = _kiwi(_bench(cfg, cut, "--workers", "2"))  # forgetting --resume throws nothing away
    assert again.returncode == 2 and "add --resume to continue it" in again.stderr
    assert _kiwi(_bench(cfg, cut, "--workers", "2", "--resume")).returncode == 0
    assert (cut / "results.json").read_bytes() == (whole / "results.json").read_bytes()
    after = _records(cut)
    assert stream.read_bytes().startswith(before)  # what was saved stayed; only the rest ran
    assert sorted(r["index"] for r in after) == list(range(68))


def test_a_second_run_into_a_locked_folder_is_one_line_exit_2(tmp_path, capsys):
    cfg = _config(tmp_path, TINY)
    out = tmp_path / "out"
    out.mkdir()
    with RunFolder(out, "other.jsonl", {"a": 1}, ["k"], "kiwi benchmark"):
        assert main(_bench(cfg, out)) == 2
        err = capsys.readouterr().err.strip()
        assert err.splitlines() == [
            f"kiwi benchmark: error: kiwi benchmark: --out: another run (pid {os.getpid()}) is writing to "
            f"{str(out)!r}; wait for it or choose another --out"
        ]
    assert not (out / "episodes.jsonl").exists()  # refused before anything was written


def test_the_lock_of_a_dead_run_is_taken_over(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (tmp_path / LOCK_NAME).write_text(dead.stdout)  # a crashed run's lock file, its flock gone with it
    with RunFolder(tmp_path, "s.jsonl", {}, ["a"], "kiwi stress") as folder:
        folder.append(0, {"x": 1})
        assert (tmp_path / LOCK_NAME).read_text().strip() == str(os.getpid())
        with pytest.raises(ConfigError, match=rf"another run \(pid {os.getpid()}\)"):
            RunFolder(tmp_path, "s.jsonl", {}, ["a"], "kiwi stress", resume=True)
    with RunFolder(tmp_path, "s.jsonl", {}, ["a"], "kiwi stress", resume=True) as again:  # released on close
        assert again.done == {0: {"x": 1}} and again.todo == []


def test_a_torn_last_line_is_run_again_and_the_results_match(tmp_path):
    cfg = _config(tmp_path, TINY)
    whole, torn = tmp_path / "whole", tmp_path / "torn"
    assert main(_bench(cfg, whole)) == 0
    lines = (whole / "episodes.jsonl").read_text().splitlines(keepends=True)
    assert len(lines) == 1 + 4 + 1  # header, 4 episodes, footer
    torn.mkdir()
    (torn / "episodes.jsonl").write_text("".join(lines[:3]) + lines[3][: len(lines[3]) // 2])  # the crash tore it
    assert main(_bench(cfg, torn, "--resume")) == 0
    assert (torn / "results.json").read_bytes() == (whole / "results.json").read_bytes()
    records = _records(torn)
    assert [r["index"] for r in records[:2]] == [r["index"] for r in _records(whole)[:2]]
    assert sorted(r["index"] for r in records) == [0, 1, 2, 3]  # every line parses: the torn one was cut


def test_stress_resumed_from_part_of_its_stream_writes_the_same_results(tmp_path, capsys):
    argv = ["stress", "--robots", "kiwi", "--generated", "1", "--shields", "reserve,constant-safe"]
    argv += ["--switch", "1", "--sensing", "clean", "--steps", "80"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert main([*argv, "--out", str(whole)]) == 0
    lines = (whole / "rollouts.jsonl").read_text().splitlines(keepends=True)
    assert len(lines) == 1 + 4 + 1
    part.mkdir()
    (part / "rollouts.jsonl").write_text("".join(lines[:3]))  # as a run stopped after two rollouts leaves it
    assert main([*argv, "--out", str(part), "--resume", "--workers", "2"]) == 0
    assert (part / "results.json").read_bytes() == (whole / "results.json").read_bytes()


def test_resume_refuses_a_stream_of_another_config(tmp_path, capsys):
    cfg = _config(tmp_path, TINY)
    out = tmp_path / "out"
    assert main(_bench(cfg, out)) == 0
    capsys.readouterr()
    before = (out / "episodes.jsonl").read_bytes()
    other = _config(tmp_path, TINY.replace("directions: 3", "directions: 4"), "other.yaml")
    assert main(_bench(other, out, "--resume")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume:" in err[0] and "belongs to another config" in err[0]
    assert (out / "episodes.jsonl").read_bytes() == before
    # a finished run's stream is replaced by a fresh one when the same folder is reused without --resume
    assert main(_bench(other, out)) == 0
    assert len(_records(out)) == 5


def test_an_unfinished_stream_is_kept_unless_the_config_changed(tmp_path):
    with RunFolder(tmp_path, "s.jsonl", {"steps": 10}, ["a", "b"], "kiwi stress", what="rollouts") as folder:
        folder.append(1, {"x": 2})
    with pytest.raises(ConfigError, match="holds 1 finished rollouts of a run that did not end; add --resume"):
        RunFolder(tmp_path, "s.jsonl", {"steps": 10}, ["a", "b"], "kiwi stress", what="rollouts")
    with RunFolder(tmp_path, "s.jsonl", {"steps": 10}, ["a", "b"], "kiwi stress", resume=True) as folder:
        assert folder.done == {1: {"x": 2}} and folder.todo == [0]
    with RunFolder(tmp_path, "s.jsonl", {"steps": 20}, ["a", "b"], "kiwi stress") as folder:  # another config
        assert folder.done == {}
    assert len((tmp_path / "s.jsonl").read_text().splitlines()) == 1  # a fresh header, nothing appended


def test_lines_land_at_once_and_fsync_waits_a_second(tmp_path, monkeypatch):
    from kiwi_tools import runfolder

    clock, synced = [100.0], []
    monkeypatch.setattr(runfolder.time, "monotonic", lambda: clock[0])
    keys = [str(i) for i in range(30)]
    with RunFolder(tmp_path, "s.jsonl", {}, keys, "kiwi stress") as folder:
        monkeypatch.setattr(runfolder.os, "fsync", lambda fd: synced.append(clock[0]))  # after the header's
        for i in range(30):
            folder.append(i, {"i": i})
            assert len((tmp_path / "s.jsonl").read_text().splitlines()) == i + 2  # in the file before the next task
            clock[0] += 0.25
    # 30 lines over 7.5 s: the first line, then one a second, and the close
    assert synced == [100.0, 101.0, 102.0, 103.0, 104.0, 105.0, 106.0, 107.0, 107.5]


def test_ctrl_c_while_a_line_is_written_counts_only_what_the_file_holds(tmp_path):
    """A Ctrl-C that lands while a record is being written: the line and its count go together."""
    keys = ["a", "b", "c"]
    with RunFolder(tmp_path, "s.jsonl", {}, keys, "kiwi benchmark", what="episodes") as folder:
        folder.append(0, {"i": 0})
        fh = folder._fh
        write = fh.write

        class Interrupting:  # the file, with a Ctrl-C delivered as the next line starts to be written
            def __getattr__(self, name):
                return getattr(fh, name)

            def write(self, text):
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)  # the handler runs between bytecodes: here, before the line is written
                return write(text)

        folder._fh = Interrupting()
        inherited = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, whatever ran pytest
        try:
            with pytest.raises(KeyboardInterrupt):
                folder.append(1, {"i": 1})
        finally:
            signal.signal(signal.SIGINT, inherited)
            folder._fh = fh
        lines = [json.loads(x) for x in (tmp_path / "s.jsonl").read_text().splitlines()]
        assert sorted(folder.done) == [line["index"] for line in lines if "index" in line] == [0, 1]


def test_ctrl_c_while_the_outputs_are_written_waits_for_them():
    written = []
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, whatever ran pytest
    try:
        with pytest.raises(KeyboardInterrupt), deferred_sigint():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the signal is delivered here, and held
            written.append("results.json")
    finally:
        signal.signal(signal.SIGINT, inherited)
    assert written == ["results.json"]


def test_an_ignored_ctrl_c_stays_ignored_while_the_outputs_are_written():
    inherited = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as under nohup or `cmd &` in a script
    try:
        with deferred_sigint():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_unknown_backend_and_missing_ray_are_one_line_exit_2(tmp_path, capsys, monkeypatch):
    cfg = _config(tmp_path, TINY)
    assert main(_bench(cfg, tmp_path / "a", "--backend", "dask")) == 2
    assert "--backend: unknown backend 'dask'; choose one of: local, ray" in capsys.readouterr().err
    assert main(_bench(cfg, tmp_path / "a", "--address", "10.0.0.1:6379")) == 2
    assert "--address: is the address of a Ray cluster" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    for argv in (_bench(cfg, tmp_path / "b", "--backend", "ray"), ["stress", "--backend", "ray", "--out", "x"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].endswith("--backend: ray is not installed; pip install 'kiwi-reserve[cluster]'")
    assert not (tmp_path / "b").exists()


def test_an_unreachable_ray_address_fails_at_once_writing_nothing(tmp_path, capsys):
    pytest.importorskip("ray")
    cfg = _config(tmp_path, TINY)
    assert main(_bench(cfg, tmp_path / "a", "--backend", "ray", "--address", "127.0.0.1:1")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--address: cannot reach a Ray cluster at '127.0.0.1:1'" in err[0]
    assert not (tmp_path / "a" / "results.json").exists()


def _rollouts(steps: int) -> list[RolloutTask]:
    robot = load_robot("kiwi")
    return [
        RolloutTask(i, 0, robot, shield, 1, sensing, steps, 0)
        for i, (shield, sensing) in enumerate(
            (sh, se) for sh in ("reserve", "none") for se in ("clean", "noisy") for _ in range(2)
        )
    ]


def test_a_killed_local_worker_loses_no_rollout(tmp_path):
    import multiprocessing as mp

    tasks = _rollouts(400)
    killed: list[int] = []

    def kill_a_busy_worker(i: int, row: object) -> None:
        if not killed:  # after the first result both workers are busy with the next ones
            victim = mp.active_children()[0]
            killed.append(victim.pid)
            os.kill(victim.pid, signal.SIGKILL)

    rows = run_tasks(run_rollout, tasks, workers=2, on_result=kill_a_busy_worker)
    assert killed and rows == [run_rollout(t) for t in tasks]


def test_workers_that_keep_dying_stop_the_run_saying_what_finished():
    import multiprocessing as mp

    got: list[int] = []

    def kill_every_worker(i: int, row: object) -> None:
        got.append(i)
        for child in mp.active_children():
            os.kill(child.pid, signal.SIGKILL)

    with pytest.raises(WorkerLostError, match=r"died in each of 1 pool\(s\) started; \d of 4 tasks finished") as exc:
        run_tasks(run_rollout, _rollouts(300)[:4], workers=2, on_result=kill_every_worker, max_retries=0)
    assert exc.value.done == len(got) < 4


def test_a_stopped_run_says_in_one_line_what_is_saved(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["kiwi", "benchmark", "--workers", "2"])
    with RunFolder(tmp_path, "episodes.jsonl", {}, ["a", "b", "c"], "kiwi benchmark", what="episodes") as folder:
        folder.append(2, {"x": 1})
        assert stopped(folder, WorkerLostError(1, 3, "a worker process died in each of 4 pool(s) started")) == 1
        assert stopped(folder, KeyboardInterrupt()) == 130
    lost, interrupted = capsys.readouterr().err.strip().splitlines()
    saved = f"1 of 3 episodes are saved in {tmp_path / 'episodes.jsonl'}; continue with: kiwi benchmark --workers 2"
    assert lost == f"kiwi benchmark: error: a worker process died in each of 4 pool(s) started; {saved} --resume"
    assert interrupted == f"kiwi benchmark: interrupted; {saved} --resume"


# --- Ray ----------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield ray
    ray.shutdown()


def test_benchmark_on_ray_gives_the_local_results(local_ray, tmp_path):
    argv = ["--quick", "--robot", "kiwi_tall", "--shield", "reserve", "--shield", "none", "--agent", "goto"]
    argv += ["--agent", "ppo:policies/kiwi_tall-reserve/model.zip", "--no-reference"]
    assert main(["benchmark", *argv, "--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    assert local_ray.is_initialized()  # a Ray it did not start is left running
    assert main(["benchmark", *argv, "--workers", "2", "--out", str(tmp_path / "local")]) == 0
    assert (tmp_path / "ray" / "results.json").read_bytes() == (tmp_path / "local" / "results.json").read_bytes()


def _ray_task_pids() -> list[int]:
    """Ray workers of this process's Ray (its descendants) that are running one of our tasks."""
    children: dict[int, list[int]] = {}
    titles: dict[int, str] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
                titles[int(entry)] = Path(f"/proc/{entry}/cmdline").read_bytes().decode(errors="replace")
            except OSError:
                continue
            children.setdefault(int(stat.rsplit(")", 1)[1].split()[1]), []).append(int(entry))
    mine, todo = [], [os.getpid()]
    while todo:
        for pid in children.get(todo.pop(), []):
            mine.append(pid)
            todo.append(pid)
    return [pid for pid in mine if titles.get(pid, "").startswith("ray::_call_once_initialized")]


def test_a_ray_worker_killed_mid_task_is_retried(local_ray):
    tasks = _rollouts(600)
    killed: list[int] = []

    def kill_a_busy_worker(i: int, row: object) -> None:
        deadline = time.monotonic() + 30
        while not killed and time.monotonic() < deadline:
            busy = _ray_task_pids()
            if busy:
                killed.append(busy[0])
                os.kill(busy[0], signal.SIGKILL)
            else:
                time.sleep(0.01)

    rows = run_tasks(run_rollout, tasks, workers=2, backend="ray", on_result=kill_a_busy_worker)
    assert killed and rows == [run_rollout(t) for t in tasks]
    assert not Path(f"/proc/{killed[0]}").exists()


SHIPPED_POLICY = Path(__file__).resolve().parents[2] / "policies" / "kiwi_tall-reserve"


def test_evaluate_gives_the_same_result_for_any_worker_count():
    pytest.importorskip("stable_baselines3")
    from agents.evaluate import evaluate_model
    from agents.evaluate.policy import split_episodes
    from kiwi_tools.executor import map_in_session

    assert split_episodes(7, 10, 3) == [(3, 10), (2, 13), (2, 15)]
    assert split_episodes(2, 0, 5) == [(1, 0), (1, 1)]
    here = evaluate_model(SHIPPED_POLICY, episodes=5)
    for workers in (2, 3):
        assert evaluate_model(SHIPPED_POLICY, episodes=5, workers=workers, map_tasks=map_in_session) == here
    with pytest.raises(ConfigError, match="only through the kiwi command"):
        evaluate_model(SHIPPED_POLICY, episodes=5, workers=2)  # python -m agents.evaluate has no executor


def test_evaluate_on_ray_gives_the_local_result(local_ray):
    pytest.importorskip("stable_baselines3")
    from agents.evaluate import evaluate_model
    from kiwi_tools.executor import map_in_session

    on_ray = evaluate_model(SHIPPED_POLICY, episodes=4, workers=2, map_tasks=map_in_session, backend="ray")
    assert on_ray == evaluate_model(SHIPPED_POLICY, episodes=4)
    assert local_ray.is_initialized()  # the session it joined is left running for its owner
