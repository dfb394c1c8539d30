"""``kiwi stress``: every shield against random full-stick commands, on presets and on random robots.

One rollout drives ``KiwiDrive-v0`` (no time limit) for ``steps`` control
steps with random corner actions: each axis of the action is ±1, redrawn
every ``switch_every`` steps (1: bang-bang every step, the hardest case for
the acceleration limits; 15: held long enough to reach top speed). The action
stream is seeded by (seed, robot) only, so every shield and both sensing
modes see the same commands. A tipover, a collision or a success ends the
episode and the env is reset (only the first reset is seeded); the rollout
goes on until ``steps``.

Robots: presets (``kiwi``, ``kiwi_tall``, ``omni4``) and ``generated`` random
ones from :func:`kiwi_env.generate.random_robots`. Sensing: ``clean``, or
``noisy`` (the env faults ``encoder_noise`` 0.3 rad/s and ``command_delay`` 1
step; the shield keeps its nominal model).

Per (robot, shield, switch, sensing) the table gives the share of steps with
a sliding wheel (and of those that were not collision steps), tipovers
without and with a collision, collisions, the mean speed and its ratio to
``constant-safe`` on the same commands; a worst case per shield follows.
``DIR/results.json`` holds the config, every robot (generated ones as
mappings :meth:`RobotSpec.from_mapping` reads back) and the rows;
``DIR/stress.png`` plots sliding and speed per robot. Results are identical
for any ``--workers``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import multiprocessing as mp
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from tqdm import tqdm

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env.sim import SimConfig, drive_gain_scale
from kiwi_model.config import ConfigError, FieldError, build, require
from kiwi_model.generate import random_robots, spec_to_mapping
from kiwi_model.spec import RobotSpec, load_robot
from shields import SHIELD_NAMES, make_pipeline

__all__ = [
    "DEFAULT_SHIELDS",
    "PRESETS",
    "SENSING_FAULTS",
    "RolloutTask",
    "ShieldSummary",
    "StressConfig",
    "StressResult",
    "StressRow",
    "add_parser",
    "format_table",
    "plot_stress",
    "run_rollout",
    "run_stress",
    "summarize",
    "write_outputs",
]

PRESETS: tuple[str, ...] = ("kiwi", "kiwi_tall", "omni4")
DEFAULT_SHIELDS: tuple[str, ...] = ("reserve", "constant-safe", "none")
#: The env faults of each sensing mode.
SENSING_FAULTS: dict[str, dict[str, Any]] = {
    "clean": {},
    "noisy": {"encoder_noise": 0.3, "command_delay": 1},
}
#: The speed ratio's reference shield.
REFERENCE_SHIELD = "constant-safe"


def _as_tuple(value: Any) -> tuple[Any, ...]:
    return (value,) if isinstance(value, str | int) else tuple(value)


@dataclass(frozen=True)
class StressConfig:
    """What one ``kiwi stress`` run covers.

    Attributes:
        robots: robot presets (or YAML paths), run before the generated ones.
        generated: how many random robots (``random_robots(seed, generated)``).
        shields: shield names (:data:`shields.SHIELD_NAMES`).
        switch_every: periods of the random action, in control steps (each >= 1).
        sensing: sensing modes, keys of :data:`SENSING_FAULTS`.
        steps: control steps per rollout.
        seed: seeds the generated robots, the actions and the first resets (>= 0).
        workers: processes running rollouts (the results do not depend on it).
        shield_params: per shield name, the ``shield_params`` of ``gym.make``.
        tune_drives: give each robot wheel drives tuned to it, as
            ``kiwi validate`` does (:func:`kiwi_env.sim.drive_gain_scale`:
            the PI gains scaled with the robot's reflected inertia so its drive
            lag is no slower than the presets'; the presets keep the defaults).
            Off: every robot gets the default gains, tuned for kiwi_tall.
    """

    robots: tuple[str, ...] = PRESETS
    generated: int = 20
    shields: tuple[str, ...] = DEFAULT_SHIELDS
    switch_every: tuple[int, ...] = (1, 15)
    sensing: tuple[str, ...] = ("clean", "noisy")
    steps: int = 1500
    seed: int = 0
    workers: int = 1
    shield_params: dict[str, dict[str, Any]] = field(default_factory=dict)
    tune_drives: bool = True

    def __post_init__(self) -> None:
        for name in ("robots", "shields", "switch_every", "sensing"):
            object.__setattr__(self, name, _as_tuple(getattr(self, name)))
        require(isinstance(self.shield_params, Mapping), "shield_params", "expected a mapping of shield name to params")
        for s, params in self.shield_params.items():
            require(isinstance(params, Mapping), f"shield_params.{s}", f"expected a mapping, got {params!r}")
        require(self.generated >= 0, "generated", f"must be >= 0, got {self.generated}")
        require(bool(self.robots) or self.generated > 0, "robots", "no robots: give presets or generated >= 1")
        require(len(set(self.robots)) == len(self.robots), "robots", f"a robot is listed twice: {list(self.robots)}")
        require(bool(self.shields), "shields", "give at least one shield")
        for s in self.shields:
            require(s in SHIELD_NAMES, "shields", f"unknown shield {s!r}; choose one of: {', '.join(SHIELD_NAMES)}")
        require(len(set(self.shields)) == len(self.shields), "shields", f"a shield is listed twice: {self.shields}")
        require(bool(self.switch_every), "switch_every", "give at least one period")
        for k in self.switch_every:
            ok = isinstance(k, int) and not isinstance(k, bool) and k >= 1
            require(ok, "switch_every", f"each period must be an integer >= 1 step, got {k!r}")
        require(bool(self.sensing), "sensing", "give at least one sensing mode")
        for s in self.sensing:
            require(
                s in SENSING_FAULTS,
                "sensing",
                f"unknown sensing mode {s!r}; choose one of: {', '.join(SENSING_FAULTS)}",
            )
        require(self.steps >= 1, "steps", f"must be >= 1, got {self.steps}")
        require(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")
        require(self.workers >= 1, "workers", f"must be >= 1, got {self.workers}")
        for s in self.shield_params:
            require(
                s in self.shields,
                "shield_params",
                f"parameters for {s!r}, which is not run; shields: {', '.join(self.shields)}",
            )

    @classmethod
    def quick(cls, **kw: Any) -> StressConfig:
        """``--quick``: 2 generated robots, 300 steps per rollout."""
        return cls(**{"generated": 2, "steps": 300, **kw})


@dataclass(frozen=True)
class RolloutTask:
    """One rollout, everything a worker process needs.

    Attributes:
        index: position in the run (results are ordered by it).
        robot_index: position of the robot in the run; seeds the actions with ``seed``.
        robot: the spec.
        shield: shield name.
        switch_every: action period [steps].
        sensing: sensing mode.
        steps: control steps.
        seed: the run's seed.
        shield_params: ``gym.make``'s ``shield_params``.
        drive_gain: factor on the simulator's default speed_kp and speed_ki.
    """

    index: int
    robot_index: int
    robot: RobotSpec
    shield: str
    switch_every: int
    sensing: str
    steps: int
    seed: int
    shield_params: dict[str, Any] = field(default_factory=dict)
    drive_gain: float = 1.0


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
    def condition(self) -> tuple[str, int, str]:
        """(robot, switch_every, sensing): rows with the same condition saw the same commands."""
        return (self.robot, self.switch_every, self.sensing)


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
        """The ``results.json`` document."""
        generated = {r.name for r in self.robots[len(self.config.robots) :]}
        return {
            "schema": 1,
            "config": asdict(self.config),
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


# ------------------------------------------------------------------ rollouts
def _streams(seed: int, robot_index: int) -> tuple[np.random.Generator, int]:
    """The action generator and the first reset's seed: functions of (seed, robot) alone, never of the shield."""
    actions, reset = np.random.SeedSequence([seed, robot_index]).spawn(2)
    return np.random.default_rng(actions), int(reset.generate_state(1)[0])


def run_rollout(task: RolloutTask) -> StressRow:
    """Drive one robot through one shield with random corner actions and count what went wrong."""
    env = gym.make(
        "KiwiDrive-v0",
        robot=task.robot,
        shield=task.shield,
        shield_params=task.shield_params,
        faults=SENSING_FAULTS[task.sensing],
        speed_kp=SimConfig.speed_kp * task.drive_gain,
        speed_ki=SimConfig.speed_ki * task.drive_gain,
        time_limit=1e9,  # no truncation by time: the rollout length is `steps`
        max_episode_steps=task.steps + 1,  # TimeLimit never fires either (None keeps the registered 1000)
    )
    rng, reset_seed = _streams(task.seed, task.robot_index)
    env.reset(seed=reset_seed)
    counts = dict.fromkeys(("sliding", "sliding_free", "tip", "tip_coll", "coll", "ends"), 0)
    speed, ended = 0.0, False
    action: np.ndarray = np.zeros(3)
    for k in range(task.steps):
        if k % task.switch_every == 0:
            action = rng.integers(0, 2, size=3) * 2.0 - 1.0
        _, _, terminated, truncated, info = env.step(action)
        sliding, collided, tipped = bool(info["slipping"].any()), info["collided"], info["tipped"]
        counts["sliding"] += sliding
        counts["sliding_free"] += sliding and not collided
        counts["tip"] += tipped and not collided
        counts["tip_coll"] += tipped and collided
        counts["coll"] += collided
        speed += info["speed"]
        ended = terminated or truncated
        if ended:
            counts["ends"] += 1
            env.reset()
    env.close()
    return StressRow(
        robot=task.robot.name,
        wheels=task.robot.n_wheels,
        shield=task.shield,
        switch_every=task.switch_every,
        sensing=task.sensing,
        steps=task.steps,
        episodes=counts["ends"] + (0 if ended else 1),
        sliding_steps=counts["sliding"],
        sliding_free_steps=counts["sliding_free"],
        tipovers=counts["tip"],
        tipovers_collision=counts["tip_coll"],
        collisions=counts["coll"],
        mean_speed=speed / task.steps,
    )


def _robots(config: StressConfig) -> list[RobotSpec]:
    return [load_robot(r) for r in config.robots] + random_robots(config.seed, config.generated)


def _tasks(config: StressConfig, robots: Sequence[RobotSpec]) -> list[RolloutTask]:
    tasks: list[RolloutTask] = []
    for i, robot in enumerate(robots):
        gain = drive_gain_scale(robot) if config.tune_drives else 1.0
        for switch in config.switch_every:
            for sensing in config.sensing:
                for shield in config.shields:
                    params = config.shield_params.get(shield, {})
                    tasks.append(
                        RolloutTask(
                            len(tasks), i, robot, shield, switch, sensing, config.steps, config.seed, params, gain
                        )
                    )
    return tasks


def _check_shields(config: StressConfig, robot: RobotSpec) -> None:
    """Build each shield once here, so a bad parameter fails before any process starts."""
    for name in config.shields:
        try:
            make_pipeline(name, robot, **config.shield_params.get(name, {}))
        except TypeError as exc:  # a factory's unexpected keyword argument
            raise ConfigError("kiwi stress", f"shield_params.{name}", str(exc)) from None


def run_stress(config: StressConfig, progress: bool = True) -> StressResult:
    """Run every rollout of ``config`` (in a process pool when ``config.workers`` > 1).

    Raises:
        ConfigError: an unknown robot preset or a bad shield parameter.
    """
    robots = _robots(config)
    names = [r.name for r in robots]
    if len(set(names)) != len(names):
        raise ConfigError("kiwi stress", "robots", f"two robots share a name: {names}")
    _check_shields(config, robots[0])
    tasks = _tasks(config, robots)
    bar = tqdm(total=len(tasks), desc="stress", unit="rollout", disable=not progress)
    rows: list[StressRow] = []
    try:
        if config.workers <= 1:
            for t in tasks:
                rows.append(run_rollout(t))
                bar.update()
        else:
            ctx = mp.get_context("spawn" if mp.get_start_method(allow_none=True) == "spawn" else "fork")
            with ctx.Pool(config.workers) as pool:
                for row in pool.imap(run_rollout, tasks):  # imap keeps task order, whatever finishes first
                    rows.append(row)
                    bar.update()
    finally:
        bar.close()  # also on an error, so the CLI's one-line message starts a line of its own
    rows = _with_speed_ratios(rows)
    return StressResult(config, tuple(robots), tuple(rows), tuple(summarize(rows, config.shields)))


def _with_speed_ratios(rows: Sequence[StressRow]) -> list[StressRow]:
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


# ------------------------------------------------------------------ output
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
            r.shield,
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
            s.shield,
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


def _colour(shield: str) -> str:
    from kiwi_tools.benchmark.plots import shield_colour  # matplotlib only when drawing

    return shield_colour(shield)


_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
_LEGEND_TITLES = ("shield", "action switched every", "sensing")


def plot_stress(result: StressResult, path: Path, per_row: int = 12) -> Path:
    """Sliding share (symlog) and mean speed per robot: a colour per shield, a marker per switch, hollow when noisy.

    More than ``per_row`` robots wrap onto further pairs of panels, on the same scales.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    cfg = result.config
    chunks = [result.robots[k : k + per_row] for k in range(0, len(result.robots), per_row)]
    slots = len(cfg.shields) * len(cfg.switch_every) * len(cfg.sensing)
    width = min(len(result.robots), per_row) * max(0.45, 0.075 * slots) + 4.0
    fig = plt.figure(figsize=(max(8.0, width), 6.5 * len(chunks)), layout="constrained")
    subfigs = fig.subfigures(len(chunks), 1, squeeze=False)[:, 0]
    top_speed = max((r.mean_speed for r in result.rows), default=0.0)
    for c, robots in enumerate(chunks):
        ax_s, ax_v = subfigs[c].subplots(2, 1, sharex=True)
        _plot_chunk(ax_s, ax_v, result, robots)
        ax_v.set_ylim(0, max(0.1, 1.08 * top_speed))
        ax_v.set_xlim(-0.5, (per_row if len(chunks) > 1 else len(robots)) - 0.5)  # one x scale for every row
        if c == 0:
            ax_s.set_title(f"kiwi stress: random corner actions, {cfg.steps} steps per rollout, seed {cfg.seed}")
    legend = fig.legend(handles=_legend_handles(cfg, Line2D), loc="outside right upper", frameon=False)
    for text in legend.get_texts():
        if text.get_text() in _LEGEND_TITLES:
            text.set_fontweight("bold")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _plot_chunk(ax_s: Any, ax_v: Any, result: StressResult, robots: Sequence[RobotSpec]) -> None:
    """One pair of panels (sliding above, speed below) for ``robots``."""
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
        ax_v.plot([x], [row.mean_speed], **style)
    ax_s.set_yscale("symlog", linthresh=0.1, linscale=0.5)
    ax_s.set_yticks([0, 0.1, 1, 10, 100], ["0", "0.1", "1", "10", "100"])
    ax_s.set_ylim(-0.02, 150)
    ax_s.set_ylabel("steps with a sliding wheel [%]\n(symlog)")
    ax_v.set_ylabel("mean speed [m/s]")
    for ax in (ax_s, ax_v):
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
    handles += [line([], [], color=_colour(s), marker="o", linestyle="none", label=s) for s in cfg.shields]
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


def write_outputs(out: Path, result: StressResult) -> list[Path]:
    """``results.json`` and ``stress.png`` in ``out``; returns their paths."""
    from agents.jsonio import write_json

    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "results.json", result.to_json())
    return [out / "results.json", plot_stress(result, out / "stress.png")]


# ------------------------------------------------------------------ CLI
#: StressConfig fields by the flag that sets them, for error messages.
_FLAGS = {
    "robots": "--robots",
    "generated": "--generated",
    "shields": "--shields",
    "switch_every": "--switch",
    "sensing": "--sensing",
    "steps": "--steps",
    "seed": "--seed",
    "workers": "--workers",
    "shield_params": "--shield-param",
    "tune_drives": "--default-drives",
}


def add_parser(sub: Any) -> None:
    """Register ``kiwi stress``."""
    p = sub.add_parser(
        "stress",
        help="every shield against random full-stick commands, on presets and random robots",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--robots",
        action="append",
        help=f"robot presets or YAML paths, comma list or repeated (default {','.join(PRESETS)}; '' for none)",
    )
    p.add_argument("--generated", type=int, default=None, help="random robots (default 20; 2 with --quick)")
    p.add_argument(
        "--shields",
        action="append",
        help=f"comma list or repeated (default {','.join(DEFAULT_SHIELDS)}; any of: {', '.join(SHIELD_NAMES)})",
    )
    p.add_argument("--switch", action="append", help="action periods in steps, comma list (default 1,15)")
    p.add_argument("--sensing", action="append", help=f"comma list of: {', '.join(SENSING_FAULTS)} (default both)")
    p.add_argument("--steps", type=int, default=None, help="control steps per rollout (default 1500; 300 with --quick)")
    p.add_argument("--seed", type=int, default=0, help="seeds robots, actions and resets (default 0)")
    p.add_argument("--workers", type=int, default=1, help="processes running rollouts (default 1)")
    p.add_argument(
        "--shield-param",
        action="append",
        default=[],
        metavar="SHIELD.KEY=VALUE",
        help="a shield parameter, e.g. reserve.k_mu=0.8 (repeatable; VALUE is YAML)",
    )
    p.add_argument(
        "--default-drives",
        action="store_true",
        help="every robot with the simulator's default drive gains (default: tuned to each robot, as kiwi validate)",
    )
    p.add_argument("--out", default="out/stress", help="output folder (default out/stress)")
    p.add_argument("--quick", action="store_true", help="a small run: 2 generated robots, 300 steps")
    p.set_defaults(func=_main)


def _split(values: Sequence[str] | None) -> list[str] | None:
    if values is None:
        return None
    return [v.strip() for text in values for v in text.split(",") if v.strip()]


def _periods(values: Sequence[str] | None) -> list[int] | None:
    items = _split(values)
    if items is None:
        return None
    try:
        return [int(v) for v in items]
    except ValueError:
        raise ConfigError("kiwi stress", "--switch", f"expected integers like 1,15, got {','.join(items)!r}") from None


def _shield_params(items: Sequence[str]) -> dict[str, dict[str, Any]]:
    params: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        shield, dot, name = key.strip().partition(".")
        if not (sep and dot and shield and name):
            raise ConfigError("kiwi stress", "--shield-param", f"expected SHIELD.KEY=VALUE, got {item!r}")
        try:
            params.setdefault(shield, {})[name] = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ConfigError("kiwi stress", "--shield-param", f"{item!r}: VALUE does not parse as YAML") from None
    return params


def config_from_args(args: argparse.Namespace) -> StressConfig:
    """The :class:`StressConfig` the flags describe.

    Raises:
        ConfigError: naming the flag.
    """
    data: dict[str, Any] = {
        "robots": _split(args.robots),
        "shields": _split(args.shields),
        "switch_every": _periods(args.switch),
        "sensing": _split(args.sensing),
        "generated": args.generated if args.generated is not None else (2 if args.quick else None),
        "steps": args.steps if args.steps is not None else (300 if args.quick else None),
        "seed": args.seed,
        "workers": args.workers,
        "shield_params": _shield_params(args.shield_param),
        "tune_drives": not args.default_drives,
    }
    data = {k: v for k, v in data.items() if v is not None}
    try:
        return build(StressConfig, data, "kiwi stress")
    except (ConfigError, FieldError) as exc:
        head = exc.field.split("[")[0].split(".")[0]
        raise ConfigError("kiwi stress", _FLAGS.get(head, exc.field), exc.problem) from None


def _main(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    t0 = time.perf_counter()
    result = run_stress(cfg)
    paths = write_outputs(Path(args.out), result)
    print(format_table(result))
    print(f"\n{len(result.rows)} rollouts in {time.perf_counter() - t0:.1f} s; wrote {', '.join(map(str, paths))}")
    return 0
