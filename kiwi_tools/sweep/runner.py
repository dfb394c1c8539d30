"""Running a sweep: which trials are finished, the rest through the executor, each record streamed as it lands."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.jsonio import check_writable
from kiwi_model.config import ConfigError
from kiwi_tools.executor import WorkerLostError, backend_session, check_backend, run_tasks
from kiwi_tools.runfolder import LOCK_NAME, RunFolder, deferred_sigint
from kiwi_tools.sweep.config import SweepConfig, Trial, expand
from kiwi_tools.sweep.outputs import write_outputs
from kiwi_tools.sweep.trials import TrialJob, finished_record, marker_settings, run_trial

__all__ = ["RECORDS_FILE", "TRIALS_DIR", "SweepResult", "SweepStoppedError", "plan", "run_sweep"]

SOURCE = "kiwi sweep"
#: one JSON line per finished trial, appended as each finishes.
RECORDS_FILE = "sweep.jsonl"
TRIALS_DIR = "trials"


class SweepStoppedError(Exception):
    """The sweep stopped before its end: Ctrl-C (``cause`` a KeyboardInterrupt) or workers that kept dying.

    The trials finished so far are saved (``folder.done``); ``--resume`` continues.
    """

    def __init__(self, folder: RunFolder, cause: BaseException) -> None:
        super().__init__(f"{len(folder.done)} of {len(folder.keys)} trials finished")
        self.folder, self.cause = folder, cause


def _differs(theirs: dict[str, Any], mine: dict[str, Any]) -> str:
    for key in mine:
        if key == "train" and isinstance(theirs.get(key), dict):
            inner = [k for k in mine[key] if theirs[key].get(k) != mine[key][k]]
            if inner:
                return inner[0]
        elif theirs.get(key) != mine[key]:
            return key
    return "settings"


def plan(trials: Sequence[Trial], out: Path, resume: bool) -> None:
    """Refuse what must not be overwritten: a sweep in ``out`` without ``resume``, a trial of other settings.

    Raises:
        ConfigError: ``out`` holds a sweep and ``resume`` is off (rerunning would redo every
            trial), or a trial folder's done marker records other settings.
    """
    root = out / TRIALS_DIR
    if not resume and ((out / RECORDS_FILE).exists() or (root.is_dir() and any(root.iterdir()))):
        raise ConfigError(
            SOURCE, "--out", f"{out} already holds a sweep; --resume continues it, or choose another --out"
        )
    for trial in trials:
        theirs = marker_settings(root / trial.name)
        if theirs is not None and theirs != trial.spec():
            raise ConfigError(
                SOURCE,
                "--resume",
                f"{root / trial.name} was trained with another {_differs(theirs, trial.spec())}; resume with the "
                "sweep file it was run with, or choose another --out",
            )


def _recover(stream: RunFolder, trials: Sequence[Trial], root: Path) -> None:
    """Check the stream's trials are still finished on disk; add those finished but not streamed yet.

    A trial can finish (its done marker written) after the driver stopped listening, when
    Ctrl-C came while it was writing: its record goes into the stream instead of rerunning it.

    Raises:
        ConfigError: a trial the stream records as finished has lost its outputs.
    """
    for i, trial in enumerate(trials):
        record = finished_record(trial, root / trial.name)
        if i in stream.done and record is None:
            raise ConfigError(
                SOURCE,
                "--resume",
                f"{root / trial.name} is recorded as finished in {stream.path.name} but its outputs are gone or "
                "changed; restore them, or start the sweep over in another --out",
            )
        if i not in stream.done and record is not None:
            stream.append(i, record)


def _line(record: dict[str, Any], k: int, n: int) -> str:
    ttg = "-" if record["time_to_goal_mean"] is None else f"{record['time_to_goal_mean']:.2f} s"
    return (
        f"kiwi sweep: [{k}/{n}] {record['trial']}: eval success {record['success_rate']:.0%}, time-to-goal {ttg}, "
        f"{record['violations']} training violations ({record['wall_time_s']} s)"
    )


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: its trials and their records in trial order, and the summary files written."""

    trials: list[Trial]
    records: list[dict[str, Any]]
    written: list[Path]


def run_sweep(
    sweep: SweepConfig,
    out: str | Path,
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int = 1,
    resume: bool = False,
) -> SweepResult:
    """Run every unfinished trial of ``sweep`` into ``out/trials``, then write ``summary.csv`` and the figures.

    Raises:
        ConfigError: bad input (the sweep file, ``--backend``, ``--address``, ``--workers``, ``--out``),
            before any trial runs.
        SweepStoppedError: on Ctrl-C, or when worker processes kept dying; the trials finished so far are kept.
    """
    check_backend(backend, address, SOURCE)
    if workers < 1:
        raise ConfigError(SOURCE, "--workers", f"must be >= 1, got {workers}")
    trials = expand(sweep)
    out = Path(out)
    created = not out.exists()
    if not created:
        plan(trials, out, resume)
    check_writable(out, "--out", SOURCE)
    specs, names = [t.spec() for t in trials], [t.name for t in trials]
    session = backend_session(backend, address, workers, SOURCE)
    try:
        # Ray first: an unreachable --address writes nothing
        with session, RunFolder(out, RECORDS_FILE, specs, names, SOURCE, resume, what="trials") as stream:
            try:
                _run(stream, trials, out, backend, address, workers)
                records = [stream.done[i] for i in range(len(trials))]
                with deferred_sigint():  # the summary and the figures are written as one set
                    written = write_outputs(out, trials, records, out / TRIALS_DIR)
                    stream.finish()
            except (KeyboardInterrupt, WorkerLostError) as exc:
                sys.stdout.flush()
                raise SweepStoppedError(stream, exc) from None
    except ConfigError:  # refused before any trial ran (no Ray, no cluster there): leave no empty --out behind
        if created and not any(p.name != LOCK_NAME for p in out.iterdir()):
            shutil.rmtree(out)
        raise
    return SweepResult(trials, records, written)


def _run(
    stream: RunFolder, trials: Sequence[Trial], out: Path, backend: str, address: str | None, workers: int
) -> None:
    root = out / TRIALS_DIR
    _recover(stream, trials, root)
    todo = stream.todo
    print(
        f"kiwi sweep: {len(trials)} trials, {len(trials) - len(todo)} finished already, {len(todo)} to run "
        f"({backend}, {workers} worker{'s' if workers > 1 else ''}) into {out}",
        flush=True,
    )
    # an absolute folder: a Ray worker (on another node too) does not run in this process's working directory
    jobs = [TrialJob(trials[i], str((root / trials[i].name).resolve())) for i in todo]

    def on_result(k: int, record: dict[str, Any]) -> None:
        stream.append(todo[k], record)
        print(_line(record, len(stream.done), len(trials)), flush=True)

    run_tasks(run_trial, jobs, workers=workers, backend=backend, address=address, on_result=on_result, source=SOURCE)
