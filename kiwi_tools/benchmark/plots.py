"""Figures of ``kiwi benchmark`` (matplotlib, Agg): what people would rather look at than read.

Drawn from the records and traces of :mod:`kiwi_tools.benchmark.results`; the shields' colours
(:data:`SHIELD_COLOURS`) are the ones every figure of the project uses.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import signal
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agents.jsonio import save_figure
from kiwi_tools.benchmark.results import agent_label

__all__ = ["SHIELD_COLOURS", "plot_all", "shield_colour"]

#: One colour per shield in every figure the project draws.
SHIELD_COLOURS = {
    "reserve": "#1b7837",
    "constant-safe": "#2166ac",
    "constant-datasheet": "#d6604d",
    "none": "#762a83",
    "qp": "#bf812d",
    "reserve+stop": "#5aae61",
    "reserve+stop-const": "#35978f",
}


def shield_colour(shield: str) -> str:
    """The colour of a shield in every figure (grey for one without its own)."""
    return SHIELD_COLOURS.get(shield, "#555555")


def _label(shield: str, agent: str) -> str:
    return shield if agent == "goto" else f"{shield} / {agent_label(agent)}"


def _style(shield: str, agent: str) -> dict[str, Any]:
    """One look per (shield, agent): the shield's colour; the scripted planner solid, a policy dashed."""
    planner = agent == "goto"
    return {"color": shield_colour(shield), "ls": "-" if planner else "--", "marker": "o" if planner else "s"}


def _order(keys: set[tuple[str, str]]) -> list[tuple[str, str]]:
    """(shield, agent) pairs: the planner first, then the policies; shields in the colour table's order."""
    rank = {name: k for k, name in enumerate(SHIELD_COLOURS)}
    return sorted(keys, key=lambda k: (k[1] != "goto", rank.get(k[0], len(rank)), k[0], k[1]))


def _legend_below(fig: Any, axes: Sequence[Any], ncol: int = 3) -> None:
    """One legend for the figure, under the panels, with each entry once."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    fig.legend(list(seen.values()), list(seen), loc="lower center", ncol=ncol, fontsize=8, frameon=False)


def plot_time_to_goal(out: Path, records: Sequence[dict[str, Any]]) -> Path:
    """Horizontal box plots of time-to-goal per shield and agent, one panel per robot; failures counted beside."""
    robots = sorted({r["robot"] for r in records})
    counts = [len({(r["shield"], r["agent"]) for r in records if r["robot"] == robot}) for robot in robots]
    fig, axes = plt.subplots(
        len(robots),
        1,
        figsize=(10, 1.0 + 0.42 * sum(counts) + 0.9 * len(robots)),
        squeeze=False,
        gridspec_kw={"height_ratios": counts},
    )
    for ax, robot in zip(axes[:, 0], robots, strict=True):
        rs = [r for r in records if r["robot"] == robot]
        keys = _order({(r["shield"], r["agent"]) for r in rs})[::-1]  # matplotlib draws the first row lowest
        data, labels, notes = [], [], []
        for shield, agent in keys:
            sel = [r for r in rs if r["shield"] == shield and r["agent"] == agent]
            ttg = [r["time_to_goal"] for r in sel if r["success"]]
            bad = sum(r["tipped"] or r["collided"] for r in sel)
            slips = sum(r["slip_steps"] > 0 for r in sel)
            data.append(ttg or [math.nan])
            labels.append(_label(shield, agent))
            notes.append(f"{len(ttg)}/{len(sel)} ok · {slips} slip · {bad} crash/tip")
        parts = ax.boxplot(data, orientation="horizontal", patch_artist=True, showfliers=True, widths=0.6)
        for patch, (shield, agent) in zip(parts["boxes"], keys, strict=True):
            patch.set_facecolor(shield_colour(shield))
            patch.set_alpha(0.65 if agent == "goto" else 0.35)
            patch.set_hatch("" if agent == "goto" else "//")
        ax.set_yticks(range(1, len(labels) + 1), labels, fontsize=8)
        top = max((max(d) for d in data if not math.isnan(d[0])), default=1.0)
        ax.set_xlim(0, top * 1.45)
        for k, note in enumerate(notes, start=1):
            ax.text(top * 1.04, k, note, va="center", fontsize=7, color="dimgray")
        ax.set_xlabel("time to goal [s] (episodes that reached the goal)")
        ax.set_title(f"{robot}: time-to-goal by shield and agent (hatched: a PPO policy; right: episodes)", fontsize=10)
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    path = out / "time_to_goal.png"
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def plot_direction(out: Path, records: Sequence[dict[str, Any]]) -> Path:
    """Time-to-goal against goal direction (relative to wheel 0), per robot and distance."""
    opens = [r for r in records if r["suite"] == "open"]
    robots = sorted({r["robot"] for r in opens})
    dists = sorted({r["distance"] for r in opens})
    fig, axes = plt.subplots(
        len(robots),
        max(len(dists), 1),
        figsize=(5.2 * max(len(dists), 1), 4.6 * len(robots) + 1.4),
        subplot_kw={"projection": "polar"},
        squeeze=False,
    )
    for i, robot in enumerate(robots):
        for j, dist in enumerate(dists):
            ax = axes[i][j]
            sel = [r for r in opens if r["robot"] == robot and r["distance"] == dist]
            for shield, agent in _order({(r["shield"], r["agent"]) for r in sel}):
                rs = sorted(
                    (r for r in sel if r["shield"] == shield and r["agent"] == agent), key=lambda r: r["direction_deg"]
                )
                th = [math.radians(r["direction_deg"]) for r in rs]
                ttg = [r["time_to_goal"] if r["success"] else math.nan for r in rs]
                ax.plot(
                    [*th, th[0]], [*ttg, ttg[0]], ms=2.5, lw=1.3, label=_label(shield, agent), **_style(shield, agent)
                )
            ref = sorted((r for r in sel if r["shield"] == sel[0]["shield"]), key=lambda r: r["direction_deg"])
            if any(r["reference_time"] is not None and not math.isnan(r["reference_time"]) for r in ref):
                th = [math.radians(r["direction_deg"]) for r in ref]
                tt = [r["reference_time"] for r in ref]
                ax.plot([*th, th[0]], [*tt, tt[0]], "k:", lw=1.4, label="time-optimal")
            ax.set_title(f"{robot}, {dist:g} m: time to goal [s] by direction\n(0° = toward wheel 0)", fontsize=9)
            ax.tick_params(labelsize=7)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    _legend_below(fig, list(axes.ravel()), ncol=3)
    path = out / "direction.png"
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def plot_traces(out: Path, traces: Sequence[dict[str, Any]]) -> list[Path]:
    """The traced scenario's path under each shield, and λ/σ over the episode."""
    if not traces:
        return []
    order = _order({(tr["shield"], tr["agent"]) for tr in traces})
    traces = sorted(traces, key=lambda tr: order.index((tr["shield"], tr["agent"])))
    fig, ax = plt.subplots(figsize=(11, 4.2))
    for tr in traces:
        t, style = tr["trace"], _style(tr["shield"], tr["agent"])
        ax.plot(t["x"], t["y"], color=style["color"], ls=style["ls"], lw=1.6, label=_label(tr["shield"], tr["agent"]))
        ax.plot(t["x"][-1:], t["y"][-1:], marker=style["marker"], color=style["color"], ms=6)
    first = traces[0]["trace"]
    ax.plot(first["x"][:1], first["y"][:1], "k^", ms=8, label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{traces[0]['robot']} {traces[0]['scenario']}: paths by shield (marker: where the episode ended)")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p1 = out / "trajectories.png"
    save_figure(fig, p1, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for tr in traces:
        t, style = tr["trace"], _style(tr["shield"], tr["agent"])
        for ax, key in zip(axes, ("lambda", "sigma"), strict=True):
            vals = np.array([np.nan if v is None else v for v in t[key]], dtype=float)
            ax.plot(
                t["t"],
                np.clip(vals, 0, 5),
                color=style["color"],
                ls=style["ls"],
                lw=1.2,
                label=_label(tr["shield"], tr["agent"]),
            )
    for ax, name in zip(axes, ("λ of the command", "σ of the requested acceleration"), strict=True):
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_ylabel(f"{name}\n(clipped at 5)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.0), frameon=False)
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(
        f"{traces[0]['robot']} {traces[0]['scenario']}: reserves over the episode (< 1: the shield scales)"
    )
    fig.tight_layout()
    p2 = out / "reserves.png"
    save_figure(fig, p2, dpi=110)
    plt.close(fig)
    return [p1, p2]


def _draw(job: str, out: Path, records: Sequence[dict[str, Any]], traces: Sequence[dict[str, Any]]) -> list[Path]:
    """One of :func:`plot_all`'s figures (``"direction"``, ``"traces"`` or ``"time_to_goal"``)."""
    if job == "direction":
        return [plot_direction(out, records)]
    if job == "traces":
        return plot_traces(out, traces)
    return [plot_time_to_goal(out, records)]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's, which holds it while outputs are written


def plot_all(
    out: Path, records: Sequence[dict[str, Any]], traces: Sequence[dict[str, Any]], workers: int = 1
) -> list[Path]:
    """Every benchmark figure into ``out``; returns their paths.

    With ``workers`` > 1 (and processes that fork) the figures are drawn side by
    side in that many processes, the slowest first; they are the same files.
    """
    jobs = (["direction"] if any(r["suite"] == "open" for r in records) else []) + (["traces"] if traces else [])
    jobs.append("time_to_goal")
    forks = "fork" in mp.get_all_start_methods() and mp.get_start_method(allow_none=True) in (None, "fork")
    if workers <= 1 or not forks:
        drawn = {job: _draw(job, out, records, traces) for job in jobs}
    else:
        ctx = mp.get_context("fork")
        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx, initializer=_ignore_sigint) as pool:
            futures = {job: pool.submit(_draw, job, out, records, traces) for job in jobs}
            drawn = {job: f.result() for job, f in futures.items()}
    order = ["time_to_goal", "direction", "traces"]  # the paths in the order the serial drawing gave them
    return [path for job in order if job in drawn for path in drawn[job]]
