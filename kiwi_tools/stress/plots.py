"""The figure of ``kiwi stress`` (matplotlib, Agg, imported when drawing): sliding, crashes, tipovers, speed."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.jsonio import save_figure
from kiwi_model.spec import RobotSpec
from kiwi_tools.stress.config import StressConfig
from kiwi_tools.stress.results import StressResult
from shields import shield_label

__all__ = ["plot_stress"]


def _colour(shield: str) -> str:
    from kiwi_tools.benchmark.plots import shield_colour  # matplotlib only when drawing

    return shield_colour(shield)


_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
_LEGEND_TITLES = ("shield", "action switched every", "sensing")


def plot_stress(result: StressResult, path: Path, per_row: int = 12) -> Path:
    """Sliding share, collisions, tipovers (symlog) and mean speed per robot.

    A colour per shield, a marker per switch period, hollow when the sensing is noisy. More
    than ``per_row`` robots wrap onto further groups of panels, on the same scales.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    cfg = result.config
    chunks = [result.robots[k : k + per_row] for k in range(0, len(result.robots), per_row)]
    slots = len(cfg.shields) * len(cfg.switch_every) * len(cfg.sensing)
    width = min(len(result.robots), per_row) * max(0.45, 0.075 * slots) + 4.0
    fig = plt.figure(figsize=(max(8.0, width), 10.0 * len(chunks)), layout="constrained")
    subfigs = fig.subfigures(len(chunks), 1, squeeze=False)[:, 0]
    top_speed = max((r.mean_speed for r in result.rows), default=0.0)
    for c, robots in enumerate(chunks):
        ax_s, ax_c, ax_t, ax_v = subfigs[c].subplots(4, 1, sharex=True, height_ratios=(1.0, 0.7, 0.7, 1.0))
        _plot_chunk((ax_s, ax_c, ax_t, ax_v), result, robots)
        ax_v.set_ylim(0, max(0.1, 1.08 * top_speed))
        ax_v.set_xlim(-0.5, (per_row if len(chunks) > 1 else len(robots)) - 0.5)  # one x scale for every row
    fig.suptitle(f"kiwi stress: random corner actions in {cfg.env}, {cfg.steps} steps per rollout, seed {cfg.seed}")
    legend = fig.legend(handles=_legend_handles(cfg, Line2D), loc="outside right center", frameon=False)
    for text in legend.get_texts():
        if text.get_text() in _LEGEND_TITLES:
            text.set_fontweight("bold")
    save_figure(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _per_10k(count: int, steps: int) -> float:
    """``count`` events over ``steps`` control steps, per 10,000 steps."""
    return 1e4 * count / steps if steps else 0.0


def _plot_chunk(axes: tuple[Any, Any, Any, Any], result: StressResult, robots: Sequence[RobotSpec]) -> None:
    """One group of panels (sliding, collisions, tipovers, speed, top to bottom) for ``robots``."""
    ax_s, ax_c, ax_t, ax_v = axes
    cfg = result.config
    x_of = {r.name: k for k, r in enumerate(robots)}
    modes = [(k, s) for k in cfg.switch_every for s in cfg.sensing]
    slots = len(cfg.shields) * len(modes)
    step = 0.84 / slots  # each rollout its own slot: shields side by side, their modes within
    for row in result.rows:
        if row.robot not in x_of:
            continue
        slot = cfg.shields.index(row.shield) * len(modes) + modes.index((row.switch_every, row.sensing))
        x = x_of[row.robot] + (slot - (slots - 1) / 2) * step
        colour = _colour(row.shield)
        style = {
            "marker": _MARKERS[cfg.switch_every.index(row.switch_every) % len(_MARKERS)],
            "color": colour,
            "markerfacecolor": colour if cfg.sensing.index(row.sensing) == 0 else "white",
            "markersize": 5.5,
            "linestyle": "none",
        }
        ax_s.plot([x], [row.sliding_pct], **style)
        ax_c.plot([x], [_per_10k(row.collisions, row.steps)], **style)
        ax_t.plot([x], [_per_10k(row.tipovers, row.steps)], **style)
        ax_v.plot([x], [row.mean_speed], **style)
    ax_s.set_yscale("symlog", linthresh=0.1, linscale=0.5)
    ax_s.set_yticks([0, 0.1, 1, 10, 100], ["0", "0.1", "1", "10", "100"])
    ax_s.set_ylim(-0.02, 150)
    ax_s.set_ylabel("steps with a sliding wheel [%]\n(symlog)")
    for ax, what in ((ax_c, "collisions"), (ax_t, "tipovers without\na collision")):
        ax.set_yscale("symlog", linthresh=1.0, linscale=0.5)
        ax.set_yticks([0, 1, 10, 100, 1000, 10000], ["0", "1", "10", "100", "1000", "10000"])
        ax.set_ylim(-0.2, 15000)
        ax.set_ylabel(f"{what}\nper 10,000 steps")
    ax_v.set_ylabel("mean speed [m/s]")
    for ax in axes:
        ax.grid(axis="y", alpha=0.3)
        for k in range(1, len(robots)):
            ax.axvline(k - 0.5, color="#cccccc", linewidth=0.8, zorder=0)
    ax_v.set_xticks(range(len(robots)))
    labels = [f"{r.name} ({r.n_wheels} wheels)" for r in robots]
    ax_v.set_xticklabels(labels, rotation=45, ha="right", rotation_mode="anchor", fontsize=9)


def _legend_handles(cfg: StressConfig, line: Any) -> list[Any]:
    """Legend entries in three groups (shield colours, switch markers, sensing fill), each under a title."""

    def title(text: str) -> Any:
        return line([], [], linestyle="none", label=text)

    shield_t, switch_t, sensing_t = _LEGEND_TITLES
    handles = [title(shield_t)]
    handles += [
        line([], [], color=_colour(s), marker="o", linestyle="none", label=shield_label(s)) for s in cfg.shields
    ]
    handles.append(title(switch_t))
    handles += [
        line(
            [],
            [],
            color="black",
            marker=_MARKERS[m % len(_MARKERS)],
            linestyle="none",
            label=f"{k} step" + ("s" if k != 1 else ""),
        )
        for m, k in enumerate(cfg.switch_every)
    ]
    handles.append(title(sensing_t))
    handles += [
        line(
            [], [], color="black", marker="o", markerfacecolor="black" if s == 0 else "white", linestyle="none", label=n
        )
        for s, n in enumerate(cfg.sensing)
    ]
    return handles
