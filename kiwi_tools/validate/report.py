"""The text a validation prints: the per-direction table, the verdict lines, one robot's full report."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from kiwi_model import mechanics
from kiwi_model.config import file_label
from kiwi_tools.validate.plots import plot_polar
from kiwi_tools.validate.results import SUBSTEP_TOL, TRACK_TOL, CaseResult, RobotVerdict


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


def _onset_summary(results: Sequence[CaseResult]) -> str:
    onsets = np.array([r.onset for r in results if not r.outside])
    if not np.isfinite(onsets).any():
        return "onset/prediction: not measured"
    return (
        f"onset/prediction: min {np.nanmin(onsets):.3f}, median {np.nanmedian(onsets):.3f}, max {np.nanmax(onsets):.3f}"
    )


def print_robot(v: RobotVerdict, realistic: bool, out: Path | None) -> None:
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
        path = out / f"validate_{file_label(spec.name, 'robot')}.png"  # the name is a label, not a path
        plot_polar(v.results, path, spec.name)
        print(f"polar plot: {path}")


def _pf(ok: bool) -> str:
    return "pass" if ok else "FAIL"
