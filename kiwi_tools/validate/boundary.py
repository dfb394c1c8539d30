"""The boundary acceleration b a case commands, and what binds it.

σ from :func:`shields.reserve.acceleration_reserve_detail` at the simulator's
twist and wheel speeds; b over the whole coming step (:func:`step_boundary_detail`);
the constraint kinds a multiple of b violates; why a start state is outside
the model. Accelerations are measured in the norm of (v̇_x, v̇_y, L α)
(:func:`norm_weights`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from kiwi_env.sim import StepReport
from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec
from kiwi_tools.validate.results import K_OVER
from shields.base import BINDING_NAMES
from shields.reserve import acceleration_reserve_detail, constraint_labels, constraint_values, tight_scales


class Boundary(NamedTuple):
    """A boundary acceleration in one direction and the limit that sets it (unpacks as (σ, binding, wheel))."""

    sigma: float  # [m/s², weighted norm]; inf when no constraint binds in the direction
    binding: str  # the binding constraint's name in shields.base.BINDING_NAMES ("slip", "tipover", "torque", ...)
    wheel: int  # the wheel whose row binds (-1 when none)


def norm_weights(spec: RobotSpec) -> np.ndarray:
    """The weights (1, 1, L) of the norm of (v̇_x, v̇_y, L α), L the mean wheel distance from the origin [m]."""
    return np.array([1.0, 1.0, float(np.mean(np.hypot(*spec.positions.T)))])


def start_boundary(spec: RobotSpec, rep: StepReport, u: np.ndarray) -> Boundary:
    """σ(q) at the report's twist and wheel speeds, in direction ``u``."""
    sigma, binding, wheel, _ = acceleration_reserve_detail(spec, rep.twist, u, wheel_speeds=rep.wheel_speeds)
    return Boundary(float(sigma), BINDING_NAMES[int(binding)], int(wheel))


def step_boundary_detail(spec: RobotSpec, rep: StepReport, u: np.ndarray, T: float) -> Boundary:
    """The boundary b over the whole coming step and what binds it (``sigma`` is b).

    b = min(σ(q), σ(q + T b u)). σ at the start alone freezes the
    velocity-dependent limits (the torque–speed line, ω × v) for the period;
    where they move by more than the 5% margin within 20 ms, 0.95 × σ(start) is
    not inside the boundary for the whole step. The fixed point is found by
    bisection (σ at the end falls as b grows). The binding and wheel are those
    of whichever end binds: σ(q)'s when the start is the tighter, else σ's at
    the end of the step.
    """
    sigma, binding, wheel = start_boundary(spec, rep, u)
    if not math.isfinite(sigma):
        return Boundary(sigma, binding, wheel)

    def at_end(b: float) -> Boundary:
        q_end = rep.twist + T * b * u
        s, k, w, _ = acceleration_reserve_detail(spec, q_end, u, wheel_speeds=mechanics.wheel_speeds(spec, q_end))
        return Boundary(float(s), BINDING_NAMES[int(k)], int(w))

    s_end, b_end, w_end = at_end(sigma)
    if s_end >= sigma:
        return Boundary(sigma, binding, wheel)
    lo, hi = 0.0, sigma
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        s_mid, b_mid, w_mid = at_end(mid)
        if s_mid >= mid:
            lo, b_end, w_end = mid, b_mid, w_mid
        else:
            hi = mid
    return Boundary(lo, b_end, w_end)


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


def lifting_wheel(spec: RobotSpec, rep: StepReport, u: np.ndarray) -> int:
    """The wheel whose load falls to 0 first along ``u`` (the tipover row with the smallest tight scale)."""
    g0, g1 = constraint_values(spec, rep.twist, u, wheel_speeds=rep.wheel_speeds)
    names, wheels = constraint_labels(spec)
    tip = np.array([n == "tipover" for n in names])
    t = np.where(tip, tight_scales(g0, g1), np.inf)
    return int(wheels[int(np.argmin(t))]) if np.isfinite(t).any() else -1


def outside_reason(spec: RobotSpec, rep: StepReport, u: np.ndarray, b: float, b_rest: float) -> str:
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
