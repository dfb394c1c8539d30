"""The figures people look at stay readable: no overlapping tick labels, legends off the data, one look per series.

Each figure is caught where it is saved (``save_figure`` patched in the drawing module), drawn
on its canvas, and checked from the artists' rendered extents, as a reader would see them.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from matplotlib.colors import to_hex  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from kiwi_tools.benchmark import BenchmarkConfig, run_benchmark  # noqa: E402
from kiwi_tools.benchmark import plots as bench_plots  # noqa: E402
from kiwi_tools.benchmark.results import traces_of  # noqa: E402
from kiwi_tools.stress import StressConfig, run_stress  # noqa: E402
from kiwi_tools.stress import plots as stress_plots  # noqa: E402


def _overlap(a: Any, b: Any, slack: float = 1.0) -> bool:
    """Whether two display-space boxes overlap by more than ``slack`` pixels each way."""
    return a.x0 + slack < b.x1 and b.x0 + slack < a.x1 and a.y0 + slack < b.y1 and b.y0 + slack < a.y1


def _problems(fig: Any) -> list[str]:
    """What a reader would trip over in ``fig``: overlapping tick labels, a legend on the data, a shared look.

    Legend entries must differ in look within a group (a legend of several keys puts a title
    entry, drawn empty, before each).
    """
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    found: list[str] = []
    for k, ax in enumerate(fig.axes):
        for axis in (ax.xaxis, ax.yaxis):
            labels = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text().strip()]
            boxes = [t.get_window_extent(renderer) for t in labels]
            for (ta, ba), (tb, bb) in itertools.combinations(zip(labels, boxes, strict=True), 2):
                if _overlap(ba, bb):
                    found.append(f"axes {k}: tick labels {ta.get_text()!r} and {tb.get_text()!r} overlap")
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for k, ax in enumerate(fig.axes):
            if _overlap(box, ax.get_window_extent(renderer), slack=2.0):
                found.append(f"a legend covers axes {k}")
        looks: dict[tuple[str, str, str, str], str] = {}
        for handle, text in zip(legend.legend_handles, legend.get_texts(), strict=True):
            if not isinstance(handle, Line2D) or not text.get_text().strip():
                continue
            if handle.get_marker() in (None, "None", "") and handle.get_linestyle() in ("None", ""):
                looks = {}  # a group title, drawn as an empty entry: each group is its own key
                continue
            face = handle.get_markerfacecolor()
            look = (to_hex(handle.get_color()), str(handle.get_linestyle()), str(handle.get_marker()), to_hex(face))
            if look in looks:
                found.append(f"legend entries {looks[look]!r} and {text.get_text()!r} look the same")
            looks[look] = text.get_text()
    return found


@pytest.fixture()
def caught(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The figures the drawing modules save, by file name, instead of writing them."""
    figures: dict[str, Any] = {}

    def keep(fig: Any, path: Path, **_: Any) -> Path:
        figures[Path(path).name] = fig
        return Path(path)

    import matplotlib.pyplot as plt

    close = plt.close
    monkeypatch.setattr(bench_plots, "save_figure", keep)
    monkeypatch.setattr(stress_plots, "save_figure", keep)
    monkeypatch.setattr(plt, "close", lambda *a, **k: None)  # keep the figures alive to inspect them
    yield figures
    for fig in figures.values():
        close(fig)


def test_benchmark_figures_are_readable(caught: dict[str, Any], tmp_path: Path) -> None:
    cfg = BenchmarkConfig.load(
        None,
        robots=["kiwi", "kiwi_tall"],
        shields=["reserve", "constant-safe", "constant-datasheet", "none", "reserve+stop"],
        agents=["goto"],
        directions=4,
        distances=[1.0],
        obstacle_layouts=1,
        trace_scenario=[180.0, 1.0],
    )
    records, _ = run_benchmark(cfg, progress=False)
    bench_plots.plot_all(tmp_path, records, traces_of(records))
    assert set(caught) == {"time_to_goal.png", "direction.png", "trajectories.png", "reserves.png"}
    problems = {name: _problems(fig) for name, fig in caught.items()}
    assert not any(problems.values()), problems


def test_stress_figure_is_readable(caught: dict[str, Any], tmp_path: Path) -> None:
    cfg = StressConfig(
        robots=("kiwi", "kiwi_tall"), generated=1, shields=("reserve", "constant-safe", "none"), steps=60
    )
    stress_plots.plot_stress(run_stress(cfg, progress=False), tmp_path / "stress.png")
    assert not _problems(caught["stress.png"])


def test_the_check_sees_an_unreadable_figure() -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1], [0, 1], color="red", label="a")
    ax.plot([0, 1], [1, 0], color="red", label="b")
    ax.set_xticks(range(8), [f"a long label {k}" for k in range(8)])
    ax.legend(loc="center")
    found = _problems(fig)
    plt.close(fig)
    assert any("tick labels" in p for p in found)
    assert any("covers axes" in p for p in found)
    assert any("look the same" in p for p in found)
