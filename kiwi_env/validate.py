"""Validate the simulator against the model's acceleration reserve σ (and a few other truths).

For a robot, from rest and from a 1 m/s cruise, in 24 directions of (v̇_x, v̇_y)
and a few with α: every control step, command k × the boundary acceleration b of
the *current* state in that direction (σ from
:func:`shields.reserve.acceleration_reserve_detail` at the simulator's twist and
wheel speeds; next setpoints ω_set = J (q + T k b u) / r) for 0.5 s or until the
speed limit (λ < 1) or the boundary's collapse (b < 0.1 b at the start). b is the boundary over the whole coming step,
b = min(σ(q), σ(q + T b u)) (:func:`step_boundary`): σ(q) alone freezes the
torque–speed line and ω × v for 20 ms, and where they move more than 5% in that
time 0.95 σ(q) is not inside the limits for the whole step. Then

* k = 0.95: no wheel slides, the robot does not tip, and the measured
  acceleration is within 5% of the command in every step;
* k = 1.10: the binding constraint that σ named happens (slip: a wheel slides;
  tipover: the robot tips; torque: a motor saturates and the measured
  acceleration misses the command by more than 5%);
* the measured onset: the smallest k at which that event happens (bisection),
  reported as a ratio to the prediction (1.00 = the model's boundary exactly).

Also: feasible twists are tracked in steady state within 1%; halving the substep
moves the final pose of a 3 s manoeuvre by less than 1 cm; the raw robot
(NoShield) on a full-speed step slips, and its odometry drifts.

Run ``python -m kiwi_env.validate --robot kiwi_tall [--out DIR] [--quick]``; the exit
status is non-zero if any check fails. The accelerations are compared in the
norm of (v̇_x, v̇_y, L α), L the mean wheel distance, so α weighs like a rim
acceleration.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kiwi_env import mechanics
from kiwi_env.sim import SimConfig, Simulator, StepReport
from kiwi_env.spec import RobotSpec, load_robot
from shields.base import BINDING_NAMES
from shields.reserve import Margins, ReserveShield, acceleration_reserve_detail, velocity_reserve

__all__ = [
    "AccelCase",
    "CaseResult",
    "check_noshield",
    "check_substep",
    "check_tracking",
    "directions",
    "main",
    "run_accel",
    "validate_accel",
]

K_SAFE, K_OVER = 0.95, 1.10
ACCEL_TOL = 0.05
CRUISE = (1.0, 0.0, 0.0)
MANOEUVRE_MARGINS = Margins(0.9, 0.9, 0.9)
# A run also ends when the boundary has shrunk below this fraction of its first
# value: e.g. spinning up while cruising, ω v_x alone approaches the grip limit
# and σ decays geometrically toward 0, where "within 5% of the command" loses
# meaning (the absolute error stays, the command vanishes).
COLLAPSE = 0.1


@dataclass(frozen=True)
class AccelCase:
    """One validation run: a start twist and a unit direction of ξ (in the weighted norm)."""

    start: str  # "rest" or "cruise"
    q0: tuple[float, float, float]
    direction: tuple[float, float, float]
    label: str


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

    def event(self, binding: str) -> bool:
        """Did the constraint named ``binding`` happen (for the onset search)?"""
        if binding == "slip":
            return self.slid
        if binding == "tipover":
            return self.tipped
        return self.saturated

    def happened(self, binding: str) -> bool:
        """The k = 1.10 criterion: slip slid, tipover tipped, torque saturated and missed the command.

        A torque-bound command the motors cannot follow is missed by more than the
        5% the 0.95 case allows (short along the command, and off to the side
        where only some motors saturate).
        """
        if binding == "torque":
            return self.saturated and self.max_err > ACCEL_TOL
        return self.event(binding)


@dataclass(frozen=True)
class CaseResult:
    """A case's prediction and what the simulator did."""

    case: AccelCase
    sigma: float  # boundary magnitude at the start state, in the weighted norm
    binding: str
    wheel: int
    onset: float  # measured onset k (nan if not bracketed)
    safe: RunOutcome
    over: RunOutcome

    @property
    def safe_ok(self) -> bool:
        """k = 0.95 held: no slip, no tipover, accel within 5%."""
        s = self.safe
        return not s.slid and not s.tipped and s.max_err <= ACCEL_TOL

    @property
    def over_ok(self) -> bool:
        """k = 1.10 made the named constraint happen."""
        return self.over.happened(self.binding)

    @property
    def passed(self) -> bool:
        """Both ends of the bracket."""
        return self.safe_ok and self.over_ok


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


def _boundary(spec: RobotSpec, rep: StepReport, u: np.ndarray) -> tuple[float, str, int]:
    sigma, binding, wheel, _ = acceleration_reserve_detail(spec, rep.twist, u, wheel_speeds=rep.wheel_speeds)
    return float(sigma), BINDING_NAMES[int(binding)], int(wheel)


def step_boundary(spec: RobotSpec, rep: StepReport, u: np.ndarray, T: float) -> tuple[float, str]:
    """The boundary b that holds over the whole coming step: b = min(σ(q), σ(q + T b u)).

    σ at the start alone freezes the velocity-dependent limits (the torque–speed
    line, ω × v) for the period; where they move by more than the 5% margin
    within 20 ms, 0.95 × σ(start) is not inside the boundary for the whole step.
    The fixed point is found by bisection (σ at the end falls as b grows).
    """
    sigma, binding, _ = _boundary(spec, rep, u)
    if not math.isfinite(sigma):
        return sigma, binding

    def at_end(b: float) -> tuple[float, str]:
        q_end = rep.twist + T * b * u
        s, k, _w, _ = acceleration_reserve_detail(spec, q_end, u, wheel_speeds=mechanics.wheel_speeds(spec, q_end))
        return float(s), BINDING_NAMES[int(k)]

    s_end, b_end = at_end(sigma)
    if s_end >= sigma:
        return sigma, binding
    lo, hi = 0.0, sigma
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        s_mid, b_mid = at_end(mid)
        if s_mid >= mid:
            lo, b_end = mid, b_mid
        else:
            hi = mid
    return lo, b_end


def run_accel(
    sim: Simulator,
    q0: Sequence[float],
    u: np.ndarray,
    k: float,
    duration: float = 0.5,
    stop_on: str | None = None,
    in_step: bool = True,
    model: RobotSpec | None = None,
) -> RunOutcome:
    """Command k × the current boundary in direction ``u`` every step; see the module doc.

    Args:
        sim: the simulator (reset here).
        q0: start twist.
        u: unit direction of ξ.
        k: multiple of the boundary to command.
        duration: run length [s] (it ends earlier at the speed limit).
        stop_on: stop as soon as this binding's event happens (for the onset search).
        in_step: use :func:`step_boundary` (the boundary over the whole step) rather
            than σ at the step's start.
        model: the spec σ is computed from (default: the simulated robot).
    """
    spec = model or sim.spec
    wt = _weights(spec)
    T = sim.config.control_dt
    rep = sim.reset(twist=q0)
    out = RunOutcome()
    first = None
    for _ in range(round(duration / T)):
        if in_step:
            sigma, binding = step_boundary(spec, rep, u, T)
        else:
            sigma, binding, _w = _boundary(spec, rep, u)
        first = sigma if first is None else first
        if not math.isfinite(sigma) or sigma < COLLAPSE * first:
            break  # the boundary has collapsed: the state is at the edge of its feasible set
        xi_c = k * sigma * u
        q_next = rep.twist + T * xi_c
        if float(velocity_reserve(spec, q_next)) < 1.0:
            break  # the speed limit: the acceleration boundary no longer applies
        rep = sim.step(mechanics.wheel_speeds(spec, q_next))
        out.steps += 1
        out.bindings.add(binding)
        out.slid |= bool(rep.sliding.any())
        out.tipped |= bool(rep.tipped)
        out.saturated |= bool(rep.saturated.any())
        cmd = xi_c * wt
        meas = rep.accel * wt
        denom = float(cmd @ cmd)
        if denom > 0:
            out.max_err = max(out.max_err, float(np.linalg.norm(meas - cmd)) / math.sqrt(denom))
            out.min_ratio = min(out.min_ratio, float(meas @ cmd) / denom)
        if stop_on is not None and out.event(stop_on):
            break
    return out


def _onset(sim: Simulator, q0: Sequence[float], u: np.ndarray, binding: str, iters: int) -> float:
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


def validate_accel(
    spec: RobotSpec,
    config: SimConfig | None = None,
    n_planar: int = 24,
    alpha: bool = True,
    onset_iters: int = 7,
    progress: bool = True,
) -> list[CaseResult]:
    """Run the 0.95 / 1.10 bracket and the onset search for every case (model-matching sim by default)."""
    from tqdm import tqdm

    config = config or SimConfig(model_matching=True)
    sim = Simulator(spec, config)
    cases = [
        AccelCase(start, q0, tuple(u), label)
        for start, q0 in (("rest", (0.0, 0.0, 0.0)), ("cruise", CRUISE))
        for label, u in directions(spec, n_planar, alpha)
    ]
    results = []
    for case in tqdm(cases, desc=f"validate {spec.name}", disable=not progress, leave=False):
        u = np.array(case.direction)
        rep = sim.reset(twist=case.q0)
        sigma, binding, wheel = _boundary(spec, rep, u)
        safe = run_accel(sim, case.q0, u, K_SAFE)
        over = run_accel(sim, case.q0, u, K_OVER)
        onset = _onset(sim, case.q0, u, binding, onset_iters) if onset_iters else math.nan
        results.append(CaseResult(case, sigma, binding, wheel, onset, safe, over))
    return results


def tipover_variant(spec: RobotSpec, factors: Sequence[float] = (1.1, 1.25, 1.5, 2.0)) -> RobotSpec | None:
    """The robot with its CoG raised (first factor that makes tipover bind at rest toward wheel 0).

    Neither preset tips before it slips at rest, so the tipover branch of the
    bracket is exercised on this variant.
    """
    x = np.array([1.0, 0.0, 0.0])
    for f in factors:
        variant = dataclasses.replace(spec, cog_height=spec.cog_height * f, name=f"{spec.name}_h×{f:g}")
        _, binding, _, _ = acceleration_reserve_detail(variant, np.zeros(3), x)
        if BINDING_NAMES[int(binding)] == "tipover":
            return variant
    return None


def check_tracking(
    spec: RobotSpec, config: SimConfig | None = None, twists: Sequence[Sequence[float]] | None = None
) -> list[tuple[np.ndarray, float]]:
    """Drive to feasible twists through the reserve shield and hold them 2 s; (twist, relative error) each.

    The error is measured in the weighted norm at the end (steady state), realistic sim by default.
    """
    config = config or SimConfig()
    sim = Simulator(spec, config)
    shield = ReserveShield(spec)
    wt = _weights(spec)
    if twists is None:
        twists = [(1.0, 0.0, 0.0), (0.0, -0.8, 0.0), (0.5, 0.5, 1.0), (0.0, 0.0, 3.0), (-0.6, 0.3, -1.5)]
    out = []
    for q in twists:
        target = np.array(q, dtype=float)
        lam = float(velocity_reserve(spec, target))
        target = target * min(1.0, 0.9 * lam)  # strictly feasible
        rep = sim.reset()
        for _ in range(round(2.0 / config.control_dt)):
            res = shield.filter(rep.twist, rep.wheel_speeds, target, config.control_dt)
            rep = sim.step(res.wheel_setpoints)
        err = float(np.linalg.norm((rep.twist - target) * wt) / np.linalg.norm(target * wt))
        out.append((target, err))
    return out


def manoeuvre(
    spec: RobotSpec, config: SimConfig, duration: float = 3.0, margins: Margins | None = MANOEUVRE_MARGINS
) -> tuple[StepReport, list[StepReport]]:
    """A 3 s shielded manoeuvre (forward, sideways arc, reverse turn); returns (final, all reports).

    The shield keeps a 10% margin by default: right at the boundary the wheels
    slide on and off, and where a slide starts is not a smooth function of dt.
    """
    sim = Simulator(spec, config)
    shield = ReserveShield(spec, margins)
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


def format_table(results: Sequence[CaseResult]) -> str:
    """The per-direction table."""
    head = (
        f"{'start':7s} {'dir':>8s} {'σ [m/s²]':>9s} {'binding':>8s} {'wheel':>5s} {'onset':>6s} "
        f"{'err@0.95':>8s} {'@1.10':>14s} {'result':>6s}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        over = r.over
        if r.binding == "torque":
            seen = f"sat, err {over.max_err:.2f}" if over.saturated else f"err {over.max_err:.2f}"
        elif r.binding == "tipover":
            seen = "tipped" if over.tipped else "no tip"
        else:
            seen = "slid" if over.slid else "no slip"
        safe_note = "" if not (r.safe.slid or r.safe.tipped) else (" slid" if r.safe.slid else " tip")
        lines.append(
            f"{r.case.start:7s} {r.case.label:>8s} {r.sigma:9.3f} {r.binding:>8s} {r.wheel:5d} {r.onset:6.3f} "
            f"{r.safe.max_err:8.3f}{safe_note:5s} {seen:>9s} {'pass' if r.passed else 'FAIL':>6s}"
        )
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


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status (0 = every check passed)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", action="append", help="robot preset or YAML (repeatable; default kiwi_tall and kiwi)")
    ap.add_argument("--out", type=Path, default=None, help="folder for the polar PNG (default: no plot)")
    ap.add_argument("--quick", action="store_true", help="8 planar directions and coarser onset search")
    ap.add_argument("--realistic", action="store_true", help="validate the realistic sim (mu_k < mu_s, rollers)")
    args = ap.parse_args(argv)
    robots = args.robot or ["kiwi_tall", "kiwi"]
    failures = 0
    for name in robots:
        spec = load_robot(name)
        cfg = SimConfig(model_matching=not args.realistic)
        results = validate_accel(
            spec, cfg, n_planar=8 if args.quick else 24, alpha=True, onset_iters=5 if args.quick else 7
        )
        n_fail = sum(not r.passed for r in results)
        print(f"\n== {spec.name}: acceleration boundary ({'realistic' if args.realistic else 'model-matching'} sim)")
        print(format_table(results))
        onsets = np.array([r.onset for r in results])
        print(
            f"{len(results) - n_fail}/{len(results)} cases pass; onset/prediction: "
            f"min {np.nanmin(onsets):.3f}, median {np.nanmedian(onsets):.3f}, max {np.nanmax(onsets):.3f}"
        )
        failures += n_fail
        tall = tipover_variant(spec)
        if tall is not None:
            tip = [
                r for r in validate_accel(tall, cfg, n_planar=24, alpha=False, progress=False) if r.binding == "tipover"
            ]
            n_tip = sum(not r.passed for r in tip)
            print(f"-- tipover-bound directions of {tall.name} (CoG height {tall.cog_height:.3f} m)")
            print(format_table(tip))
            print(f"{len(tip) - n_tip}/{len(tip)} tipover cases pass")
            failures += n_tip + (not tip)
        track = check_tracking(spec)
        worst = max(e for _, e in track)
        ok = worst <= 0.01
        failures += not ok
        print(f"steady-state tracking (realistic sim, {len(track)} twists): worst error {worst:.2%} {_pf(ok)}")
        dist = check_substep(spec)
        ok = dist < 0.01
        failures += not ok
        print(f"3 s manoeuvre, sim_dt halved: final pose moves {dist * 1000:.2f} mm {_pf(ok)}")
        if spec.name == "kiwi_tall":
            slid, drift = check_noshield(spec)
            ok = slid and drift > 0.02
            failures += not ok
            print(f"NoShield full-speed step: slid={slid}, odometry drift {drift * 100:.1f} cm after 1 s {_pf(ok)}")
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            path = args.out / f"validate_{spec.name}.png"
            plot_polar(results, path, spec.name)
            print(f"polar plot: {path}")
    print(f"\n{'all checks passed' if failures == 0 else f'{failures} check(s) FAILED'}")
    return 0 if failures == 0 else 1


def _pf(ok: bool) -> str:
    return "pass" if ok else "FAIL"


if __name__ == "__main__":
    sys.exit(main())
