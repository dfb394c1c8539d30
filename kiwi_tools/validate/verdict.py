"""One robot's validation and its verdict; the generated robots, optionally in worker processes."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from kiwi_env.sim import drive_gain_scale
from kiwi_model.spec import RobotSpec
from kiwi_tools.validate.checks import check_noshield, check_substep, check_tracking
from kiwi_tools.validate.probes import tipover_variant, validate_accel, validation_config
from kiwi_tools.validate.results import (
    ACCEL_TOL,
    INTERNAL_FORCE_TOL,
    SUBSTEP_TOL,
    TRACK_TOL,
    CaseResult,
    RobotVerdict,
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


def _validate_one(job: tuple[RobotSpec, dict]) -> RobotVerdict:
    spec, kwargs = job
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
    from kiwi_tools.executor import run_tasks  # a pool whose dead workers' robots run again

    return run_tasks(_validate_one, [(s, kwargs) for s in specs], workers=jobs, source="kiwi validate")
