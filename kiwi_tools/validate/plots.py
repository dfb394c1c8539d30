"""The polar figure: predicted boundary against measured onset, per start (matplotlib, headless)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.jsonio import save_figure
from kiwi_tools.validate.results import CaseResult


def plot_polar(results: Sequence[CaseResult], path: Path, title: str) -> None:
    """Predicted boundary vs measured onset (k* σ) over the planar directions, one panel per start."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    starts = sorted({r.case.start for r in results}, key=lambda s: s != "rest")
    fig, axes = plt.subplots(1, len(starts), subplot_kw={"projection": "polar"}, figsize=(5.5 * len(starts), 5.2))
    axes = np.atleast_1d(axes)
    for ax, start in zip(axes, starts, strict=True):
        rs = [r for r in results if r.case.start == start and r.case.direction[2] == 0.0]
        phi = np.array([math.atan2(r.case.direction[1], r.case.direction[0]) for r in rs])
        order = np.argsort(phi)
        phi = phi[order]
        pred = np.array([r.sigma for r in rs])[order]
        meas = np.array([r.onset * r.sigma for r in rs])[order]
        close = np.r_[phi, phi[:1]]
        ax.plot(close, np.r_[pred, pred[:1]], "-", color="k", lw=1.5, label="predicted σ boundary")
        ax.plot(close, np.r_[0.95 * pred, 0.95 * pred[:1]], ":", color="0.5", lw=1, label="0.95 / 1.10")
        ax.plot(close, np.r_[1.10 * pred, 1.10 * pred[:1]], ":", color="0.5", lw=1)
        colors = {"slip": "tab:blue", "tipover": "tab:red", "torque": "tab:orange"}
        kinds = np.array([r.binding for r in rs])[order]
        for kind, color in colors.items():
            sel = kinds == kind
            if sel.any():
                ax.plot(phi[sel], meas[sel], "o", color=color, ms=5, label=f"measured onset ({kind})")
        ax.set_title(f"{title}: from {start}", pad=14)
        ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.2), fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
