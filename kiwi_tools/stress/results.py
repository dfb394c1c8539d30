"""What ``kiwi stress`` found: a row per rollout, the worst case per shield, ``results.json`` and the tables.

The figure (:mod:`kiwi_tools.stress.plots`) is drawn from these; nothing here draws.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

from kiwi_env.sim import drive_gain_scale
from kiwi_model.generate import spec_to_mapping
from kiwi_model.spec import RobotSpec
from kiwi_tools.stress.config import REFERENCE_SHIELD, SENSING_FAULTS, StressConfig
from shields import shield_label

__all__ = [
    "Condition",
    "ShieldSummary",
    "StressResult",
    "StressRow",
    "format_table",
    "result_from_json",
    "summarize",
    "with_speed_ratios",
]


class Condition(NamedTuple):
    """A rollout apart from its shield: rows with the same condition saw the same commands, sensed the same way."""

    robot: str
    switch_every: int
    sensing: str


@dataclass(frozen=True)
class StressRow:
    """One rollout's counts.

    Attributes:
        robot: robot name.
        wheels: number of wheels.
        shield: shield name.
        switch_every: action period [steps].
        sensing: sensing mode.
        steps: control steps.
        episodes: episodes the rollout stepped through.
        sliding_steps: steps with a sliding wheel.
        sliding_free_steps: of those, steps without a collision.
        tipovers: tipovers without a collision.
        tipovers_collision: tipovers on a collision step.
        collisions: collision steps (each ends an episode).
        mean_speed: mean speed of the body origin [m/s].
        speed_ratio: ``mean_speed`` over ``constant-safe``'s on the same commands
            (None without constant-safe in the run, or where it did not move).
    """

    robot: str
    wheels: int
    shield: str
    switch_every: int
    sensing: str
    steps: int
    episodes: int
    sliding_steps: int
    sliding_free_steps: int
    tipovers: int
    tipovers_collision: int
    collisions: int
    mean_speed: float
    speed_ratio: float | None = None

    @property
    def sliding_pct(self) -> float:
        """Steps with a sliding wheel [% of steps]."""
        return 100.0 * self.sliding_steps / self.steps

    @property
    def sliding_free_pct(self) -> float:
        """Steps with a sliding wheel and no collision [% of steps]."""
        return 100.0 * self.sliding_free_steps / self.steps

    @property
    def condition(self) -> Condition:
        """(robot, switch_every, sensing): rows with the same condition saw the same commands."""
        return Condition(self.robot, self.switch_every, self.sensing)


@dataclass(frozen=True)
class ShieldSummary:
    """A shield's worst case over every robot and mode.

    Attributes:
        shield: shield name.
        max_sliding_pct: the highest sliding share of one rollout [%].
        worst_robot: the robot (and mode) of that rollout; "-" when no rollout slid.
        tipovers: tipovers without a collision, summed.
        tipovers_collision: tipovers with a collision, summed.
        collisions: collisions, summed.
        min_speed_ratio: the lowest speed ratio to constant-safe (None without one).
    """

    shield: str
    max_sliding_pct: float
    worst_robot: str
    tipovers: int
    tipovers_collision: int
    collisions: int
    min_speed_ratio: float | None


@dataclass(frozen=True)
class StressResult:
    """What :func:`run_stress` returns.

    Attributes:
        config: the run's config.
        robots: every robot, presets first, then the generated ones.
        rows: one per rollout, in task order (robot, switch, sensing, shield).
        summary: one per shield, in the config's order.
    """

    config: StressConfig
    robots: tuple[RobotSpec, ...]
    rows: tuple[StressRow, ...]
    summary: tuple[ShieldSummary, ...]

    def to_json(self) -> dict[str, Any]:
        """The ``results.json`` document: the config without ``workers``, so it is the same for any worker count."""
        generated = {r.name for r in self.robots[len(self.config.robots) :]}
        return {
            "schema": 1,
            "config": {k: v for k, v in asdict(self.config).items() if k != "workers"},
            "sensing_faults": SENSING_FAULTS,
            "robots": [
                {
                    "name": r.name,
                    "generated": r.name in generated,
                    "drive_gain": drive_gain_scale(r) if self.config.tune_drives else 1.0,
                    "spec": spec_to_mapping(r),
                }
                for r in self.robots
            ],
            "rows": [
                {**asdict(r), "sliding_pct": r.sliding_pct, "sliding_free_pct": r.sliding_free_pct} for r in self.rows
            ],
            "summary": [asdict(s) for s in self.summary],
        }


_CONFIG_FIELDS = {f.name for f in dataclasses.fields(StressConfig)}


def result_from_json(doc: Mapping[str, Any]) -> StressResult:
    """The :class:`StressResult` a ``results.json`` holds (to redraw its table and figure without rerunning)."""
    cfg = StressConfig(**{k: v for k, v in doc["config"].items() if k in _CONFIG_FIELDS})
    robots = tuple(RobotSpec.from_mapping(r["spec"], "results.json", r["name"]) for r in doc["robots"])
    fields = {f.name for f in dataclasses.fields(StressRow)}
    rows = tuple(StressRow(**{k: v for k, v in r.items() if k in fields}) for r in doc["rows"])
    return StressResult(cfg, robots, rows, tuple(summarize(rows, cfg.shields)))


def with_speed_ratios(rows: Sequence[StressRow]) -> list[StressRow]:
    """``rows`` with each one's :attr:`StressRow.speed_ratio` to constant-safe on the same commands."""
    ref = {r.condition: r.mean_speed for r in rows if r.shield == REFERENCE_SHIELD}
    out = []
    for r in rows:
        base = ref.get(r.condition)
        ratio = r.mean_speed / base if base is not None and base > 0 else None
        out.append(dataclasses.replace(r, speed_ratio=ratio))
    return out


def summarize(rows: Sequence[StressRow], shields: Sequence[str]) -> list[ShieldSummary]:
    """The worst case of each shield over ``rows``."""
    out = []
    for shield in shields:
        mine = [r for r in rows if r.shield == shield]
        if not mine:
            continue
        worst = max(mine, key=lambda r: r.sliding_pct)  # the first of equals: task order
        ratios = [r.speed_ratio for r in mine if r.speed_ratio is not None]
        out.append(
            ShieldSummary(
                shield=shield,
                max_sliding_pct=worst.sliding_pct,
                worst_robot=f"{worst.robot} (switch {worst.switch_every}, {worst.sensing})"
                if worst.sliding_steps
                else "-",
                tipovers=sum(r.tipovers for r in mine),
                tipovers_collision=sum(r.tipovers_collision for r in mine),
                collisions=sum(r.collisions for r in mine),
                min_speed_ratio=min(ratios) if ratios else None,
            )
        )
    return out


def _num(x: float | None, fmt: str) -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, fmt)


def _markdown(head: Sequence[str], body: Sequence[Sequence[str]], right: Sequence[bool]) -> list[str]:
    widths = [max(len(h), *(len(r[k]) for r in body)) if body else len(h) for k, h in enumerate(head)]

    def line(cells: Sequence[str]) -> str:
        parts = [c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right, strict=True)]
        return "| " + " | ".join(parts) + " |"

    rule = "|" + "|".join(("-" * (w + 1) + ":") if r else ("-" * (w + 2)) for w, r in zip(widths, right, strict=True))
    return [line(head), rule + "|", *(line(r) for r in body)]


def format_table(result: StressResult) -> str:
    """The rows, then the worst case per shield, as markdown tables."""
    head = ["robot", "n", "shield", "switch", "sensing", "eps", "slide %", "slide w/o coll %"]
    head += ["tip w/o coll", "tip w/ coll", "coll", "speed m/s", "speed / safe"]
    body = [
        [
            r.robot,
            str(r.wheels),
            shield_label(r.shield),
            str(r.switch_every),
            r.sensing,
            str(r.episodes),
            f"{r.sliding_pct:.1f}",
            f"{r.sliding_free_pct:.1f}",
            str(r.tipovers),
            str(r.tipovers_collision),
            str(r.collisions),
            f"{r.mean_speed:.3f}",
            _num(r.speed_ratio, ".2f"),
        ]
        for r in result.rows
    ]
    lines = _markdown(head, body, [False, True, False, True, False, *[True] * 8])
    s_head = ["shield", "max slide %", "worst rollout", "tip w/o coll", "tip w/ coll", "coll", "min speed / safe"]
    s_body = [
        [
            shield_label(s.shield),
            f"{s.max_sliding_pct:.1f}",
            s.worst_robot,
            str(s.tipovers),
            str(s.tipovers_collision),
            str(s.collisions),
            _num(s.min_speed_ratio, ".2f"),
        ]
        for s in result.summary
    ]
    lines += ["", "Worst case per shield:", ""]
    lines += _markdown(s_head, s_body, [False, True, False, True, True, True, True])
    return "\n".join(lines)
