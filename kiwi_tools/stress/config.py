"""What one ``kiwi stress`` run covers: :class:`StressConfig`, the presets, the default shields, the sensing modes."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from kiwi_model.config import require
from shields import shield_name_problem

__all__ = ["DEFAULT_SHIELDS", "ENVS", "PRESETS", "REFERENCE_SHIELD", "SENSING_FAULTS", "StressConfig"]

PRESETS: tuple[str, ...] = ("kiwi", "kiwi_tall", "omni4")
DEFAULT_SHIELDS: tuple[str, ...] = ("reserve", "constant-safe", "none")
#: The env faults of each sensing mode.
SENSING_FAULTS: dict[str, dict[str, Any]] = {
    "clean": {},
    "noisy": {"encoder_noise": 0.3, "command_delay": 1},
}
#: The envs a run can drive: the open walled arena, or the one with obstacles (a new layout every episode).
ENVS: tuple[str, ...] = ("KiwiDrive-v0", "KiwiDriveObstacles-v0")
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
        shields: shield names (:func:`shields.make_shield`).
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
        env: one of :data:`ENVS`.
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
    env: str = "KiwiDrive-v0"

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
            problem = shield_name_problem(s)
            require(problem is None, "shields", str(problem))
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
        require(self.env in ENVS, "env", f"unknown env {self.env!r}; choose one of: {', '.join(ENVS)}")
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
