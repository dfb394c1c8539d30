"""What one ``kiwi perf`` run measures (its sizes) and what each measurement gives (a table row)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: What the table and the JSON say when the peer interpreter is missing.
PEER_MISSING = "peer not available (make peer-venv)"
#: The shields KiwiDrive-v0 is measured with, in table order.
SHIELDS: tuple[str, ...] = ("reserve", "constant-safe", "constant-datasheet", "none", "qp")
#: The peer env id (gym-pusht, run in its own interpreter).
PEER_ENV = "gym_pusht/PushT-v0"
#: The QP peer shield: an OSQP solve every step, slower than the reserve shield by design.
QP_PEER = "qp"


@dataclass(frozen=True)
class PerfConfig:
    """Sizes of one ``kiwi perf`` run.

    Attributes:
        robot: robot preset for the shields and the simulator.
        env_steps: env steps per repeat.
        repeats: repeats of each env measurement (the median is reported).
        batches: batch sizes of the batched shield measurements.
        shield_calls: single-robot shield calls per repeat.
        qp_calls: QPShield calls per repeat.
        sim_steps: Simulator control steps per repeat.
        share_steps: env steps of the time-breakdown run.
        timing_repeats: repeats of the micro-measurements.
        seed: seeds the envs, the action samples and the random states.
        cold_repeats: fresh interpreters per cold-start measurement (the median is reported).
        cold_compile: also measure a cold start that compiles the kernels (an empty numba cache).
        ppo_steps: env steps of the PPO-training measurement (one update at the default config's 2,048).
    """

    robot: str = "kiwi_tall"
    env_steps: int = 20_000
    repeats: int = 3
    batches: tuple[int, ...] = (100, 10_000, 100_000)
    shield_calls: int = 20_000
    qp_calls: int = 2_000
    sim_steps: int = 2_000
    share_steps: int = 5_000
    timing_repeats: int = 5
    seed: int = 0
    cold_repeats: int = 3
    cold_compile: bool = True
    ppo_steps: int = 2048

    @classmethod
    def quick(cls, **kw: Any) -> PerfConfig:
        """``--quick``: 2k env steps, one repeat, no 100k batch, no compiling cold start."""
        base = {
            "env_steps": 2_000,
            "repeats": 1,
            "batches": (100, 10_000),
            "shield_calls": 5_000,
            "qp_calls": 300,
            "sim_steps": 500,
            "share_steps": 1_000,
            "timing_repeats": 3,
            "cold_repeats": 1,
            "cold_compile": False,
        }
        return cls(**{**base, **kw})


@dataclass(frozen=True)
class Row:
    """One line of the table.

    Attributes:
        key: stable id (the JSON's key).
        section: group shown in the first column.
        what: the measurement.
        value: the figure, None where it could not be measured.
        unit: its unit.
        target: the issue's goal, as text ("" for none).
        met: whether the goal is met (None without a goal or a value).
        note: why a value is missing, or what it depends on.
    """

    key: str
    section: str
    what: str
    value: float | None
    unit: str
    target: str = ""
    met: bool | None = None
    note: str = ""
