"""One trial, in a worker: ``kiwi train``'s own :func:`agents.train.train` into ``OUT/trials/NAME``, then a done marker.

A trial is finished when its done marker (``trial.json``, written atomically
after every training output) exists, records this trial's settings, and the
policy weights beside it still have the SHA-256 it records. A trial that is
not finished is run again from scratch: its folder is emptied first (a
checkpoint resume would not repeat a fresh run's environment states, so its
results would differ from an uninterrupted sweep's).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.jsonio import write_json
from agents.policy_files import WEIGHTS_FILE
from kiwi_tools.sweep.config import Trial

__all__ = ["DONE_FILE", "NONDETERMINISTIC", "TRAIN_OUTPUTS", "TrialJob", "finished_record", "run_trial"]

#: the done marker, written last.
DONE_FILE = "trial.json"
#: what ``kiwi train`` writes into its ``--out`` (a finished trial has them all).
TRAIN_OUTPUTS: tuple[str, ...] = ("policy.safetensors", "model.zip", "config.yaml", "safety_record.json", "curves.json")
#: record fields that depend on the machine's speed (the rest is the same for every run of a seed).
NONDETERMINISTIC: tuple[str, ...] = ("wall_time_s", "steps_per_s")
#: the training log (what ``kiwi train`` prints) beside the outputs.
LOG_FILE = "train.log"


@dataclass(frozen=True)
class TrialJob:
    """What a worker gets: the trial and the folder to train into (on a cluster, a shared filesystem)."""

    trial: Trial
    folder: str


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def trial_record(trial: Trial, safety: dict[str, Any], weights_sha256: str) -> dict[str, Any]:
    """A trial's row: its grid point, the final evaluation and the training's safety counts."""
    ev, tr = safety["final_eval"], safety["training"]
    return {
        "trial": trial.name,
        **dict(trial.point),
        "shield": trial.shield,
        "robot": trial.robot,
        "env": trial.env,
        "seed": trial.seed,
        "timesteps": safety["timesteps"],
        "success_rate": ev["success_rate"],
        "time_to_goal_mean": ev["time_to_goal_mean"],
        "eval_violations": ev["eval_violations"],
        "episodes": tr["episodes"],
        "tipovers": tr["tipovers"],
        "slip_steps": tr["slip_steps"],
        "collisions": tr["collisions"],
        "violations": tr["violations"],
        "weights_sha256": weights_sha256,
        "wall_time_s": safety["wall_time_s"],
        "steps_per_s": safety["steps_per_s"],
    }


def run_trial(job: TrialJob) -> dict[str, Any]:
    """Train ``job.trial`` into ``job.folder`` from scratch; returns its record (also in the done marker)."""
    from agents.train import train

    trial, folder = job.trial, Path(job.folder)
    if folder.exists():  # an unfinished trial from an interrupted sweep: start it again
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    with open(folder / LOG_FILE, "w") as log, contextlib.redirect_stdout(log):
        safety = train(
            trial.train_config(),
            trial.shield,
            robot=trial.robot,
            env_id=trial.env,
            timesteps=trial.timesteps,
            seed=trial.seed,
            out=folder,
            progress_bar=False,
        )
    record = trial_record(trial, safety, _sha256(folder / WEIGHTS_FILE))
    write_json(folder / DONE_FILE, {"schema": 1, "trial": trial.spec(), "record": record})
    return record


def finished_record(trial: Trial, folder: Path) -> dict[str, Any] | None:
    """The record of ``trial`` if ``folder`` holds it finished, else None.

    Returns None as well for a marker of other settings; the caller decides whether
    that is an error (:func:`kiwi_tools.sweep.runner.plan`).
    """
    try:
        marker = json.loads((folder / DONE_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(marker, dict) or marker.get("trial") != trial.spec():
        return None
    record = marker.get("record")
    if not isinstance(record, dict) or not all((folder / f).is_file() for f in TRAIN_OUTPUTS):
        return None
    if record.get("weights_sha256") != _sha256(folder / WEIGHTS_FILE):
        return None
    return record


def marker_settings(folder: Path) -> dict[str, Any] | None:
    """The settings a done marker in ``folder`` records (None: no readable marker)."""
    try:
        marker = json.loads((folder / DONE_FILE).read_text())
    except (OSError, ValueError):
        return None
    spec = marker.get("trial") if isinstance(marker, dict) else None
    return spec if isinstance(spec, dict) else None
