"""What a validation run produces and the criteria it is judged by.

The cases (:class:`AccelCase`), what one closed-loop run showed
(:class:`RunOutcome`), a case's prediction beside the simulator's behaviour
(:class:`CaseResult`) and everything validated on one robot
(:class:`RobotVerdict`), with the bracket's factors and tolerances.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np

from kiwi_model.spec import RobotSpec

K_SAFE, K_OVER = 0.95, 1.10
ACCEL_TOL = 0.05
TRACK_TOL = 0.01  # steady-state tracking error, relative
SUBSTEP_TOL = 0.01  # [m] final-pose change when sim_dt is halved
# n > 3: the model's forces are the minimum-norm solution; the part of the
# simulator's forces outside it (internal forces, wheels pushing against each
# other) must stay below this fraction of ‖F‖ at k = 0.95.
INTERNAL_FORCE_TOL = 0.05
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
        drives' first-step transient puts on it (halving the drive lag removes
        the slide; the numbers are in docs/simulator.md, "Tipover probes"). Its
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
