"""Running a sweep: which trials are finished, the rest through the executor, each record streamed as it lands."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.jsonio import check_writable, write_text
from kiwi_model.config import ConfigError
from kiwi_tools.executor import BACKENDS, run_tasks
from kiwi_tools.sweep.config import SweepConfig, Trial, expand
from kiwi_tools.sweep.trials import TrialJob, finished_record, marker_settings, run_trial

__all__ = ["RECORDS_FILE", "SweepInterrupted", "plan", "run_sweep"]

SOURCE = "kiwi sweep"
#: one JSON line per finished trial, appended as each finishes.
RECORDS_FILE = "sweep.jsonl"
TRIALS_DIR = "trials"


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) during a sweep: ``done`` of ``total`` trials are finished in ``out``."""

    def __init__(self, done: int, total: int, out: Path) -> None:
        super().__init__(f"interrupted; {done} of {total} trials finished in {out} (--resume continues)")
        self.done, self.total, self.out = done, total, out


def _differs(theirs: dict[str, Any], mine: dict[str, Any]) -> str:
    for key in mine:
        if key == "train" and isinstance(theirs.get(key), dict):
            inner = [k for k in mine[key] if theirs[key].get(k) != mine[key][k]]
            if inner:
                return inner[0]
        elif theirs.get(key) != mine[key]:
            return key
    return "settings"


def plan(trials: Sequence[Trial], out: Path, resume: bool) -> dict[str, dict[str, Any]]:
    """The records of the trials already finished in ``out`` (by name); refuses what must not be overwritten.

    Raises:
        ConfigError: ``out`` holds a sweep and ``resume`` is off, or a finished trial of
            the same name was trained with other settings.
    """
    root = out / TRIALS_DIR
    if not resume and ((out / RECORDS_FILE).exists() or (root.is_dir() and any(root.iterdir()))):
        raise ConfigError(
            SOURCE, "--out", f"{out} already holds a sweep; --resume continues it, or choose another --out"
        )
    done: dict[str, dict[str, Any]] = {}
    for trial in trials:
        folder = root / trial.name
        record = finished_record(trial, folder)
        if record is not None:
            done[trial.name] = record
            continue
        theirs = marker_settings(folder)
        if theirs is not None and theirs != trial.spec():
            raise ConfigError(
                SOURCE,
                "--resume",
                f"{folder} was trained with another {_differs(theirs, trial.spec())}; resume with the sweep "
                "file it was run with, or choose another --out",
            )
    return done


class RecordLog:
    """``sweep.jsonl``: exactly the records of the finished trials, one line each, appended as trials finish."""

    def __init__(self, path: Path, trials: Sequence[Trial], done: dict[str, dict[str, Any]]) -> None:
        self.path = path
        order = {t.name: i for i, t in enumerate(trials)}
        kept: list[str] = []
        seen: set[str] = set()
        if path.exists():  # lines of a previous run whose trial is still finished, in their order
            for line in path.read_text().splitlines():
                try:
                    name = json.loads(line).get("trial")
                except (ValueError, AttributeError):
                    continue  # a line cut short when the driver was stopped mid-write
                if name in done and name not in seen:
                    kept.append(json.dumps(done[name]))
                    seen.add(name)
        kept += [json.dumps(done[n]) for n in sorted(set(done) - seen, key=order.__getitem__)]
        if kept or path.exists():
            write_text(path, "".join(f"{line}\n" for line in kept))

    def append(self, record: dict[str, Any]) -> None:
        """Add one finished trial's record (flushed to disk before the next trial is reported)."""
        with open(self.path, "a") as fh:
            fh.write(json.dumps(record) + "\n")
            fh.flush()
            os.fsync(fh.fileno())


def _line(record: dict[str, Any], k: int, n: int) -> str:
    ttg = "-" if record["time_to_goal_mean"] is None else f"{record['time_to_goal_mean']:.2f} s"
    return (
        f"kiwi sweep: [{k}/{n}] {record['trial']}: eval success {record['success_rate']:.0%}, time-to-goal {ttg}, "
        f"{record['violations']} training violations ({record['wall_time_s']} s)"
    )


def run_sweep(
    sweep: SweepConfig,
    out: str | Path,
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int = 1,
    resume: bool = False,
) -> tuple[list[Trial], list[dict[str, Any]]]:
    """Run every unfinished trial of ``sweep`` into ``out/trials``; returns the trials and their records, in order.

    Raises:
        ConfigError: bad input (the sweep file, ``--backend``, ``--address``, ``--workers``, ``--out``),
            before any trial runs.
        SweepInterrupted: on Ctrl-C; the trials finished so far are kept.
    """
    if backend not in BACKENDS:
        raise ConfigError(SOURCE, "--backend", f"unknown backend {backend!r}; choose one of: {', '.join(BACKENDS)}")
    if workers < 1:
        raise ConfigError(SOURCE, "--workers", f"must be >= 1, got {workers}")
    trials = expand(sweep)
    out = Path(out)
    created = not out.exists()
    done = plan(trials, out, resume) if not created else {}
    check_writable(out, "--out", SOURCE)
    todo = [t for t in trials if t.name not in done]
    print(
        f"kiwi sweep: {len(trials)} trials, {len(done)} finished already, {len(todo)} to run "
        f"({backend}, {workers} worker{'s' if workers > 1 else ''}) into {out}",
        flush=True,
    )
    log = RecordLog(out / RECORDS_FILE, trials, done)
    jobs = [TrialJob(t, str(out / TRIALS_DIR / t.name)) for t in todo]

    def on_result(_: int, record: dict[str, Any]) -> None:
        done[record["trial"]] = record
        log.append(record)
        print(_line(record, len(done), len(trials)), flush=True)

    try:
        run_tasks(
            run_trial, jobs, workers=workers, backend=backend, address=address, on_result=on_result, source=SOURCE
        )
    except KeyboardInterrupt:
        sys.stdout.flush()
        raise SweepInterrupted(len(done), len(trials), out) from None
    except ConfigError:  # the backend refused (no Ray, no cluster there): leave no empty --out behind
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    return trials, [done[t.name] for t in trials]
