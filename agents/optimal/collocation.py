"""The time-optimal reference: direct (trapezoidal) collocation with CasADi's ``Opti`` and IPOPT.

Decision variables are the world pose (x, y, θ), the body twist q, the body
acceleration ξ (MODEL.md's: the derivative of the twist's body components) at
K = n_intervals + 1 nodes, and the total time T. Every node satisfies the
wheel-speed limit, no slip with load transfer, no tipover and the motor
torque–speed envelope, all built from :func:`kiwi_env.mechanics.linear_maps`
so there is one source of the physics.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from agents.optimal.straight_line import straight_line_optimal
from agents.optimal.trajectory import DEFAULT_INTERVALS, GoalXY, Trajectory, goal_direction
from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec
from shields.constraints import load_floor
from shields.reserve import Margins

__all__ = ["time_optimal"]

#: heading changes over the move tried as initial guesses [rad]. The straight
#: line is a stationary point by symmetry in many directions, and turning has
#: several local optima (on a kiwi, 30° and 60° apart), so turning is seeded
#: both ways by up to 90° and the fastest successful solve is kept.
_TURN_GUESSES = tuple(math.radians(d) for d in (0.0, 30.0, -30.0, 60.0, -60.0, 90.0, -90.0))


def _initial_guess(
    spec: RobotSpec, goal: np.ndarray, heading: float, n_intervals: int, turn: float
) -> dict[str, np.ndarray]:
    """The straight-line profile on a uniform time grid, turning by ``turn`` with progress."""
    dist = float(np.hypot(*goal))
    ref = straight_line_optimal(spec, goal, heading, ds=dist / 400)
    t = np.linspace(0.0, ref.time, n_intervals + 1)
    s = np.interp(t, ref.t, np.linspace(0.0, dist, len(ref.t)))
    speed = np.interp(t, ref.t, np.hypot(ref.twist[:, 0], ref.twist[:, 1]))
    theta = heading + turn * s / dist
    u = goal / dist
    # Body components of the world velocity speed·u, and θ̇ = turn · ṡ / d.
    vx = speed * (np.cos(theta) * u[0] + np.sin(theta) * u[1])
    vy = speed * (-np.sin(theta) * u[0] + np.cos(theta) * u[1])
    twist = np.column_stack([vx, vy, turn * speed / dist])
    pose = np.column_stack([s * u[0], s * u[1], theta])
    return {"T": np.array(ref.time), "pose": pose, "twist": twist, "accel": np.gradient(twist, t, axis=0)}


def _limit_rows(spec: RobotSpec, Q: Any, Xi: Any, margins: Margins) -> list[Any]:
    """Every limit as an expression that must be <= 0, for nodes in columns.

    Q and Xi are 3×K CasADi expressions. The motor envelope uses both lines
    τ <= τ_s (1 − ω/Ω_0) and −τ <= τ_s (1 + ω/Ω_0) with |τ| <= τ_p: exactly
    :func:`kiwi_env.mechanics.torque_bounds` when τ_s >= τ_p (the far line is
    then above τ_p), and a little conservative on the braking side near ω = 0
    otherwise, where the envelope itself jumps at ω = 0.
    """
    import casadi as ca

    mp = mechanics.linear_maps(spec)
    cx, cy = spec.cog
    vx, vy, w = Q[0, :], Q[1, :], Q[2, :]
    a0 = ca.vertcat(-w * vy - w * w * cx, w * vx - w * w * cy)
    force = ca.DM(mp.force_a0) @ a0 + ca.DM(mp.force_xi) @ Xi
    load = ca.repmat(ca.DM(mp.load_const), 1, Q.shape[1]) + ca.DM(mp.load_a0) @ a0 + ca.DM(mp.load_xi) @ Xi
    torque = ca.DM(mp.torque_a0) @ a0 + ca.DM(mp.torque_xi) @ Xi
    omega = ca.DM(spec.jacobian) @ Q / spec.wheel_radius
    mot = spec.motor
    mu = spec.ground.mu_static * margins.k_mu
    n_min = ca.repmat(ca.DM(load_floor(spec, margins)), 1, Q.shape[1])  # the shield's floor, wheel by wheel
    tau_p, tau_s = mot.peak_torque * margins.k_tau, mot.stall_torque * margins.k_tau
    return [
        force - mu * load,  # no slip, both signs
        -force - mu * load,
        n_min - load,  # no tipover
        torque - tau_p,  # current limit
        -torque - tau_p,
        torque - tau_s * (1.0 - omega / mot.no_load_speed),  # torque–speed line, motoring forward
        -torque - tau_s * (1.0 + omega / mot.no_load_speed),  # motoring backward
        omega - mot.max_speed,  # wheel-speed setpoint
        -omega - mot.max_speed,
    ]


def _body_to_world(pose: Any, twist: Any) -> Any:
    """ẋ_world = R(θ) (v_x, v_y), θ̇ = ω, column-wise."""
    import casadi as ca

    th = pose[2, :]
    vx, vy = twist[0, :], twist[1, :]
    return ca.vertcat(ca.cos(th) * vx - ca.sin(th) * vy, ca.sin(th) * vx + ca.cos(th) * vy, twist[2, :])


class _Problem(NamedTuple):
    """The collocation NLP: CasADi's ``Opti`` and its decision variables."""

    opti: Any
    T: Any  # total time [s]
    X: Any  # world pose at the nodes, 3×K
    Q: Any  # body twist at the nodes, 3×K
    Xi: Any  # body acceleration at the nodes, 3×K


def _build_problem(
    spec: RobotSpec, goal: np.ndarray, start_heading: float, n_intervals: int, margins: Margins
) -> _Problem:
    """Minimum T subject to the trapezoidal dynamics, rest at both ends, and every limit at every node."""
    import casadi as ca

    n_nodes = n_intervals + 1
    opti = ca.Opti()
    T = opti.variable()
    X = opti.variable(3, n_nodes)
    Q = opti.variable(3, n_nodes)
    Xi = opti.variable(3, n_nodes)
    h = T / n_intervals

    opti.minimize(T)
    f = _body_to_world(X, Q)
    opti.subject_to(X[:, 1:] == X[:, :-1] + h / 2 * (f[:, :-1] + f[:, 1:]))
    opti.subject_to(Q[:, 1:] == Q[:, :-1] + h / 2 * (Xi[:, :-1] + Xi[:, 1:]))
    opti.subject_to(X[:, 0] == ca.DM([0.0, 0.0, start_heading]))
    opti.subject_to(X[:2, -1] == ca.DM(goal))
    opti.subject_to(Q[:, 0] == 0)
    opti.subject_to(Q[:, -1] == 0)
    opti.subject_to(T >= 1e-3)
    decisions = ca.veccat(Q, Xi)
    for row in _limit_rows(spec, Q, Xi, margins):
        # With h = 0 the loads are constants (the static ones), which Opti refuses as constraints.
        if ca.depends_on(ca.vec(row), decisions):
            opti.subject_to(ca.vec(row) <= 0)
        elif np.any(np.asarray(ca.evalf(row)) > 0):
            raise ValueError("the robot violates its limits even at rest (static loads below the tipover margin)")
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "max_iter": 3000})
    return _Problem(opti, T, X, Q, Xi)


def _solve_from(problem: _Problem, guess: dict[str, np.ndarray]) -> Trajectory:
    """One IPOPT solve from ``guess``; a failed solve keeps its last iterate and status."""
    opti, T, X, Q, Xi = problem
    opti.set_initial(T, guess["T"])
    opti.set_initial(X, guess["pose"].T)
    opti.set_initial(Q, guess["twist"].T)
    opti.set_initial(Xi, guess["accel"].T)
    try:
        sol = opti.solve()
        value, status = sol.value, sol.stats()["return_status"]
    except RuntimeError:  # IPOPT gave up: keep its last iterate and status
        value, status = opti.debug.value, opti.debug.stats()["return_status"]
    T_opt = float(value(T))
    return Trajectory(
        time=T_opt,
        t=np.linspace(0.0, T_opt, X.shape[1]),
        pose=np.asarray(value(X)).T,
        twist=np.asarray(value(Q)).T,
        accel=np.asarray(value(Xi)).T,
        solver_status=str(status),
        method="collocation",
    )


def time_optimal(
    spec: RobotSpec,
    goal_world_xy: GoalXY,
    start_heading: float = 0.0,
    n_intervals: int = DEFAULT_INTERVALS,
    margins: Margins | None = None,
) -> Trajectory:
    """Minimum-time rest-to-rest move with the path and the final heading free.

    Trapezoidal collocation on a uniform grid of ``n_intervals`` intervals of
    length T / n_intervals; the limits hold at every node. The problem is not
    convex (the heading enters through R(θ) and ω v), so IPOPT starts from the
    fixed-heading straight-line profile and from the same profile turning by
    ±30°, ±60° and ±90° on the way; the fastest successful local optimum is
    returned.

    Args:
        spec: the robot.
        goal_world_xy: goal position in the world frame; the start is the origin [m].
        start_heading: heading θ at the start [rad].
        n_intervals: collocation intervals (K = n_intervals + 1 nodes).
        margins: optional shield margins (default: the exact boundary).

    Returns:
        The :class:`Trajectory`; check :attr:`Trajectory.success`.
    """
    if n_intervals < 2:
        raise ValueError(f"n_intervals must be >= 2, got {n_intervals}")
    goal = np.asarray(goal_world_xy, dtype=float)
    goal_direction(goal, start_heading)  # validates the goal
    problem = _build_problem(spec, goal, start_heading, n_intervals, margins or Margins())
    solves = [
        _solve_from(problem, _initial_guess(spec, goal, start_heading, n_intervals, turn)) for turn in _TURN_GUESSES
    ]
    # Successful first, then fastest; max keeps the first of equals, as the guesses are ordered.
    return max(solves, key=lambda traj: (traj.success, -traj.time))
