"""Figures of ``kiwi benchmark`` (matplotlib, Agg): what people would rather look at than read.

Drawn from the records and traces of :mod:`kiwi_tools.benchmark.results`; the shields' colours
(:data:`SHIELD_COLOURS`) are the ones every figure of the project uses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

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


def plot_time_to_goal(out: Path, records: Sequence[dict[str, Any]]) -> Path:
    """Box plots of time-to-goal per shield, one panel per robot; failures counted in the label."""
    robots = sorted({r["robot"] for r in records})
    fig, axes = plt.subplots(1, len(robots), figsize=(6 * len(robots), 4.5), squeeze=False)
    for ax, robot in zip(axes[0], robots, strict=True):
        rs = [r for r in records if r["robot"] == robot]
        keys = sorted(
            {(r["shield"], r["agent"]) for r in rs},
            key=lambda k: (k[1], list(SHIELD_COLOURS).index(k[0]) if k[0] in SHIELD_COLOURS else 9),
        )
        data, labels, colours = [], [], []
        for shield, agent in keys:
            sel = [r for r in rs if r["shield"] == shield and r["agent"] == agent]
            ttg = [r["time_to_goal"] for r in sel if r["success"]]
            bad = sum(r["tipped"] or r["collided"] for r in sel)
            slips = sum(r["slip_steps"] > 0 for r in sel)
            data.append(ttg or [math.nan])
            labels.append(f"{_label(shield, agent)}\n{len(ttg)}/{len(sel)} ok, {slips} slip, {bad} crash")
            colours.append(shield_colour(shield))
        parts = ax.boxplot(data, patch_artist=True, showfliers=True)
        for patch, c in zip(parts["boxes"], colours, strict=True):
            patch.set_facecolor(c)
            patch.set_alpha(0.6)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_ylabel("time to goal [s]")
        ax.set_title(f"{robot}: time-to-goal by shield (successful episodes)")
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path = out / "time_to_goal.png"
    fig.savefig(path, dpi=110)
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
        figsize=(5 * max(len(dists), 1), 4.5 * len(robots)),
        subplot_kw={"projection": "polar"},
        squeeze=False,
    )
    for i, robot in enumerate(robots):
        for j, dist in enumerate(dists):
            ax = axes[i][j]
            sel = [r for r in opens if r["robot"] == robot and r["distance"] == dist]
            for shield, agent in sorted({(r["shield"], r["agent"]) for r in sel}):
                rs = sorted(
                    (r for r in sel if r["shield"] == shield and r["agent"] == agent), key=lambda r: r["direction_deg"]
                )
                th = [math.radians(r["direction_deg"]) for r in rs]
                ttg = [r["time_to_goal"] if r["success"] else math.nan for r in rs]
                ax.plot(
                    [*th, th[0]], [*ttg, ttg[0]], "o-", ms=3, color=shield_colour(shield), label=_label(shield, agent)
                )
            ref = sorted((r for r in sel if r["shield"] == sel[0]["shield"]), key=lambda r: r["direction_deg"])
            if any(r["reference_time"] is not None and not math.isnan(r["reference_time"]) for r in ref):
                th = [math.radians(r["direction_deg"]) for r in ref]
                tt = [r["reference_time"] for r in ref]
                ax.plot([*th, th[0]], [*tt, tt[0]], "k--", lw=1, label="time-optimal")
            ax.set_title(f"{robot}, {dist:g} m: time to goal [s] by direction\n(0° = toward wheel 0)", fontsize=9)
            ax.legend(fontsize=6, loc="lower left", bbox_to_anchor=(-0.15, -0.2))
    fig.tight_layout()
    path = out / "direction.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_traces(out: Path, traces: Sequence[dict[str, Any]]) -> list[Path]:
    """The traced scenario's path under each shield, and λ/σ over the episode."""
    if not traces:
        return []
    fig, ax = plt.subplots(figsize=(6, 5))
    for tr in traces:
        t = tr["trace"]
        ax.plot(t["x"], t["y"], "-", color=shield_colour(tr["shield"]), label=_label(tr["shield"], tr["agent"]))
        ax.plot(t["x"][-1:], t["y"][-1:], "o", color=shield_colour(tr["shield"]))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{traces[0]['robot']} {traces[0]['scenario']}: paths by shield")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    p1 = out / "trajectories.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for tr in traces:
        t = tr["trace"]
        for ax, key in zip(axes, ("lambda", "sigma"), strict=True):
            vals = np.array([np.nan if v is None else v for v in t[key]], dtype=float)
            ax.plot(
                t["t"], np.clip(vals, 0, 5), color=shield_colour(tr["shield"]), label=_label(tr["shield"], tr["agent"])
            )
    for ax, name in zip(axes, ("λ of the command", "σ of the requested acceleration"), strict=True):
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_ylabel(f"{name}\n(clipped at 5)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("time [s]")
    axes[0].set_title(f"{traces[0]['robot']} {traces[0]['scenario']}: reserves over the episode (< 1: shield scales)")
    fig.tight_layout()
    p2 = out / "reserves.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]


def plot_all(out: Path, records: Sequence[dict[str, Any]], traces: Sequence[dict[str, Any]]) -> list[Path]:
    """Every benchmark figure into ``out``; returns their paths."""
    paths = [plot_time_to_goal(out, records)]
    if any(r["suite"] == "open" for r in records):
        paths.append(plot_direction(out, records))
    paths += plot_traces(out, traces)
    return paths
