"""The other truths: steady-state tracking, substep convergence, and the raw robot slipping.

Each drives the simulator through a shield: the reserve shield to feasible
twists (:func:`check_tracking`), a 3 s manoeuvre at sim_dt and sim_dt / 2
(:func:`check_substep`), and NoShield on a full-speed step (:func:`check_noshield`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from kiwi_env.sim import SimConfig, Simulator, StepReport
from kiwi_model.spec import RobotSpec
from kiwi_tools.validate.boundary import norm_weights
from shields.reserve import Margins, ReserveShield, acceleration_reserve_detail, velocity_reserve

MANOEUVRE_MARGINS = Margins(0.9, 0.9, 0.9)


def _holdable(spec: RobotSpec, q: Sequence[float]) -> np.ndarray:
    """``q`` scaled into the feasible set: 0.9 of the speed limit at most, and a twist the shield can hold.

    The reserve shield (with its margins) never enters a twist that violates a
    limit with no acceleration at all (a motor on its torque–speed line that
    cannot supply the centripetal force, say), so such a target is shrunk by
    0.8 until it can be held.
    """
    from shields.reserve import shield_margins

    target = np.array(q, dtype=float)
    target = target * min(1.0, 0.9 * float(velocity_reserve(spec, target)))
    margins = shield_margins(spec)
    for _ in range(20):
        if not bool(acceleration_reserve_detail(spec, target, np.zeros(3), margins)[3]):
            break
        target = 0.8 * target
    return target


def check_tracking(
    spec: RobotSpec,
    config: SimConfig | None = None,
    twists: Sequence[Sequence[float]] | None = None,
    duration: float = 2.0,
    max_duration: float = 10.0,
) -> list[tuple[np.ndarray, float]]:
    """Drive to feasible twists through the reserve shield and hold them; (twist, relative error) each.

    Each run lasts ``duration`` and longer while the shield still limited the
    command within the last second (a robot with little acceleration takes
    longer to get there), up to ``max_duration``. The error is measured in the
    weighted norm at the end (steady state), realistic sim by default.
    """
    config = config or SimConfig()
    sim = Simulator(spec, config)
    shield = ReserveShield(spec)
    wt = norm_weights(spec)
    T = config.control_dt
    if twists is None:
        twists = [(1.0, 0.0, 0.0), (0.0, -0.8, 0.0), (0.5, 0.5, 1.0), (0.0, 0.0, 3.0), (-0.6, 0.3, -1.5)]
    out = []
    for q in twists:
        target = _holdable(spec, q)
        rep = sim.reset()
        quiet = 0
        for step in range(round(max_duration / T)):
            res = shield.filter(rep.twist, rep.wheel_speeds, target, T)
            rep = sim.step(res.wheel_setpoints)
            quiet = 0 if bool(res.report.intervened) else quiet + 1
            if step + 1 >= round(duration / T) and quiet * T >= 1.0:
                break
        err = float(np.linalg.norm((rep.twist - target) * wt) / np.linalg.norm(target * wt))
        out.append((target, err))
    return out


def manoeuvre_margins(spec: RobotSpec) -> Margins:
    """The manoeuvre's shield margins: 10% inside the load and torque limits, and 10% inside *kinetic* friction.

    Right at the boundary the wheels slide on and off, and where a slide starts
    is not a smooth function of dt. The grip margin is taken from μ_k: where
    μ_k < 0.9 μ_s a plan at 0.9 μ_s N lies beyond kinetic friction, so a slide
    that a drive transient starts never stops, at one sim_dt and not at the
    other, and the final poses part by far more than the 1 cm tolerance (the
    case measured is in docs/simulator.md, "Other checks").
    """
    ratio = spec.ground.mu_kinetic / spec.ground.mu_static
    return dataclasses.replace(MANOEUVRE_MARGINS, k_mu=MANOEUVRE_MARGINS.k_mu * ratio)


def manoeuvre(
    spec: RobotSpec, config: SimConfig, duration: float = 3.0, margins: Margins | None = None
) -> tuple[StepReport, list[StepReport]]:
    """A 3 s shielded manoeuvre (forward, sideways arc, reverse turn); returns (final, all reports).

    The shield keeps :func:`manoeuvre_margins` unless ``margins`` says otherwise.
    """
    sim = Simulator(spec, config)
    shield = ReserveShield(spec, margins or manoeuvre_margins(spec))
    rep = sim.reset()
    reports = []
    T = config.control_dt
    for k in range(round(duration / T)):
        t = k * T
        if t < 1.0:
            cmd = (1.2, 0.0, 0.0)
        elif t < 2.0:
            cmd = (0.3, 0.6, 1.5)
        else:
            cmd = (-0.4, -0.5, -2.0)
        res = shield.filter(rep.twist, rep.wheel_speeds, np.array(cmd), T)
        rep = sim.step(res.wheel_setpoints)
        reports.append(rep)
    return rep, reports


def check_substep(spec: RobotSpec, config: SimConfig | None = None) -> float:
    """Distance [m] between the final poses of :func:`manoeuvre` at sim_dt and sim_dt / 2."""
    config = config or SimConfig()
    a, _ = manoeuvre(spec, config)
    half = dataclasses.replace(config, sim_dt=config.sim_dt / 2)
    b, _ = manoeuvre(spec, half)
    return float(np.hypot(*(a.pose[:2] - b.pose[:2])))


def check_noshield(spec: RobotSpec, config: SimConfig | None = None, duration: float = 1.0) -> tuple[bool, float]:
    """Full-speed forward step through NoShield: (some wheel slid, odometry drift [m] at the end)."""
    from shields.constant import NoShield

    config = config or SimConfig()
    sim = Simulator(spec, config)
    shield = NoShield(spec)
    x = np.array([1.0, 0.0, 0.0])
    cmd = x * float(velocity_reserve(spec, x))
    rep = sim.reset()
    slid = False
    for _ in range(round(duration / config.control_dt)):
        res = shield.filter(rep.twist, rep.wheel_speeds, cmd, config.control_dt)
        rep = sim.step(res.wheel_setpoints)
        slid |= bool(rep.sliding.any())
    return slid, float(np.hypot(*(rep.odom_pose[:2] - rep.pose[:2])))
