"""What ``kiwi benchmark`` runs: :class:`BenchmarkConfig` (``configs/benchmark/*.yaml``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kiwi_model.config import ConfigError, FieldError, build, load_yaml, require, resolve_config
from shields import shield_label, shield_name_problem

__all__ = ["BENCHMARK_SETS", "BenchmarkConfig"]

#: Options of ``gym.make`` the benchmark sets itself, and where a config gives them instead.
BENCHMARK_SETS: dict[str, str] = {
    "robot": "list robots under robots",
    "shield": "list shields under shields",
    "shield_params": "give them per shield under the top-level shield_params (reserve margins under margins)",
    "time_limit": "give the top-level time_limit",
    "config": "give the options themselves under env_options",
    "render_mode": "the benchmark does not render",
}
MAX_DIRECTIONS = 3600  # one every 0.1 degrees
MAX_LAYOUTS = 100_000


@dataclass(frozen=True)
class BenchmarkConfig:
    """What the benchmark runs (``configs/benchmark/*.yaml``).

    Attributes:
        robots: robot presets or YAML paths; their file stems label the results,
            so no two may share one (``a/kiwi.yaml`` and ``b/kiwi.yaml``, or a
            file named like a preset).
        shields: shield names (see :func:`shields.make_shield`; ``nav2:PATH`` reads a Nav2 params file).
        agents: ``goto`` (the scripted planner; the path-following variant on
            obstacle layouts) and/or ``ppo:PATH`` (a trained policy zip; it runs
            with the robot and shield it was trained with, on the open arena only).
        directions: number of goal directions in the open arena (0: no open suite).
        distances: open-arena move lengths [m]; each must fit the arena, start
            and goal inside the walls by the chassis radius, in every direction.
        heading_deg: start heading in the open arena [deg].
        obstacle_layouts: number of seeded obstacle layouts.
        obstacle_seed: seed of the first layout (then +1, +2, ...).
        reference: compute the time-optimal reference (cached) for open scenarios.
        reference_method: ``collocation`` (free path and heading) or ``straight_line``.
        time_limit: episode time limit [s].
        trace_scenario: open-arena direction [deg] and distance [m] whose
            trajectories and λ/σ traces are plotted.
        trace_robot: robot whose traces are plotted.
        env_options: extra :class:`kiwi_env.envs.EnvConfig` options for every episode
            (checked when the config loads; not those the benchmark sets itself,
            :data:`BENCHMARK_SETS`).
        faults: named fault sets (:class:`kiwi_env.envs.FaultConfig` fields), each a
            run of the suite; empty = no faults.
        margins: named reserve-shield margins (``k_mu``, ``k_n``, ``k_tau``), each
            a run of the ``reserve`` shield; empty = the exact boundary.
        shield_params: parameters per shield name of ``shields`` (what
            ``gym.make(..., shield_params=...)`` takes), e.g.
            ``{reserve+stop-const: {stop_decel: 0.35}}``; checked against the first robot
            when the config loads.
    """

    robots: tuple[str, ...] = ("kiwi", "kiwi_tall")
    shields: tuple[str, ...] = ("reserve", "constant-safe", "constant-datasheet", "none")
    agents: tuple[str, ...] = ("goto",)
    directions: int = 24
    distances: tuple[float, ...] = (1.0, 3.0)
    heading_deg: float = 0.0
    obstacle_layouts: int = 10
    obstacle_seed: int = 1000
    reference: bool = True
    reference_method: str = "collocation"
    time_limit: float = 20.0
    trace_scenario: tuple[float, float] = (180.0, 3.0)
    trace_robot: str = "kiwi_tall"
    env_options: dict[str, Any] = field(default_factory=dict)
    faults: dict[str, Any] = field(default_factory=dict)
    margins: dict[str, Any] = field(default_factory=dict)
    shield_params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from kiwi_env.envs import FaultConfig
        from shields import Margins

        for name, f in self.faults.items():
            if not isinstance(f, dict):
                raise FieldError(f"faults.{name}", f"expected a mapping of FaultConfig fields, got {f!r}")
            try:
                build(FaultConfig, f, "", prefix=f"faults.{name}.")
            except ConfigError as exc:
                raise FieldError(exc.field, exc.problem) from None
        for name, m in self.margins.items():
            if not isinstance(m, dict):
                raise FieldError(f"margins.{name}", f"expected a mapping of k_mu/k_n/k_tau, got {m!r}")
            try:
                build(Margins, m, "", prefix=f"margins.{name}.")
            except ConfigError as exc:
                raise FieldError(exc.field, exc.problem) from None
        require(len(self.robots) > 0, "robots", "need at least one robot")
        for s in self.shields:
            problem = shield_name_problem(s)
            require(problem is None, "shields", str(problem))
        labels = [shield_label(s) for s in self.shields]
        require(len(set(labels)) == len(labels), "shields", f"two shields share a results label: {labels}")
        for a in self.agents:
            require(a == "goto" or a.startswith("ppo:"), "agents", f"unknown agent {a!r}; use goto or ppo:PATH")
        require(
            0 <= self.directions <= MAX_DIRECTIONS, "directions", f"must be 0..{MAX_DIRECTIONS}, got {self.directions}"
        )
        require(all(d > 0 for d in self.distances), "distances", f"every distance must be > 0 m, got {self.distances}")
        require(
            0 <= self.obstacle_layouts <= MAX_LAYOUTS,
            "obstacle_layouts",
            f"must be 0..{MAX_LAYOUTS}, got {self.obstacle_layouts}",
        )
        require(
            self.reference_method in ("collocation", "straight_line"),
            "reference_method",
            f"got {self.reference_method!r}; choose collocation or straight_line",
        )
        require(self.time_limit > 0, "time_limit", f"must be > 0 s, got {self.time_limit}")
        require(self.obstacle_seed >= 0, "obstacle_seed", f"must be >= 0 (a reset seed), got {self.obstacle_seed}")
        self._check_something_runs()
        self._check_shield_params()
        _check_env_options(self.env_options, bool(self.faults))
        _check_open_moves(self)

    def _check_shield_params(self) -> None:
        """Each entry names a listed shield and holds parameters that shield takes (tried on the first robot)."""
        from kiwi_model import load_robot
        from shields import make_pipeline

        if not self.shield_params:
            return
        try:
            spec = load_robot(self.robots[0])
        except (ConfigError, OSError):
            spec = None  # the robot's own error is reported where the episodes load it
        for shield, params in self.shield_params.items():
            where = f"shield_params.{shield}"
            require(shield in self.shields, "shield_params", f"{shield!r} is not among shields {list(self.shields)}")
            require(isinstance(params, dict), where, f"expected a mapping of parameters, got {params!r}")
            if shield == "reserve" and self.margins:
                require("margins" not in params, where, "give reserve margins under margins, not here as well")
            if spec is not None:
                try:
                    make_pipeline(shield, spec, **params)
                except ConfigError as exc:
                    raise FieldError(where, exc.problem) from None
                except (TypeError, ValueError) as exc:
                    raise FieldError(where, str(exc)) from None

    def _check_something_runs(self) -> None:
        """Every list names each entry once, and the suite has at least one episode per robot."""
        from kiwi_tools.benchmark.results import agent_label

        require(len(self.shields) > 0, "shields", "need at least one shield")
        require(len(self.agents) > 0, "agents", "need at least one agent (goto or ppo:PATH)")
        _require_unique("robots", self.robots, [Path(r).stem for r in self.robots], "file stem")
        _require_unique("agents", self.agents, [agent_label(a) for a in self.agents], "label")
        _require_unique("distances", self.distances, [f"{d:g}" for d in self.distances], "name")
        require(
            self.directions == 0 or len(self.distances) > 0,
            "distances",
            "need at least one distance for the open suite (or directions: 0 to turn it off)",
        )
        require(
            self.directions > 0 or self.obstacle_layouts > 0,
            "directions",
            "directions and obstacle_layouts are both 0: nothing to run",
        )

    @classmethod
    def load(cls, path: str | Path | None = None, **overrides: Any) -> BenchmarkConfig:
        """From a preset name / YAML path (default ``configs/benchmark/default.yaml``) plus overrides."""
        p = resolve_config("benchmark", path or "default")
        data = load_yaml(p)
        data.update({k: v for k, v in overrides.items() if v is not None})
        return build(cls, data, str(p))


def _require_unique(field: str, values: Sequence[Any], labels: Sequence[str], what: str) -> None:
    """Two entries with one label would merge into one summary row (or run twice): refuse them."""
    seen: dict[str, Any] = {}
    for value, label in zip(values, labels, strict=True):
        if label in seen:
            if seen[label] == value:
                raise FieldError(field, f"{value!r} is listed twice; keep one")
            raise FieldError(
                field, f"{seen[label]!r} and {value!r} share the {what} {label!r} that labels their results; rename one"
            )
        seen[label] = value


def _check_env_options(options: dict[str, Any], fault_sets: bool) -> None:
    """``env_options`` as ``gym.make`` would check them, minus what the benchmark sets itself."""
    from kiwi_env.env_config import EnvConfig

    for key, where in BENCHMARK_SETS.items():
        require(key not in options, f"env_options.{key}", f"the benchmark sets it: {where}")
    # The fault sets replace env_options' faults in every run: one of the two would be ignored.
    require(
        not (fault_sets and "faults" in options),
        "env_options.faults",
        "the top-level faults replace it in every run; add it there as one more fault set",
    )
    try:
        EnvConfig.load(None, **options)
    except ConfigError as exc:
        raise FieldError(f"env_options.{exc.field}", exc.problem) from None


def _check_open_moves(cfg: BenchmarkConfig) -> None:
    """Each open move (start and goal ``distance / 2`` either side of the centre) must fit every robot's arena."""
    if cfg.directions == 0:
        return
    from kiwi_env.env_config import EnvConfig, chassis_radius
    from kiwi_model.spec import load_robot

    sim = EnvConfig.load(None, **cfg.env_options).sim
    angles = [math.radians(360.0 * k / cfg.directions) + math.radians(cfg.heading_deg) for k in range(cfg.directions)]
    longest = max(cfg.distances)
    for robot in cfg.robots:
        r = chassis_radius(load_robot(robot), sim)
        # The env refuses a start or goal with |x| > w/2 - r or |y| > h/2 - r.
        top = min(_longest_move(a, sim.arena_size[0] / 2 - r, sim.arena_size[1] / 2 - r) for a in angles)
        require(
            longest <= top - 1e-9,
            "distances",
            f"a {longest:g} m move does not fit arena_size {sim.arena_size} m for robot {Path(robot).stem!r} in "
            f"every direction; the largest that does is {math.floor(top * 1000) / 1000:g} m",
        )


def _longest_move(angle: float, reach_x: float, reach_y: float) -> float:
    """The longest move through the centre along ``angle`` whose ends keep |x| <= reach_x and |y| <= reach_y [m]."""
    ux, uy = abs(math.cos(angle)), abs(math.sin(angle))
    return 2 * min(reach_x / ux if ux > 1e-12 else math.inf, reach_y / uy if uy > 1e-12 else math.inf)
