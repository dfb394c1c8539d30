"""The cases that drive the simulator: directions, starts, the closed-loop run, the bracket and the onset.

Every control step a run commands k × the boundary b of the current state in
one direction (:func:`run_accel`); :func:`validate_accel` runs k = 0.95 and
k = 1.10 and the onset search for every case of :func:`accel_cases`, on a
simulator whose drives are tuned to the robot (:func:`validation_config`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Sequence

import numpy as np

from kiwi_env.sim import SimConfig, Simulator, drive_gain_scale
from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec
from kiwi_tools.validate.boundary import (
    exceeded_kinds,
    lifting_wheel,
    norm_weights,
    outside_reason,
    start_boundary,
    step_boundary,
    step_boundary_detail,
)
from kiwi_tools.validate.results import K_OVER, K_SAFE, AccelCase, CaseResult, RunOutcome
from shields.base import BINDING_NAMES
from shields.reserve import acceleration_reserve_detail, velocity_reserve

CRUISE = (1.0, 0.0, 0.0)  # [m/s] the moving start, where the robot is fast enough (see cruise_twist)
CRUISE_FRACTION = 0.6  # of the top speed along CRUISE, the cruise's upper bound
# A run also ends when the boundary has shrunk below this fraction of its
# largest value so far: e.g. spinning up while cruising, ω v_x alone approaches
# the grip limit and σ decays geometrically toward 0 (halving every step or
# two), where "within 5% of the command" loses meaning: the drives' tracking
# error stays a small share of the run's largest command while the command
# vanishes (measured in docs/simulator.md, "Collapse").
COLLAPSE = 0.25
TIE = 0.01  # two limits within this relative distance of b bind together


def validation_config(spec: RobotSpec, realistic: bool = False, base: SimConfig | None = None) -> SimConfig:
    """The simulator settings a robot is validated with: its drives tuned to its inertia.

    Both PI gains of ``base`` (default :class:`SimConfig`) are scaled by
    :func:`drive_gain_scale`, so J_eff / Kp never exceeds the reference robot's
    (kiwi_tall at the default gains). The closed loop J_eff s² + Kp s + Ki
    keeps its poles (all three scale alike). Without the scaling a heavy robot
    on large wheels lags several times longer and its first steps miss the
    commanded acceleration by more than the 5% tolerance: a drive tuned for a
    lighter robot, not a property of the model (the lags and misses measured
    are in docs/simulator.md, "Drive lag"). Robots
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


def directions(spec: RobotSpec, n_planar: int = 24, alpha: bool = True) -> list[tuple[str, np.ndarray]]:
    """Unit ξ directions: ``n_planar`` of (v̇_x, v̇_y), plus pure ±α and four mixed ones."""
    wt = norm_weights(spec)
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
    wt = norm_weights(spec)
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
    wt = norm_weights(spec)
    T = sim.config.control_dt
    rep = sim.reset(twist=q0)
    out = RunOutcome()
    peak = 0.0
    static = mechanics.linear_maps(sim.spec).load_const
    for _ in range(round(duration / T)):
        if in_step:
            sigma, binding = step_boundary(spec, rep, u, T)
        else:
            sigma, binding, _w = start_boundary(spec, rep, u)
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
        sigma0, binding0, _ = start_boundary(spec, rep, u)
        b_rest = float(acceleration_reserve_detail(spec, np.zeros(3), u)[0])
        outside = outside_reason(spec, rep, u, b, b_rest)
        if outside:
            results.append(
                CaseResult(case, b, binding, wheel, math.nan, RunOutcome(), RunOutcome(), sigma0, binding0, outside)
            )
            continue
        expected = (only,) if only is not None else exceeded_kinds(spec, rep, u, T, b, binding)
        lift = lifting_wheel(spec, rep, u) if "tipover" in exceeded_kinds(spec, rep, u, T, b, binding, 1 + TIE) else -1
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
