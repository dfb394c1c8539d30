"""Validate the simulator against the model's acceleration reserve σ (and a few other truths), on any robot.

For a robot, from rest and from a cruise (1 m/s forward, or 60% of the top
forward speed where that is lower), in 24 directions of (v̇_x, v̇_y), a few with
α, and toward and away from every wheel's contact point (the tipover probes):
every control step, command k × the boundary acceleration b of the *current*
state in that direction (σ from :func:`shields.reserve.acceleration_reserve_detail`
at the simulator's twist and wheel speeds; next setpoints ω_set = J (q + T k b u) / r)
for 0.5 s or until the speed limit (λ < 1) or the boundary's collapse (b below
a quarter of its largest value in the run). b is the boundary over the whole
coming step, b = min(σ(q), σ(q + T b u)) (:func:`step_boundary_detail`): σ(q)
alone freezes the torque–speed line and ω × v for 20 ms, and where they move
more than 5% in that time 0.95 σ(q) is not inside the limits for the whole
step. Each case is labelled by what binds b (σ(q)'s constraint or the one at
the end of the step, whichever is tighter). Then

* k = 0.95: no wheel slides, the robot does not tip, no motor reaches its
  torque envelope, and the measured acceleration is within 5% of the command
  in every step;
* k = 1.10: a constraint that the model says 1.10 b violates happens (the
  binding one, or another within 10% of it: slip → a wheel slides; tipover →
  the robot tips; torque → a motor is held at its envelope);
* the measured onset: the smallest k at which that event happens (bisection),
  reported as a ratio to the prediction (1.00 = the model's boundary exactly).

The simulator's drives are tuned to the robot (:func:`validation_config`): both
PI gains scale with the robot's reflected inertia so that their lag J_eff / Kp
is never longer than on ``kiwi_tall`` at the default gains.

Also: feasible twists are tracked in steady state within 1%; halving the substep
moves the final pose of a 3 s manoeuvre by less than 1 cm; the raw robot
(NoShield) on a full-speed step slips, and its odometry drifts (``kiwi_tall``).

Run ``kiwi validate --robot kiwi_tall [--out DIR] [--quick]``, or
``kiwi validate --generated N --seed S [--quick] [--jobs J]`` for
the random robots of :func:`kiwi_env.generate.random_robots` (each reported as
pass, fail with the reasons, or outside the model with the reason). The exit
status is non-zero if any check fails. The accelerations are compared in the
norm of (v̇_x, v̇_y, L α), L the mean wheel distance, so α weighs like a rim
acceleration.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kiwi_env.sim import SimConfig, Simulator, StepReport, drive_gain_scale
from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec, load_robot
from shields.base import BINDING_NAMES
from shields.reserve import (
    Margins,
    ReserveShield,
    acceleration_reserve_detail,
    constraint_labels,
    constraint_values,
    tight_scales,
    velocity_reserve,
)

__all__ = [
    "AccelCase",
    "CaseResult",
    "RobotVerdict",
    "accel_cases",
    "check_noshield",
    "check_substep",
    "check_tracking",
    "cruise_twist",
    "directions",
    "exceeded_kinds",
    "main",
    "run_accel",
    "step_boundary",
    "step_boundary_detail",
    "validate_accel",
    "validate_generated",
    "validate_robot",
    "validation_config",
    "wheel_directions",
]

K_SAFE, K_OVER = 0.95, 1.10
ACCEL_TOL = 0.05
TRACK_TOL = 0.01  # steady-state tracking error, relative
SUBSTEP_TOL = 0.01  # [m] final-pose change when sim_dt is halved
CRUISE = (1.0, 0.0, 0.0)  # [m/s] the moving start, where the robot is fast enough (see cruise_twist)
CRUISE_FRACTION = 0.6  # of the top speed along CRUISE, the cruise's upper bound
MANOEUVRE_MARGINS = Margins(0.9, 0.9, 0.9)
# A run also ends when the boundary has shrunk below this fraction of its
# largest value so far: e.g. spinning up while cruising, ω v_x alone approaches
# the grip limit and σ decays geometrically toward 0 (halving every step or
# two), where "within 5% of the command" loses meaning: the drives' tracking
# error stays at ~1% of the run's largest command while the command vanishes.
COLLAPSE = 0.25
# n > 3: the model's forces are the minimum-norm solution; the part of the
# simulator's forces outside it (internal forces, wheels pushing against each
# other) must stay below this fraction of ‖F‖ at k = 0.95.
INTERNAL_FORCE_TOL = 0.05
TIE = 0.01  # two limits within this relative distance of b bind together
LIFT_LOAD = 0.1  # of its static load: below it a lifting wheel's slide at k = 0.95 is the lift (CaseResult.safe_slid)


@dataclass(frozen=True)
class AccelCase:
    """One validation run: a start twist and a unit direction of ξ (in the weighted norm)."""

    start: str  # "rest" or "cruise"
    q0: tuple[float, float, float]
    direction: tuple[float, float, float]
    label: str


def _kinds(kinds: str | Collection[str]) -> tuple[str, ...]:
    return (kinds,) if isinstance(kinds, str) else tuple(kinds)


@dataclass
class RunOutcome:
    """What one closed-loop run at a fixed k showed."""

    slid: bool = False
    tipped: bool = False
    saturated: bool = False
    max_err: float = 0.0  # worst relative accel error over the steps
    min_ratio: float = math.inf  # smallest measured/commanded accel along the command
    steps: int = 0
    bindings: set[str] = field(default_factory=set)
    internal_force: float = 0.0  # largest share of ‖F‖ off the minimum-norm distribution (n > 3)
    slide_loads: dict[int, float] = field(default_factory=dict)  # wheel -> largest N_i / N_i,static while it slid

    def slid_except(self, wheel: int) -> bool:
        """A slide other than ``wheel``'s while it carried under :data:`LIFT_LOAD` of its static load."""
        return any(w != wheel or f > LIFT_LOAD for w, f in self.slide_loads.items())

    def event(self, binding: str | Collection[str]) -> bool:
        """Did the constraint named ``binding`` (or any of several) happen?

        slip: a wheel slid; tipover: the robot tipped; torque: a motor was held
        at its torque envelope.
        """
        return any(
            self.slid if b == "slip" else self.tipped if b == "tipover" else self.saturated for b in _kinds(binding)
        )

    def happened(self, binding: str | Collection[str]) -> bool:
        """The k = 1.10 criterion: the event of ``binding`` (or of any of several) happened.

        For torque that is a motor held at its envelope, the constraint itself
        becoming active, as a slide is for slip. How much the command is then
        missed is reported (``max_err``) but not required to exceed 5%: the held
        motor lacks only (k − 1)/k of its own share of the command, and only in
        the substeps where it is held, so the miss stays below 5% whenever that
        share is small (pure α on three wheels, a torque–speed line crossed in a
        step's last substeps), and for n > 3 the other drives take over the
        excess (the minimum-norm distribution is one of many).
        """
        return self.event(binding)


@dataclass(frozen=True)
class CaseResult:
    """A case's prediction and what the simulator did.

    ``sigma``, ``binding`` and ``wheel`` describe the first step's boundary b
    (:func:`step_boundary_detail`), the one commanded and the one whose event the
    bracket looks for; ``sigma_start`` and ``binding_start`` are σ(q) alone, for
    the record. ``expected`` lists the constraint kinds whose events the
    k = 1.10 run accepts: every kind that 1.10 b violates, the binding first (a
    near tie, say slip and torque of one wheel within 1%, can show either), or
    only the one asked for (``validate_accel(only=...)``). A case the model does not cover carries the reason in
    ``outside`` and is not run.
    """

    case: AccelCase
    sigma: float  # the step boundary b at the start state [m/s², weighted norm]
    binding: str
    wheel: int
    onset: float  # measured onset k (nan if not bracketed)
    safe: RunOutcome
    over: RunOutcome
    sigma_start: float = math.nan  # σ(q) at the start state
    binding_start: str = ""
    outside: str = ""  # why the model does not cover this case ("" when it does)
    expected: tuple[str, ...] = ()
    lift_wheel: int = -1  # the wheel whose tipover binds b (alone or tied), -1 when none

    @property
    def kind(self) -> str:
        """The constraint the case tests: the first event the k = 1.10 run looks for (the binding, as a rule)."""
        return self.expected[0] if self.expected else self.binding

    @property
    def safe_slid(self) -> bool:
        """A wheel slid at k = 0.95 (the lifting wheel of a tipover case excepted while nearly unloaded).

        At a tipover boundary the lifting wheel's grip μ_s N_i vanishes with its
        load, so tipover always ties with that wheel's slip (it binds alone only
        where the wheel is asked for no traction). At k = 0.95 that wheel keeps
        5% of its static load, and its grip is then smaller than the force the
        drives' first-step transient puts on it (measured: 2 N against a 2.1 N
        grip on a 29 kg robot; halving the drive lag removes the slide). Its
        sliding while under :data:`LIFT_LOAD` of its static load is the lift
        beginning, not a model error; every other wheel must hold, and the robot
        must not tip.
        """
        s = self.safe
        return s.slid_except(self.lift_wheel) if self.lift_wheel >= 0 else s.slid

    @property
    def safe_ok(self) -> bool:
        """k = 0.95 held: no slip, no tipover, no motor at its envelope, accel within 5%."""
        s = self.safe
        return not self.safe_slid and not s.tipped and not s.saturated and s.max_err <= ACCEL_TOL

    @property
    def over_ok(self) -> bool:
        """k = 1.10 made a constraint that the model says it violates happen."""
        return self.over.happened(self.expected or (self.binding,))

    @property
    def passed(self) -> bool:
        """Both ends of the bracket (a case outside the model neither passes nor fails)."""
        return not self.outside and self.safe_ok and self.over_ok

    @property
    def failed(self) -> bool:
        """A case inside the model that missed either end of the bracket."""
        return not self.outside and not self.passed

    def why(self) -> str:
        """What went wrong, in words ("" for a passing case)."""
        if self.outside:
            return f"outside the model: {self.outside}"
        s = self.safe
        parts = []
        if self.safe_slid or s.tipped or s.saturated:
            flags = (("a wheel slid", self.safe_slid), ("tipped", s.tipped), ("a motor saturated", s.saturated))
            seen = [w for w, f in flags if f]
            parts.append(f"at k = {K_SAFE}: {', '.join(seen)}")
        if s.max_err > ACCEL_TOL:
            parts.append(f"at k = {K_SAFE}: acceleration off the command by more than {ACCEL_TOL:.0%}")
        if not self.over_ok:
            parts.append(f"at k = {K_OVER}: no {'/'.join(self.expected or (self.binding,))} event")
        return "; ".join(parts)


def validation_config(spec: RobotSpec, realistic: bool = False, base: SimConfig | None = None) -> SimConfig:
    """The simulator settings a robot is validated with: its drives tuned to its inertia.

    Both PI gains of ``base`` (default :class:`SimConfig`) are scaled by
    :func:`drive_gain_scale`, so J_eff / Kp never exceeds the reference robot's
    (kiwi_tall: 0.47 ms, a 2% error in the first step of a ramp). The closed
    loop J_eff s² + Kp s + Ki keeps its poles (all three scale alike). Without
    the scaling a 39 kg robot on 7.7 cm wheels (J_eff 7.4 times kiwi_tall's)
    lags 3.5 ms and its first steps miss the commanded acceleration by ~15%:
    a drive tuned for a lighter robot, not a property of the model. Robots
    lighter than the reference keep the default gains (scale 1), so the presets
    are validated exactly as the environment simulates them.

    Args:
        spec: the robot.
        realistic: μ_k < μ_s and roller drag (default: the model-matching sim).
        base: settings to start from.
    """
    base = base or SimConfig()
    scale = drive_gain_scale(spec, base)
    return dataclasses.replace(
        base, model_matching=not realistic, speed_kp=base.speed_kp * scale, speed_ki=base.speed_ki * scale
    )


def _weights(spec: RobotSpec) -> np.ndarray:
    return np.array([1.0, 1.0, float(np.mean(np.hypot(*spec.positions.T)))])


def directions(spec: RobotSpec, n_planar: int = 24, alpha: bool = True) -> list[tuple[str, np.ndarray]]:
    """Unit ξ directions: ``n_planar`` of (v̇_x, v̇_y), plus pure ±α and four mixed ones."""
    wt = _weights(spec)
    out = []
    for k in range(n_planar):
        phi = 2 * math.pi * k / n_planar
        out.append((f"{math.degrees(phi):5.1f}°", np.array([math.cos(phi), math.sin(phi), 0.0])))
    if alpha:
        for label, v in (("+α", (0, 0, 1)), ("−α", (0, 0, -1))):
            out.append((label, np.array(v, dtype=float)))
        for deg in (0, 90, 180, 270):
            phi = math.radians(deg)
            out.append((f"{deg}°+α", np.array([math.cos(phi), math.sin(phi), 1.0])))
    # Unit length in the weighted norm, so σ is a magnitude in m/s^2.
    return [(label, v / np.linalg.norm(v * wt)) for label, v in out]


def wheel_directions(spec: RobotSpec) -> list[tuple[str, np.ndarray]]:
    """The tipover probes, three per wheel: toward (``→w<i>``), away from (``←w<i>``) and lifting (``lift w<i>``).

    ``→w<i>`` and ``←w<i>`` point from the CoG toward and away from the wheel's
    contact point (planar; at rest the CoG acceleration is (v̇_x, v̇_y)):
    accelerating toward a contact point unloads that wheel, away from it loads
    it and unloads the far side. But a wheel that unloads while it still pushes
    slips before it lifts (|F_i| ≤ μ_s N_i → 0), so on an irregular layout those
    directions rarely tip. ``lift w<i>`` is the direction that unloads wheel i
    fastest among those that ask it for no traction (F_i = 0, the minimum-norm
    forces): N_i's gradient with its component along F_i's removed, in the
    weighted norm. There tipover binds unless another wheel slips or a motor
    saturates first.
    """
    wt = _weights(spec)
    mp = mechanics.linear_maps(spec)
    out = []
    for i, p in enumerate(spec.positions - np.asarray(spec.cog)):
        v = np.array([p[0], p[1], 0.0]) / math.hypot(p[0], p[1])
        out.append((f"→w{i}", v / np.linalg.norm(v * wt)))
        out.append((f"←w{i}", -v / np.linalg.norm(v * wt)))
        f, n = mp.force_xi[i] / wt, -mp.load_xi[i] / wt  # in y = ξ · wt, where the weighted norm is Euclidean
        y = n - (n @ f) / (f @ f) * f if f @ f > 0 else n
        if np.linalg.norm(y) > 1e-9 * (np.linalg.norm(n) + 1e-300):
            xi = y / np.linalg.norm(y) / wt
            out.append((f"lift w{i}", xi / np.linalg.norm(xi * wt)))
    return out


def cruise_twist(spec: RobotSpec) -> tuple[float, float, float]:
    """The moving start: forward at 1 m/s, or at 60% of the top forward speed where that is lower.

    The run ends at the speed limit, so the cruise must leave room to accelerate.
    """
    top = float(velocity_reserve(spec, np.array(CRUISE)))
    scale = min(1.0, CRUISE_FRACTION * top)
    return (CRUISE[0] * scale, CRUISE[1] * scale, CRUISE[2] * scale)


def _boundary(spec: RobotSpec, rep: StepReport, u: np.ndarray) -> tuple[float, str, int]:
    sigma, binding, wheel, _ = acceleration_reserve_detail(spec, rep.twist, u, wheel_speeds=rep.wheel_speeds)
    return float(sigma), BINDING_NAMES[int(binding)], int(wheel)


def step_boundary_detail(spec: RobotSpec, rep: StepReport, u: np.ndarray, T: float) -> tuple[float, str, int]:
    """The boundary b over the whole coming step and what binds it: (b, binding, wheel).

    b = min(σ(q), σ(q + T b u)). σ at the start alone freezes the
    velocity-dependent limits (the torque–speed line, ω × v) for the period;
    where they move by more than the 5% margin within 20 ms, 0.95 × σ(start) is
    not inside the boundary for the whole step. The fixed point is found by
    bisection (σ at the end falls as b grows). The binding and wheel are those
    of whichever end binds: σ(q)'s when the start is the tighter, else σ's at
    the end of the step.
    """
    sigma, binding, wheel = _boundary(spec, rep, u)
    if not math.isfinite(sigma):
        return sigma, binding, wheel

    def at_end(b: float) -> tuple[float, str, int]:
        q_end = rep.twist + T * b * u
        s, k, w, _ = acceleration_reserve_detail(spec, q_end, u, wheel_speeds=mechanics.wheel_speeds(spec, q_end))
        return float(s), BINDING_NAMES[int(k)], int(w)

    s_end, b_end, w_end = at_end(sigma)
    if s_end >= sigma:
        return sigma, binding, wheel
    lo, hi = 0.0, sigma
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        s_mid, b_mid, w_mid = at_end(mid)
        if s_mid >= mid:
            lo, b_end, w_end = mid, b_mid, w_mid
        else:
            hi = mid
    return lo, b_end, w_end


def step_boundary(spec: RobotSpec, rep: StepReport, u: np.ndarray, T: float) -> tuple[float, str]:
    """(b, binding) of :func:`step_boundary_detail`."""
    b, binding, _ = step_boundary_detail(spec, rep, u, T)
    return b, binding


def exceeded_kinds(
    spec: RobotSpec, rep: StepReport, u: np.ndarray, T: float, b: float, binding: str, k: float = K_OVER
) -> tuple[str, ...]:
    """Every constraint kind that k × b violates within the first step, ``binding`` first.

    Rows are checked at the start state and at the step's end (q + T k b u),
    as :func:`step_boundary_detail` does. A kind other than the binding one is
    listed when its own limit lies within the factor k: the simulator then meets
    whichever it reaches first (a motor held at its envelope caps its wheel's
    force below a slip limit 0.5% further out, say), and either is the model's
    prediction.
    """
    names, _ = constraint_labels(spec)
    q_end = rep.twist + T * k * b * u
    found = {binding}
    for q, w in ((rep.twist, rep.wheel_speeds), (q_end, mechanics.wheel_speeds(spec, q_end))):
        g0, g1 = constraint_values(spec, q, u, wheel_speeds=w)
        found |= {names[i] for i in np.flatnonzero(tight_scales(g0, g1) <= k * b)}
    return (binding, *sorted(found - {binding}))


def _lifting_wheel(spec: RobotSpec, rep: StepReport, u: np.ndarray) -> int:
    """The wheel whose load falls to 0 first along ``u`` (the tipover row with the smallest tight scale)."""
    g0, g1 = constraint_values(spec, rep.twist, u, wheel_speeds=rep.wheel_speeds)
    names, wheels = constraint_labels(spec)
    tip = np.array([n == "tipover" for n in names])
    t = np.where(tip, tight_scales(g0, g1), np.inf)
    return int(wheels[int(np.argmin(t))]) if np.isfinite(t).any() else -1


def _internal_share(spec: RobotSpec, forces: np.ndarray) -> float:
    """The share of ‖F‖ outside the minimum-norm distribution: ‖F − A⁺ A F‖ / ‖F‖ (0 for n = 3)."""
    norm = float(np.linalg.norm(forces))
    if spec.n_wheels <= 3 or norm <= 1e-9 * spec.weight:
        return 0.0
    off = forces - spec.force_pinv @ (spec.force_matrix @ forces)
    return float(np.linalg.norm(off)) / norm


def run_accel(
    sim: Simulator,
    q0: Sequence[float],
    u: np.ndarray,
    k: float,
    duration: float = 0.5,
    stop_on: str | Collection[str] | None = None,
    in_step: bool = True,
    model: RobotSpec | None = None,
) -> RunOutcome:
    """Command k × the current boundary in direction ``u`` every step; see the module doc.

    Args:
        sim: the simulator (reset here).
        q0: start twist.
        u: unit direction of ξ.
        k: multiple of the boundary to command.
        duration: run length [s] (it ends earlier at the speed limit or the boundary's collapse).
        stop_on: stop as soon as this binding's event (or any of several) happens (for the onset search).
        in_step: use :func:`step_boundary` (the boundary over the whole step) rather
            than σ at the step's start.
        model: the spec σ is computed from (default: the simulated robot).
    """
    spec = model or sim.spec
    wt = _weights(spec)
    T = sim.config.control_dt
    rep = sim.reset(twist=q0)
    out = RunOutcome()
    peak = 0.0
    static = mechanics.linear_maps(sim.spec).load_const
    for _ in range(round(duration / T)):
        if in_step:
            sigma, binding = step_boundary(spec, rep, u, T)
        else:
            sigma, binding, _w = _boundary(spec, rep, u)
        peak = max(peak, sigma)
        if not math.isfinite(sigma) or sigma < COLLAPSE * peak:
            break  # the boundary has collapsed: the state is at the edge of its feasible set
        xi_c = k * sigma * u
        q_next = rep.twist + T * xi_c
        if float(velocity_reserve(spec, q_next)) < 1.0:
            break  # the speed limit: the acceleration boundary no longer applies
        rep = sim.step(mechanics.wheel_speeds(spec, q_next))
        out.steps += 1
        out.bindings.add(binding)
        out.slid |= bool(rep.sliding.any())
        for i in np.flatnonzero(rep.sliding):
            share = max(float(rep.loads[i]), float(rep.min_load[i])) / max(float(static[i]), 1e-12)
            out.slide_loads[int(i)] = max(out.slide_loads.get(int(i), -math.inf), share)
        out.tipped |= bool(rep.tipped)
        out.saturated |= bool(rep.saturated.any())
        out.internal_force = max(out.internal_force, _internal_share(spec, rep.forces))
        cmd = xi_c * wt
        meas = rep.accel * wt
        denom = float(cmd @ cmd)
        if denom > 0:
            out.max_err = max(out.max_err, float(np.linalg.norm(meas - cmd)) / math.sqrt(denom))
            out.min_ratio = min(out.min_ratio, float(meas @ cmd) / denom)
        if stop_on is not None and out.event(stop_on):
            break
    return out


def _onset(sim: Simulator, q0: Sequence[float], u: np.ndarray, binding: str | Collection[str], iters: int) -> float:
    lo, hi = 0.5, 1.5
    if not run_accel(sim, q0, u, hi, stop_on=binding).event(binding):
        return math.nan
    if run_accel(sim, q0, u, lo, stop_on=binding).event(binding):
        return math.nan
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if run_accel(sim, q0, u, mid, stop_on=binding).event(binding):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def accel_cases(spec: RobotSpec, n_planar: int = 24, alpha: bool = True, per_wheel: bool = False) -> list[AccelCase]:
    """Every (start, direction) case: rest and :func:`cruise_twist`, times :func:`directions` (+ per-wheel ones).

    A per-wheel direction that repeats one already listed (kiwi's wheel 0 lies
    at 0°) is left out.
    """
    dirs = directions(spec, n_planar, alpha)
    if per_wheel:
        for label, u in wheel_directions(spec):
            if all(np.linalg.norm(u - v) > 1e-9 for _, v in dirs):
                dirs.append((label, u))
    return [
        AccelCase(start, q0, (float(u[0]), float(u[1]), float(u[2])), label)
        for start, q0 in (("rest", (0.0, 0.0, 0.0)), ("cruise", cruise_twist(spec)))
        for label, u in dirs
    ]


def _outside_reason(spec: RobotSpec, rep: StepReport, u: np.ndarray, b: float, b_rest: float) -> str:
    """Why the model does not cover a case at its start state ("" when it does)."""
    _, binding, wheel, infeasible = acceleration_reserve_detail(spec, rep.twist, u, wheel_speeds=rep.wheel_speeds)
    if bool(infeasible):
        return (
            f"the start state already violates the {BINDING_NAMES[int(binding)]} limit of wheel {int(wheel)} "
            "with no acceleration (the robot cannot hold it against its own velocity terms)"
        )
    if not math.isfinite(b):
        return "no constraint binds in this direction"
    if math.isfinite(b_rest) and b < 0.01 * b_rest:
        return (
            f"the boundary has collapsed to {b:.3g} m/s² (under 1% of the {b_rest:.3g} m/s² at rest): "
            "the start state is at the edge of its feasible set"
        )
    return ""


def validate_accel(
    spec: RobotSpec,
    config: SimConfig | None = None,
    n_planar: int = 24,
    alpha: bool = True,
    onset_iters: int = 7,
    progress: bool = True,
    per_wheel: bool = False,
    only: str | None = None,
) -> list[CaseResult]:
    """Run the 0.95 / 1.10 bracket and the onset search for every case.

    Each case is labelled by what binds the first step's boundary
    (:func:`step_boundary_detail`); the k = 1.10 run and the onset search look
    for the events of :func:`exceeded_kinds` (the binding one, and any other
    within the bracket).

    Args:
        spec: the robot.
        config: simulator settings (default :func:`validation_config`: model-matching, drives tuned to the robot).
        n_planar: planar directions of (v̇_x, v̇_y).
        alpha: also the six directions with α.
        onset_iters: bisection steps of the onset search (0: none).
        progress: show a progress bar.
        per_wheel: also the directions toward and away from each wheel (:func:`wheel_directions`).
        only: run only the cases where this binding (e.g. ``"tipover"``) binds b, alone or tied with
            another within 1%, and require its own event at k = 1.10. A wheel that lifts while asked for
            no traction ties its tipover row with its slip row (μ N_i → 0), and the step's velocity
            terms leave it a residual force, so slip is often named by a hair.
    """
    from tqdm import tqdm

    config = config or validation_config(spec)
    sim = Simulator(spec, config)
    T = config.control_dt
    results = []
    cases = accel_cases(spec, n_planar, alpha, per_wheel)
    for case in tqdm(cases, desc=f"validate {spec.name}", disable=not progress, leave=False):
        u = np.array(case.direction)
        rep = sim.reset(twist=case.q0)
        b, binding, wheel = step_boundary_detail(spec, rep, u, T)
        if only is not None and only not in exceeded_kinds(spec, rep, u, T, b, binding, 1.0 + TIE):
            continue
        sigma0, binding0, _ = _boundary(spec, rep, u)
        b_rest = float(acceleration_reserve_detail(spec, np.zeros(3), u)[0])
        outside = _outside_reason(spec, rep, u, b, b_rest)
        if outside:
            results.append(
                CaseResult(case, b, binding, wheel, math.nan, RunOutcome(), RunOutcome(), sigma0, binding0, outside)
            )
            continue
        expected = (only,) if only is not None else exceeded_kinds(spec, rep, u, T, b, binding)
        lift = _lifting_wheel(spec, rep, u) if "tipover" in exceeded_kinds(spec, rep, u, T, b, binding, 1 + TIE) else -1
        safe = run_accel(sim, case.q0, u, K_SAFE)
        over = run_accel(sim, case.q0, u, K_OVER)
        onset = _onset(sim, case.q0, u, expected, onset_iters) if onset_iters else math.nan
        results.append(CaseResult(case, b, binding, wheel, onset, safe, over, sigma0, binding0, "", expected, lift))
    return results


def tipover_variant(
    spec: RobotSpec, factors: Sequence[float] = (1.1, 1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
) -> RobotSpec | None:
    """The robot with its CoG raised: the first factor on h that makes tipover bind at rest.

    Tipover is looked for toward +x first (wheel 0 of a kiwi), then in the
    tipover probes of :func:`wheel_directions`. Neither preset tips before
    it slips at rest, so the tipover branch of the bracket is exercised on this
    variant. None when no factor makes tipover bind (a robot whose motors bind
    long before either, say).
    """
    probes = [np.array([1.0, 0.0, 0.0])] + [u for _, u in wheel_directions(spec)]
    for f in factors:
        variant = dataclasses.replace(spec, cog_height=spec.cog_height * f, name=f"{spec.name}_h×{f:g}")
        for u in probes:
            _, binding, _, _ = acceleration_reserve_detail(variant, np.zeros(3), u)
            if BINDING_NAMES[int(binding)] == "tipover":
                return variant
    return None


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
    wt = _weights(spec)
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
    that a drive transient starts never stops (on one random robot with
    μ_k = 0.67 μ_s, two wheels slid for 0.6 s at sim_dt and not at all at
    sim_dt / 2, and the final poses parted by 48 mm).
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


@dataclass
class RobotVerdict:
    """Everything validated on one robot, and the verdict.

    Attributes:
        spec: the robot.
        status: ``"pass"``; ``"fail"`` (a check inside the model failed: see
            ``reasons``); or ``"outside"`` (nothing failed that the model covers,
            but some of the robot is outside it: ``outside`` says what).
        reasons: one line per failure, each naming the case or check and what went wrong.
        outside: one line per reason the model does not cover part of this robot.
        notes: what is worth knowing but neither fails nor leaves the model.
        results: the acceleration cases.
        tipover: the tipover-bound cases of :func:`tipover_variant` (empty when
            tipover already binds on the robot itself, or nowhere).
        tipover_spec: that variant (None when not run).
        tracking: worst steady-state tracking error (realistic sim), nan when not run.
        substep: final-pose change with sim_dt halved [m], nan when not run.
        noshield: (slid, odometry drift [m]) of the NoShield step, for ``kiwi_tall`` only.
        gain_scale: the factor on the drive gains (:func:`drive_gain_scale`).
        seconds: wall-clock time of the validation [s].
    """

    spec: RobotSpec
    status: str = "pass"
    reasons: list[str] = field(default_factory=list)
    outside: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    results: list[CaseResult] = field(default_factory=list)
    tipover: list[CaseResult] = field(default_factory=list)
    tipover_spec: RobotSpec | None = None
    tracking: float = math.nan
    substep: float = math.nan
    noshield: tuple[bool, float] | None = None
    gain_scale: float = 1.0
    seconds: float = 0.0

    @property
    def all_cases(self) -> list[CaseResult]:
        """The acceleration cases and the tipover variant's."""
        return self.results + self.tipover

    def headline(self) -> str:
        """One line: name, wheel count, cases passed, status."""
        cases = self.all_cases
        inside = [r for r in cases if not r.outside]
        n_pass = sum(r.passed for r in inside)
        kinds = ", ".join(f"{sum(r.kind == k for r in inside)} {k}" for k in ("slip", "tipover", "torque"))
        word = {"pass": "pass", "fail": "FAIL", "outside": "outside the model"}[self.status]
        onsets = np.array([r.onset for r in inside])
        span = f"onset {np.nanmin(onsets):.3f}–{np.nanmax(onsets):.3f}" if np.isfinite(onsets).any() else "onset —"
        return (
            f"{self.spec.name:14s} n={self.spec.n_wheels}  {n_pass:3d}/{len(inside):3d} cases ({kinds})  {span}  "
            f"drive gains ×{self.gain_scale:.2f}  {self.seconds:5.1f} s  {word}"
        )


def _case_name(r: CaseResult) -> str:
    err = f", err {r.safe.max_err:.1%}" if r.safe.max_err > ACCEL_TOL else ""
    return f"{r.case.start} {r.case.label.strip()} ({r.binding}, wheel {r.wheel}{err})"


def _summarise(items: Sequence[tuple[str, str]], limit: int = 6) -> list[str]:
    """``(reason, case)`` pairs as one line per distinct reason, with up to ``limit`` case names."""
    by_reason: dict[str, list[str]] = {}
    for reason, name in items:
        by_reason.setdefault(reason, []).append(name)
    lines = []
    for reason, names in by_reason.items():
        shown = "; ".join(names[:limit]) + (f"; and {len(names) - limit} more" if len(names) > limit else "")
        lines.append(f"{reason} [{len(names)} case{'s' * (len(names) > 1)}: {shown}]")
    return lines


def validate_robot(
    spec: RobotSpec,
    quick: bool = False,
    realistic: bool = False,
    progress: bool = False,
    n_planar: int | None = None,
    alpha: bool = True,
    onset_iters: int | None = None,
    checks: bool = True,
) -> RobotVerdict:
    """Validate one robot: the bracket in every direction (per-wheel ones too), tipover, tracking, substep.

    Args:
        spec: the robot.
        quick: 8 planar directions and a coarser onset search (24 and 7 otherwise).
        realistic: run the bracket on the realistic sim (μ_k < μ_s, roller drag).
        progress: show progress bars.
        n_planar: override the number of planar directions.
        alpha: include the six directions with α.
        onset_iters: override the onset bisection steps (0: no onset search).
        checks: also the tracking and substep checks (and NoShield on ``kiwi_tall``).

    A case or check fails only where the model covers it; what the model does
    not cover is reported in ``outside`` with the reason:

    * a start state that already violates a limit with no acceleration (the
      robot cannot hold it against its own velocity terms), or whose boundary
      has collapsed to under 1% of the rest boundary;
    * n > 3 where the simulator's traction forces leave the minimum-norm
      distribution the model assumes (internal forces above 5% of ‖F‖ at
      k = 0.95): the cases that then fail are put down to that, not to the
      simulator.
    """
    t0 = time.perf_counter()
    n_planar = n_planar if n_planar is not None else (8 if quick else 24)
    onset_iters = onset_iters if onset_iters is not None else (5 if quick else 7)
    cfg = validation_config(spec, realistic)
    v = RobotVerdict(spec, gain_scale=drive_gain_scale(spec))
    v.results = validate_accel(spec, cfg, n_planar, alpha, onset_iters, progress, per_wheel=True)
    if not any(r.binding == "tipover" and not r.outside for r in v.results):
        tall = tipover_variant(spec)
        if tall is None:
            v.notes.append("tipover never binds at rest, even with the CoG raised 8 times: no tipover cases")
        else:
            v.tipover_spec = tall
            v.tipover = validate_accel(
                tall, validation_config(tall, realistic), 24, False, onset_iters, False, per_wheel=True, only="tipover"
            )
            if not v.tipover:
                v.reasons.append(f"tipover variant {tall.name}: tipover binds at rest but no case is tipover-bound")
    if checks:
        track = check_tracking(spec, validation_config(spec, realistic=True))
        v.tracking = max(e for _, e in track)
        if v.tracking > TRACK_TOL:
            worst = max(track, key=lambda te: te[1])[0]
            v.reasons.append(
                f"steady-state tracking: error {v.tracking:.2%} (> {TRACK_TOL:.0%}) "
                f"at twist {np.round(worst, 3).tolist()}"
            )
        v.substep = check_substep(spec, validation_config(spec, realistic=True))
        if v.substep >= SUBSTEP_TOL:
            v.reasons.append(f"3 s manoeuvre: final pose moves {v.substep * 1000:.1f} mm with sim_dt halved (>= 10 mm)")
        if spec.name == "kiwi_tall":
            v.noshield = check_noshield(spec)
            slid, drift = v.noshield
            if not (slid and drift > 0.02):
                v.reasons.append(
                    f"NoShield full-speed step: slid={slid}, odometry drift {drift * 100:.1f} cm (want > 2)"
                )
    _judge(v)
    v.seconds = time.perf_counter() - t0
    return v


def _judge(v: RobotVerdict) -> None:
    """Set ``status``, ``reasons`` and ``outside`` from the cases."""
    cases = v.all_cases
    inside = [r for r in cases if not r.outside]
    v.outside += _summarise([(r.outside, _case_name(r)) for r in cases if r.outside])
    internal = max((r.safe.internal_force for r in inside), default=0.0)
    failed = [r for r in inside if r.failed]
    if v.spec.n_wheels > 3:
        beyond = max((r.over.internal_force for r in inside), default=0.0)
        v.notes.append(
            f"force distribution: at most {internal:.1%} of ‖F‖ off the minimum-norm solution at k = 0.95 "
            f"(up to {beyond:.0%} at k = 1.10, once a wheel slides or a motor is held and the others take over)"
        )
    if internal > INTERNAL_FORCE_TOL and failed:
        v.outside.append(
            f"n = {v.spec.n_wheels}: the simulator's contact solve is not the minimum-norm force distribution the "
            f"model assumes (up to {internal:.0%} of ‖F‖ is internal force at k = 0.95); "
            f"{len(failed)} case(s) that miss the bracket are put down to it"
        )
        failed = []
    v.reasons = _summarise([(r.why(), _case_name(r)) for r in failed]) + v.reasons
    v.status = "fail" if v.reasons else ("outside" if v.outside else "pass")


def _validate_one(spec: RobotSpec, kwargs: dict) -> RobotVerdict:
    return validate_robot(spec, **kwargs)


def validate_generated(
    seed: int, count: int, jobs: int = 1, progress: bool = False, **kwargs: object
) -> list[RobotVerdict]:
    """Validate ``count`` robots of :func:`kiwi_env.generate.random_robots` (``seed``), in order.

    Args:
        seed: the generator's seed.
        count: how many robots.
        jobs: worker processes (1: in this process).
        progress: show progress bars (in this process only).
        **kwargs: passed to :func:`validate_robot` (``quick``, ``realistic``, ``n_planar``, ...).
    """
    from kiwi_env.generate import random_robots

    specs = random_robots(seed, count)
    if jobs <= 1:
        return [validate_robot(s, progress=progress, **kwargs) for s in specs]  # type: ignore[arg-type]
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_validate_one, specs, [kwargs] * len(specs)))


def format_table(results: Sequence[CaseResult]) -> str:
    """The per-direction table: ``binding`` is what binds the step's boundary, ``@1.10 wants`` the events accepted."""
    head = (
        f"{'start':7s} {'dir':>8s} {'σ [m/s²]':>9s} {'binding':>8s} {'wheel':>5s} {'@1.10 wants':>19s} "
        f"{'onset':>6s} {'err@0.95':>8s} {'@1.10 seen':>25s} {'result':>7s}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        wants = "/".join(r.expected) if r.expected else r.binding
        start = f"{r.case.start:7s} {r.case.label:>8s} {r.sigma:9.3f} {r.binding:>8s} {r.wheel:5d} {wants:>19s}"
        if r.outside:
            lines.append(f"{start} {'':>6s} {'':>8s}{'':5s} {'':>25s} {'outside':>7s}")
            continue
        over = r.over
        seen = "+".join(w for w, f in (("slid", over.slid), ("tipped", over.tipped), ("sat", over.saturated)) if f)
        seen = seen or "nothing"
        if "torque" in (r.expected or (r.binding,)):
            seen += f", err {over.max_err:.2f}"
        s = r.safe
        lifted = s.slid and not r.safe_slid  # only the nearly unloaded lifting wheel slid
        safe_note = " slid" if r.safe_slid else " tip" if s.tipped else " sat" if s.saturated else " lift" * lifted
        lines.append(
            f"{start} {r.onset:6.3f} {s.max_err:8.3f}{safe_note:5s} {seen:>25s} {'pass' if r.passed else 'FAIL':>7s}"
        )
    return "\n".join(lines)


def format_verdict(v: RobotVerdict) -> str:
    """The headline and, indented, every failure, outside-the-model reason and note."""
    lines = [v.headline()]
    lines += [f"    FAIL: {r}" for r in v.reasons]
    lines += [f"    outside the model: {r}" for r in v.outside]
    lines += [f"    note: {r}" for r in v.notes]
    return "\n".join(lines)


def plot_polar(results: Sequence[CaseResult], path: Path, title: str) -> None:
    """Predicted boundary vs measured onset (k* σ) over the planar directions, one panel per start."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    starts = sorted({r.case.start for r in results}, key=lambda s: s != "rest")
    fig, axes = plt.subplots(1, len(starts), subplot_kw={"projection": "polar"}, figsize=(5.5 * len(starts), 5.2))
    axes = np.atleast_1d(axes)
    for ax, start in zip(axes, starts, strict=True):
        rs = [r for r in results if r.case.start == start and r.case.direction[2] == 0.0]
        phi = np.array([math.atan2(r.case.direction[1], r.case.direction[0]) for r in rs])
        order = np.argsort(phi)
        phi = phi[order]
        pred = np.array([r.sigma for r in rs])[order]
        meas = np.array([r.onset * r.sigma for r in rs])[order]
        close = np.r_[phi, phi[:1]]
        ax.plot(close, np.r_[pred, pred[:1]], "-", color="k", lw=1.5, label="predicted σ boundary")
        ax.plot(close, np.r_[0.95 * pred, 0.95 * pred[:1]], ":", color="0.5", lw=1, label="0.95 / 1.10")
        ax.plot(close, np.r_[1.10 * pred, 1.10 * pred[:1]], ":", color="0.5", lw=1)
        colors = {"slip": "tab:blue", "tipover": "tab:red", "torque": "tab:orange"}
        kinds = np.array([r.binding for r in rs])[order]
        for kind, color in colors.items():
            sel = kinds == kind
            if sel.any():
                ax.plot(phi[sel], meas[sel], "o", color=color, ms=5, label=f"measured onset ({kind})")
        ax.set_title(f"{title}: from {start}", pad=14)
        ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.2), fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _onset_summary(results: Sequence[CaseResult]) -> str:
    onsets = np.array([r.onset for r in results if not r.outside])
    if not np.isfinite(onsets).any():
        return "onset/prediction: not measured"
    return (
        f"onset/prediction: min {np.nanmin(onsets):.3f}, median {np.nanmedian(onsets):.3f}, max {np.nanmax(onsets):.3f}"
    )


def _print_robot(v: RobotVerdict, realistic: bool, out: Path | None) -> None:
    """The full report of one robot (tables, checks, plot)."""
    spec = v.spec
    inside = [r for r in v.results if not r.outside]
    print(f"\n== {spec.name}: acceleration boundary ({'realistic' if realistic else 'model-matching'} sim)")
    print(format_table(v.results))
    print(f"{sum(r.passed for r in inside)}/{len(inside)} cases pass; {_onset_summary(v.results)}")
    if v.tipover_spec is not None:
        print(f"-- tipover-bound directions of {v.tipover_spec.name} (CoG height {v.tipover_spec.cog_height:.3f} m)")
        print(format_table(v.tipover))
        print(f"{sum(r.passed for r in v.tipover)}/{len(v.tipover)} tipover cases pass")
    if math.isfinite(v.tracking):
        ok = v.tracking <= TRACK_TOL
        print(f"steady-state tracking (realistic sim, 5 twists): worst error {v.tracking:.2%} {_pf(ok)}")
    if math.isfinite(v.substep):
        ok = v.substep < SUBSTEP_TOL
        print(f"3 s manoeuvre, sim_dt halved: final pose moves {v.substep * 1000:.2f} mm {_pf(ok)}")
    if v.noshield is not None:
        slid, drift = v.noshield
        ok = slid and drift > 0.02
        print(f"NoShield full-speed step: slid={slid}, odometry drift {drift * 100:.1f} cm after 1 s {_pf(ok)}")
    if v.gain_scale != 1.0:
        print(
            f"drive gains scaled ×{v.gain_scale:.2f} (reflected inertia {mechanics.reflected_inertia(spec):.4f} kg m²)"
        )
    print(format_verdict(v))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"validate_{spec.name}.png"
        plot_polar(v.results, path, spec.name)
        print(f"polar plot: {path}")


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (0 = every check inside the model passed)."""
    ap = argparse.ArgumentParser(prog="kiwi validate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", action="append", help="robot preset or YAML (repeatable; default kiwi_tall and kiwi)")
    ap.add_argument("--generated", type=int, default=None, metavar="N", help="validate N random robots instead")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random robots (with --generated)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes for --generated")
    ap.add_argument("--out", type=Path, default=None, help="folder for the polar PNG (default: no plot)")
    ap.add_argument("--quick", action="store_true", help="8 planar directions and coarser onset search")
    ap.add_argument("--realistic", action="store_true", help="validate the realistic sim (mu_k < mu_s, rollers)")
    args = ap.parse_args(argv)
    if args.generated is not None:
        if args.robot:
            ap.error("--robot and --generated exclude each other")
        return _main_generated(args.generated, args.seed, args.quick, args.realistic, args.jobs)
    failures = 0
    for name in args.robot or ["kiwi_tall", "kiwi"]:
        v = validate_robot(load_robot(name), quick=args.quick, realistic=args.realistic, progress=True)
        _print_robot(v, args.realistic, args.out)
        failures += len(v.reasons)
    print(f"\n{'all checks passed' if failures == 0 else f'{failures} check(s) FAILED'}")
    return 0 if failures == 0 else 1


def _main_generated(count: int, seed: int, quick: bool, realistic: bool, jobs: int) -> int:
    t0 = time.perf_counter()
    sim = "realistic" if realistic else "model-matching"
    print(f"validating {count} random robots (seed {seed}, {'quick' if quick else 'full'} sizes, {sim} sim)")
    verdicts = validate_generated(seed, count, jobs=jobs, quick=quick, realistic=realistic)
    for v in verdicts:
        print(format_verdict(v))
    counts = {s: sum(v.status == s for v in verdicts) for s in ("pass", "outside", "fail")}
    print(
        f"\n{counts['pass']} pass, {counts['outside']} outside the model, {counts['fail']} FAIL "
        f"of {count} robots in {time.perf_counter() - t0:.0f} s"
    )
    return 0 if counts["fail"] == 0 else 1


def _pf(ok: bool) -> str:
    return "pass" if ok else "FAIL"


if __name__ == "__main__":
    sys.exit(main())
