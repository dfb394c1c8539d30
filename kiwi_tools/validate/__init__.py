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

The package, by responsibility: :mod:`~kiwi_tools.validate.probes` (the cases
that drive the simulator, the bracket and the onset search),
:mod:`~kiwi_tools.validate.boundary` (the step boundary b and what binds it),
:mod:`~kiwi_tools.validate.checks` (tracking, substep halving, NoShield),
:mod:`~kiwi_tools.validate.results` (the result types and the tolerances),
:mod:`~kiwi_tools.validate.verdict` (one robot's verdict, the generated robots),
:mod:`~kiwi_tools.validate.report` and :mod:`~kiwi_tools.validate.plots` (the
text and the polar figure) and :mod:`~kiwi_tools.validate.cli` (the command
line). Every public name is re-exported here.
"""

from __future__ import annotations

from kiwi_tools.validate.boundary import Boundary, exceeded_kinds, step_boundary, step_boundary_detail
from kiwi_tools.validate.checks import (
    MANOEUVRE_MARGINS,
    check_noshield,
    check_substep,
    check_tracking,
    manoeuvre,
    manoeuvre_margins,
)
from kiwi_tools.validate.cli import main
from kiwi_tools.validate.plots import plot_polar
from kiwi_tools.validate.probes import (
    COLLAPSE,
    CRUISE,
    CRUISE_FRACTION,
    TIE,
    accel_cases,
    cruise_twist,
    directions,
    run_accel,
    tipover_variant,
    validate_accel,
    validation_config,
    wheel_directions,
)
from kiwi_tools.validate.report import format_table, format_verdict
from kiwi_tools.validate.results import (
    ACCEL_TOL,
    INTERNAL_FORCE_TOL,
    K_OVER,
    K_SAFE,
    LIFT_LOAD,
    SUBSTEP_TOL,
    TRACK_TOL,
    AccelCase,
    CaseResult,
    RobotVerdict,
    RunOutcome,
)
from kiwi_tools.validate.verdict import validate_generated, validate_robot

__all__ = [
    "ACCEL_TOL",
    "COLLAPSE",
    "CRUISE",
    "CRUISE_FRACTION",
    "INTERNAL_FORCE_TOL",
    "K_OVER",
    "K_SAFE",
    "LIFT_LOAD",
    "MANOEUVRE_MARGINS",
    "SUBSTEP_TOL",
    "TIE",
    "TRACK_TOL",
    "AccelCase",
    "Boundary",
    "CaseResult",
    "RobotVerdict",
    "RunOutcome",
    "accel_cases",
    "check_noshield",
    "check_substep",
    "check_tracking",
    "cruise_twist",
    "directions",
    "exceeded_kinds",
    "format_table",
    "format_verdict",
    "main",
    "manoeuvre",
    "manoeuvre_margins",
    "plot_polar",
    "run_accel",
    "step_boundary",
    "step_boundary_detail",
    "tipover_variant",
    "validate_accel",
    "validate_generated",
    "validate_robot",
    "validation_config",
    "wheel_directions",
]
