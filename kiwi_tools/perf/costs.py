"""µs per call of the shields (one robot and batches), of the QP shield, and of the simulator."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import load_robot
from kiwi_model.spec import RobotSpec
from shields import ReserveShield, acceleration_reserve, make_shield, velocity_reserve

from .config import PerfConfig, Row
from .envs import env_states
from .timing import at_least, at_most, filter_us, single_us, time_calls

#: ReserveShield.filter, one robot on env states [µs]; a batch of 10,000 [ms].
FILTER_GOAL_US, BATCH_GOAL_MS = 5.0, 5.0
#: The shields measured per call beside the reserve shield (each should cost no more).
CHEAPER_SHIELDS = ("none", "constant-safe", "constant-datasheet")


# ---------------------------------------------------------------- shields
def random_states(spec: RobotSpec, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Twists inside the velocity polytope and random commands (a mix of feasible and not)."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(count, 3)) * 0.5
    q *= np.minimum(1.0, np.asarray(velocity_reserve(spec, q)))[:, None] * rng.uniform(0.1, 0.9, (count, 1))
    qc = rng.normal(size=(count, 3)) * rng.choice([0.1, 0.5, 1.5], (count, 1))
    return q, qc


def _step(shield: Any, dt: float) -> Callable[[np.ndarray, np.ndarray, np.ndarray], object]:
    """shield.filter(twist, wheel speeds, command, dt) as a function of the first three."""
    return lambda q, w, qc: shield.filter(q, w, qc, dt)


def _env_state_count(cfg: PerfConfig) -> int:
    return max(16, min(512, cfg.shield_calls))


def shield_rows(cfg: PerfConfig, dt: float = 0.02) -> list[Row]:
    """acceleration_reserve and every shield's filter: 1 robot (env states), then per robot in batches."""
    spec = load_robot(cfg.robot)
    shield = ReserveShield(spec)
    reps = cfg.timing_repeats
    q, qc = random_states(spec, 256, cfg.seed)
    eq, ew, eqc = env_states(cfg, _env_state_count(cfg))
    rows = []
    us = single_us(
        lambda a, b: acceleration_reserve(spec, a, (b - a) / dt, shield.margins), q, qc, cfg.shield_calls, reps
    )
    rows.append(Row("shield.acceleration_reserve.1", "shield", "acceleration_reserve, 1 robot", us, "µs/call"))
    reserve_us = filter_us(_step(shield, dt), eq, ew, eqc, cfg.shield_calls, reps)
    rows.append(
        Row(
            "shield.reserve.1",
            "shield",
            "ReserveShield.filter, 1 robot",
            reserve_us,
            "µs/call",
            f"≤ {FILTER_GOAL_US:g}",
            at_most(reserve_us, FILTER_GOAL_US),
            "states and commands from KiwiDrive-v0 (random actions)",
        )
    )
    us = single_us(lambda a, b: shield.filter(a, None, b, dt), q, qc, cfg.shield_calls, reps)
    rows.append(Row("shield.reserve.1.random", "shield", "ReserveShield.filter, 1 robot, random states", us, "µs/call"))
    for name in CHEAPER_SHIELDS:
        us = filter_us(_step(make_shield(name, spec), dt), eq, ew, eqc, cfg.shield_calls, reps)
        rows.append(
            Row(
                f"shield.{name}.1",
                "shield",
                f"shield {name}, filter, 1 robot",
                us,
                "µs/call",
                "≤ reserve",
                at_most(us, reserve_us * 1.05),
                "the env states; met within 5 % of the reserve shield's",
            )
        )
    for n in cfg.batches:
        rows += _batch_rows(spec, shield, n, cfg.seed, reps, dt)
    return rows


def _batch_rows(spec: RobotSpec, shield: ReserveShield, n: int, seed: int, reps: int, dt: float) -> list[Row]:
    qb, qcb = random_states(spec, n, seed + n)
    xib = (qcb - qb) / dt
    number = max(1, 20_000 // n)
    s = time_calls(partial(acceleration_reserve, spec, qb, xib, shield.margins), number, reps)
    rows = [
        Row(f"shield.acceleration_reserve.{n}", "shield", f"acceleration_reserve, batch {n:,}", s / n * 1e6, "µs/robot")
    ]
    s = time_calls(partial(shield.filter, qb, None, qcb, dt), number, reps)
    target, met = (f"≤ {BATCH_GOAL_MS:g} ms/batch", at_most(s * 1e3, BATCH_GOAL_MS)) if n == 10_000 else ("", None)
    rows.append(
        Row(
            f"shield.reserve.{n}",
            "shield",
            f"ReserveShield.filter, batch {n:,}",
            s / n * 1e6,
            "µs/robot",
            target,
            met,
            f"{s * 1e3:.2f} ms per batch",
        )
    )
    return rows


def qp_rows(cfg: PerfConfig, reserve_us: float | None, dt: float = 0.02) -> list[Row]:
    """QPShield µs per call (1 robot) and its ratio to ReserveShield's."""
    from shields.qp import QPShield

    spec = load_robot(cfg.robot)
    qp = QPShield(spec)
    q, w, qc = env_states(cfg, _env_state_count(cfg))  # the states ReserveShield's row is measured on
    us = filter_us(_step(qp, dt), q, w, qc, cfg.qp_calls, max(1, cfg.timing_repeats // 2))
    st = qp.stats
    total = max(1, sum(st.values()))
    note = (
        f"the env states; {st['solves'] / total:.0%} OSQP solves, {st['passed'] / total:.0%} passed through, "
        f"{st['fallbacks']} fallbacks"
    )
    ratio = us / reserve_us if reserve_us else None
    return [
        Row("qp.1", "qp", "QPShield.filter (OSQP), 1 robot", us, "µs/call", note=note),
        Row(
            "ratio.qp_vs_reserve",
            "ratio",
            "QPShield / ReserveShield, per call",
            ratio,
            "×",
            "≥ 50",
            at_least(ratio, 50.0),
        ),
    ]


# ---------------------------------------------------------------- simulator and the step's parts
def sim_rows(cfg: PerfConfig) -> list[Row]:
    """Simulator.step with constant setpoints: µs per control step and per substep."""
    spec = load_robot(cfg.robot)
    sim = Simulator(spec, SimConfig())
    # A steady circle of 0.3 m radius: every term of the substep is exercised and the robot stays clear of the walls.
    setpoints = np.asarray(spec.jacobian @ np.array([0.3, 0.0, 1.0]) / spec.wheel_radius)
    sim.reset()
    for _ in range(50):
        sim.step(setpoints)
    s = time_calls(lambda: sim.step(setpoints), cfg.sim_steps, cfg.timing_repeats)
    sub = sim.config.substeps
    return [
        Row("sim.control_step", "sim", "Simulator.step, per control step", s * 1e6, "µs", note=f"{sub} substeps"),
        Row("sim.substep", "sim", "Simulator.step, per substep", s * 1e6 / sub, "µs"),
    ]
