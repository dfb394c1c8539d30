"""Learning curves of ``kiwi train`` runs: ``kiwi curves RUN_DIR ...``.

Reads the ``curves.json`` that ``kiwi train`` writes in every run folder and
draws three panels against training timesteps: the periodic evaluation's
success rate, its mean time-to-goal over successful episodes, and the
cumulative violations counted during training (tipovers + sliding-wheel
steps + collisions, symmetric-log scale). One colour per shield; each seed a
thin line, their mean a thick one.

With no RUN_DIR it reads ``policies/*/`` and ``runs/curves/*/`` (the shipped
policies and the extra seeds of docs/training.md).
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.jsonio import save_figure

__all__ = ["DEFAULT_GLOBS", "iqm", "iqm_band", "load_curves", "main", "plot_curves"]

DEFAULT_GLOBS: tuple[str, ...] = ("policies/*/curves.json", "runs/curves/*/curves.json")
SHIELD_ORDER: tuple[str, ...] = ("reserve", "constant-safe", "none")
COLOURS: dict[str, str] = {"reserve": "tab:green", "constant-safe": "tab:blue", "none": "tab:red"}
PANELS: tuple[tuple[str, str], ...] = (
    ("success_rate", "eval success rate"),
    ("time_to_goal_mean", "eval time-to-goal [s]"),
    ("cumulative_violations", "training violations (cumulative)"),
)


#: The env a run trained in when its folder does not say (curves.json alone).
DEFAULT_ENV = "KiwiDrive-v0"


def load_curves(paths: Sequence[str | Path]) -> dict[str, list[dict[str, Any]]]:
    """``{shield: [curves.json content, ...]}`` from run folders or curves.json paths.

    A run trained in another env than KiwiDrive-v0 (its folder's safety_record.json
    says which) is keyed ``"SHIELD, ENV"``, apart from the open-arena runs.
    """
    runs: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for p in paths:
        f = Path(p)
        f = f / "curves.json" if f.is_dir() else f
        if not f.is_file():
            raise FileNotFoundError(f"{f}: no curves.json (is it a kiwi train output folder?)")
        data = json.loads(f.read_text())
        data["path"] = str(f)
        record = f.parent / "safety_record.json"
        data["env"] = json.loads(record.read_text()).get("env", DEFAULT_ENV) if record.is_file() else DEFAULT_ENV
        key = data["shield"] if data["env"] == DEFAULT_ENV else f"{data['shield']}, {data['env']}"
        runs[key].append(data)
    return dict(runs)


def _series(run: dict[str, Any], key: str) -> tuple[np.ndarray, np.ndarray]:
    pts = run["points"]
    t = np.array([p["timesteps"] for p in pts], dtype=float)
    y = np.array([math.nan if p[key] is None else p[key] for p in pts], dtype=float)
    return t, y


def iqm(x: np.ndarray) -> float:
    """Interquartile mean of the finite values of ``x``: the mean of the middle half (NaN if none)."""
    v = np.sort(x[np.isfinite(x)])
    cut = int(0.25 * len(v))  # as scipy.stats.trim_mean(v, 0.25), which rliable's IQM is
    return float(np.mean(v[cut : len(v) - cut])) if len(v) else math.nan


def iqm_band(
    ys: np.ndarray, ci: float = 0.95, n_boot: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column of ``ys`` (runs x points): the IQM over runs and its percentile bootstrap interval.

    The runs are resampled with replacement ``n_boot`` times (a seeded generator, so a
    figure is drawn the same each time); NaNs (no successful episode yet) are left out.

    Returns:
        (IQM, lower, upper), each of one value per column.
    """
    rng = np.random.default_rng(seed)
    mid, lo, hi = (np.full(ys.shape[1], math.nan) for _ in range(3))
    for j in range(ys.shape[1]):
        v = ys[:, j][np.isfinite(ys[:, j])]
        if not len(v):
            continue
        mid[j] = iqm(v)
        n, cut = len(v), int(0.25 * len(v))
        resampled = np.sort(v[rng.integers(0, n, (n_boot, n))], axis=1)
        lo[j], hi[j] = np.quantile(resampled[:, cut : n - cut].mean(axis=1), [(1 - ci) / 2, (1 + ci) / 2])
    return mid, lo, hi


def plot_curves(
    runs: dict[str, list[dict[str, Any]]], out: str | Path, title: str | None = None, band: bool = False
) -> Path:
    """Draw the three panels for every shield in ``runs`` into ``out`` (PNG).

    With ``band``, a shield of several seeds is drawn as its IQM with a 95 % bootstrap band.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
    shields = [s for s in SHIELD_ORDER if s in runs] + sorted(set(runs) - set(SHIELD_ORDER))
    for shield in shields:
        colour = COLOURS.get(shield)
        for ax, (key, _) in zip(axes, PANELS, strict=True):
            ts, ys = [], []
            for run in runs[shield]:
                t, y = _series(run, key)
                ax.plot(t, y, color=colour, alpha=0.3, lw=0.9)
                ts.append(t)
                ys.append(y)
            grid = ts[0]
            if all(len(t) == len(grid) and np.allclose(t, grid) for t in ts):
                with warnings.catch_warnings():  # a shield with no success yet has no time-to-goal: NaN
                    warnings.simplefilter("ignore", RuntimeWarning)
                    mean = np.nanmean(np.vstack(ys), axis=0) if len(ys) > 1 else ys[0]
                label = f"{shield} ({len(ys)} seed{'s' if len(ys) > 1 else ''})"
                if band and len(ys) > 1:
                    mean, lo, hi = iqm_band(np.vstack(ys))
                    ax.fill_between(grid, lo, hi, color=colour, alpha=0.2, lw=0)
                    label = f"{shield} (IQM, 95% CI, {len(ys)} seeds)"
                ax.plot(grid, mean, color=colour, lw=2.2, label=label)
    for ax, (key, label) in zip(axes, PANELS, strict=True):
        ax.set_xlabel("training timesteps")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if key == "success_rate":
            ax.set_ylim(-0.03, 1.03)
        if key == "cumulative_violations":
            ax.set_yscale("symlog", linthresh=10)
    axes[0].legend(loc="lower right")
    robots = sorted({r["robot"] for rs in runs.values() for r in rs})
    envs = sorted({r.get("env", DEFAULT_ENV) for rs in runs.values() for r in rs}, key=lambda e: e != DEFAULT_ENV)
    fig.suptitle(title or f"PPO on {', '.join(envs)} ({', '.join(robots)}) through each shield")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return out


def _fmt(x: float | None) -> str:
    return "-" if x is None or math.isnan(x) else f"{x:.3f}"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``kiwi curves [RUN_DIR ...] [--out PNG]``."""
    p = argparse.ArgumentParser(
        prog="kiwi curves", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("runs", nargs="*", help="kiwi train output folders (default: policies/* and runs/curves/*)")
    p.add_argument("--out", default="docs/figures/learning_curves.png", help="PNG to write")
    args = p.parse_args(argv)
    paths = args.runs or sorted(str(f) for g in DEFAULT_GLOBS for f in Path().glob(g))
    if not paths:
        p.error("no runs given and none found in " + ", ".join(DEFAULT_GLOBS))
    runs = load_curves(paths)
    out = plot_curves(runs, args.out)
    for shield, rs in runs.items():
        finals = ", ".join(
            f"s{r['seed']}: {r['points'][-1]['success_rate']:.0%} / {_fmt(r['points'][-1]['time_to_goal_mean'])} s"
            for r in rs
        )
        print(f"{shield:36s} final eval success / time-to-goal: {finals}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
