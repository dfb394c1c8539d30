"""What ``kiwi benchmark`` runs: :class:`BenchmarkConfig` (``configs/benchmark/*.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kiwi_model.config import ConfigError, FieldError, build, load_yaml, require, resolve_config
from shields import shield_label, shield_name_problem

__all__ = ["BenchmarkConfig"]


@dataclass(frozen=True)
class BenchmarkConfig:
    """What the benchmark runs (``configs/benchmark/*.yaml``).

    Attributes:
        robots: robot presets or YAML paths.
        shields: shield names (see :func:`shields.make_shield`; ``nav2:PATH`` reads a Nav2 params file).
        agents: ``goto`` (the scripted planner; the path-following variant on
            obstacle layouts) and/or ``ppo:PATH`` (a trained policy zip; it runs
            with the robot and shield it was trained with, on the open arena only).
        directions: number of goal directions in the open arena.
        distances: open-arena move lengths [m].
        heading_deg: start heading in the open arena [deg].
        obstacle_layouts: number of seeded obstacle layouts.
        obstacle_seed: seed of the first layout (then +1, +2, ...).
        reference: compute the time-optimal reference (cached) for open scenarios.
        reference_method: ``collocation`` (free path and heading) or ``straight_line``.
        time_limit: episode time limit [s].
        trace_scenario: open-arena direction [deg] and distance [m] whose
            trajectories and λ/σ traces are plotted.
        trace_robot: robot whose traces are plotted.
        env_options: extra :class:`kiwi_env.envs.EnvConfig` options for every episode.
        faults: named fault sets (:class:`kiwi_env.envs.FaultConfig` fields), each a
            run of the suite; empty = no faults.
        margins: named reserve-shield margins (``k_mu``, ``k_n``, ``k_tau``), each
            a run of the ``reserve`` shield; empty = the exact boundary.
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
        require(self.directions >= 0, "directions", f"must be >= 0, got {self.directions}")
        require(all(d > 0 for d in self.distances), "distances", f"every distance must be > 0 m, got {self.distances}")
        require(self.obstacle_layouts >= 0, "obstacle_layouts", f"must be >= 0, got {self.obstacle_layouts}")
        require(
            self.reference_method in ("collocation", "straight_line"),
            "reference_method",
            f"got {self.reference_method!r}; choose collocation or straight_line",
        )
        require(self.time_limit > 0, "time_limit", f"must be > 0 s, got {self.time_limit}")

    @classmethod
    def load(cls, path: str | Path | None = None, **overrides: Any) -> BenchmarkConfig:
        """From a preset name / YAML path (default ``configs/benchmark/default.yaml``) plus overrides."""
        p = resolve_config("benchmark", path or "default")
        data = load_yaml(p)
        data.update({k: v for k, v in overrides.items() if v is not None})
        return build(cls, data, str(p))
