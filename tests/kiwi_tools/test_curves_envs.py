"""kiwi curves keeps runs from another env apart from the open-arena ones, and says so in the title."""

from __future__ import annotations

import json

from kiwi_tools.curves import load_curves, plot_curves


def _run(folder, shield, env=None):
    folder.mkdir()
    point = {"success_rate": 1.0, "time_to_goal_mean": 2.0, "cumulative_violations": 0}
    points = [{"timesteps": t, **point} for t in (1, 2)]
    run = {"shield": shield, "robot": "kiwi_tall", "seed": 1, "points": points}
    (folder / "curves.json").write_text(json.dumps(run))
    if env is not None:
        (folder / "safety_record.json").write_text(json.dumps({"env": env}))
    return folder


def test_an_obstacle_run_is_its_own_curve(tmp_path):
    runs = load_curves(
        [
            _run(tmp_path / "a", "reserve+stop", "KiwiDriveObstacles-v0"),
            _run(tmp_path / "b", "reserve+stop", "KiwiDrive-v0"),
            _run(tmp_path / "c", "reserve"),  # curves.json alone: the open arena
        ]
    )
    assert sorted(runs) == ["reserve", "reserve+stop", "reserve+stop, KiwiDriveObstacles-v0"]
    assert [r["env"] for r in runs["reserve"]] == ["KiwiDrive-v0"]
    png = plot_curves(runs, tmp_path / "c.png")
    assert png.is_file() and png.stat().st_size > 0
