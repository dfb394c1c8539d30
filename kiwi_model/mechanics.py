"""Kinematics and quasi-static dynamics of an omniwheel base (pure numpy).

The one home of MODEL.md's formulas. Every function takes a single state of
shape ``(3,)`` or a batch ``(N, 3)`` (any leading axes broadcast), with

* ``q = (v_x, v_y, ω)``: the twist of the body origin O, in body coordinates
  [m/s, m/s, rad/s];
* ``xi = (v̇_x, v̇_y, α)``: the time derivative of the twist's body components
  [m/s^2, m/s^2, rad/s^2].

Forces, loads and torques are affine in a scale ``t`` applied to ``xi``:
``X(t) = X0 + t X1`` (:func:`affine_terms`); the acceleration reserve σ is
built on that decomposition, and the plain functions below are ``t = 1``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kiwi_model.spec import RobotSpec

__all__ = [
    "AffineTerms",
    "LinearMaps",
    "affine_terms",
    "cog_acceleration",
    "linear_maps",
    "matvec",
    "mobility",
    "reflected_inertia",
    "roller_drag_accel",
    "roller_drag_share",
    "roller_drag_wrench",
    "roller_map",
    "torque_bounds",
    "twist_from_wheel_speeds",
    "velocity_accel",
    "wheel_forces",
    "wheel_loads",
    "wheel_speeds",
    "wheel_torques",
]


def matvec(mat: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x @ mat.T`` over any leading axes, summed in a fixed order.

    BLAS picks different kernels for one row and for many, which changes the
    last bits; summing the (at most three) columns explicitly keeps a batch
    bit-identical to the same states taken one at a time.
    """
    x = np.asarray(x, dtype=float)
    out = x[..., 0, None] * mat[:, 0]
    for k in range(1, mat.shape[1]):
        out = out + x[..., k, None] * mat[:, k]
    return out


def wheel_speeds(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """Wheel angular speeds ω_i = J_i q / r [rad/s], shape (..., n)."""
    return matvec(spec.jacobian, q) / spec.wheel_radius


def twist_from_wheel_speeds(spec: RobotSpec, w: np.ndarray) -> np.ndarray:
    """Twist from wheel speeds (least squares for n > 3), shape (..., 3)."""
    return matvec(spec.jacobian_pinv, np.asarray(w, dtype=float) * spec.wheel_radius)


def velocity_accel(spec: RobotSpec, q: np.ndarray) -> np.ndarray:
    """The velocity part a0 of the CoG acceleration, (..., 2) [m/s^2].

    a = (v̇_x − ω v_y, v̇_y + ω v_x) + α ẑ × c − ω² c = a0(q) + S ξ, with
    a0 = (−ω v_y − ω² c_x, ω v_x − ω² c_y) and S = [[1, 0, −c_y], [0, 1, c_x]].
    """
    q = np.asarray(q, dtype=float)
    cx, cy = spec.cog
    vx, vy, w = q[..., 0], q[..., 1], q[..., 2]
    return np.stack([-w * vy - w * w * cx, w * vx - w * w * cy], axis=-1)


def cog_acceleration(spec: RobotSpec, q: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Inertial acceleration of the CoG in body coordinates [m/s^2], shape (..., 2)."""
    return velocity_accel(spec, q) + matvec(linear_maps(spec).accel_xi, xi)


class LinearMaps(NamedTuple):
    """The model's linear pieces for one spec, built once and cached on it.

    With a0 = :func:`velocity_accel` and ξ the body acceleration:
    F = force_a0 a0 + force_xi ξ,  N = load_const + load_a0 a0 + load_xi ξ,
    τ = r F + J_w J ξ / r = torque_a0 a0 + torque_xi ξ.

    Attributes:
        accel_xi: S, (2, 3): the ξ part of the CoG acceleration.
        force_a0: (n, 2) [N per m/s^2].
        force_xi: (n, 3).
        load_const: (n,) [N], the static loads.
        load_a0: (n, 2).
        load_xi: (n, 3).
        torque_a0: (n, 2) [N m per m/s^2].
        torque_xi: (n, 3).
    """

    accel_xi: np.ndarray
    force_a0: np.ndarray
    force_xi: np.ndarray
    load_const: np.ndarray
    load_a0: np.ndarray
    load_xi: np.ndarray
    torque_a0: np.ndarray
    torque_xi: np.ndarray


def _build_maps(spec: RobotSpec) -> LinearMaps:
    m, h, r = spec.mass, spec.cog_height, spec.wheel_radius
    cx, cy = spec.cog
    accel_xi = np.array([[1.0, 0.0, -cy], [0.0, 1.0, cx]])
    # F solves A F = (m a_x, m a_y, I_z α): minimum norm via the pseudo-inverse.
    pf = spec.force_pinv
    force_a0 = m * pf[:, :2]
    force_xi = pf @ np.vstack([m * accel_xi, [0.0, 0.0, spec.yaw_inertia]])
    # N solves B N = (m g, −h m a_x, −h m a_y).
    pl = spec.load_pinv
    load_const = pl[:, 0] * spec.weight
    load_a0 = -h * m * pl[:, 1:]
    load_xi = load_a0 @ accel_xi
    torque_a0 = r * force_a0
    torque_xi = r * force_xi + spec.wheel_inertia * spec.jacobian / r
    return LinearMaps(accel_xi, force_a0, force_xi, load_const, load_a0, load_xi, torque_a0, torque_xi)


def linear_maps(spec: RobotSpec) -> LinearMaps:
    """The cached :class:`LinearMaps` of ``spec`` (computed on first use)."""
    maps = spec.__dict__.get("_linear_maps")
    if maps is None:
        maps = _build_maps(spec)
        # The spec is frozen; the cache is derived data, so bypassing is safe.
        object.__setattr__(spec, "_linear_maps", maps)
    return maps


class AffineTerms(NamedTuple):
    """Forces, loads and torques as X0 + t X1 for a scale t on ξ, each (..., n).

    Attributes:
        force0, force1: traction forces F_i along d_i [N].
        load0, load1: normal loads N_i [N].
        torque0, torque1: wheel-shaft torques τ_i [N m].
    """

    force0: np.ndarray
    force1: np.ndarray
    load0: np.ndarray
    load1: np.ndarray
    torque0: np.ndarray
    torque1: np.ndarray


def affine_terms(spec: RobotSpec, q: np.ndarray, xi: np.ndarray) -> AffineTerms:
    """Split F, N and τ into a velocity-dependent part and a part linear in ξ.

    F solves Σ F_i d_i = m a, Σ ((p_i − c) × d_i) F_i = I_z α (minimum norm for
    n > 3); N solves Σ N_i = m g, Σ N_i (x_i − c_x) = −h m a_x,
    Σ N_i (y_i − c_y) = −h m a_y; τ_i = r F_i + J_w J_i ξ / r.
    """
    mp = linear_maps(spec)
    a0 = velocity_accel(spec, q)
    xi = np.asarray(xi, dtype=float)
    return AffineTerms(
        matvec(mp.force_a0, a0),
        matvec(mp.force_xi, xi),
        mp.load_const + matvec(mp.load_a0, a0),
        matvec(mp.load_xi, xi),
        matvec(mp.torque_a0, a0),
        matvec(mp.torque_xi, xi),
    )


def wheel_forces(spec: RobotSpec, q: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Traction forces F_i along d_i needed for (q, ξ) [N], shape (..., n)."""
    t = affine_terms(spec, q, xi)
    return t.force0 + t.force1


def wheel_loads(spec: RobotSpec, q: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Quasi-static normal loads N_i with load transfer [N], shape (..., n)."""
    t = affine_terms(spec, q, xi)
    return t.load0 + t.load1


def wheel_torques(spec: RobotSpec, q: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Wheel-shaft torques τ_i = r F_i + J_w ω̇_i [N m], shape (..., n)."""
    t = affine_terms(spec, q, xi)
    return t.torque0 + t.torque1


def torque_bounds(spec: RobotSpec, w: np.ndarray, k_tau: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Motor envelope (τ_lo, τ_hi) at wheel speeds ``w`` [N m], each (..., n).

    The motoring side follows the torque–speed line, the braking side only the
    current limit: for ω ≥ 0, τ_hi = min(τ_p, τ_s (1 − ω/Ω_0)), τ_lo = −τ_p;
    mirrored for ω < 0. ``k_tau`` scales both (a shield margin).
    """
    mot = spec.motor
    w = np.asarray(w, dtype=float)
    line = np.minimum(mot.peak_torque, mot.stall_torque * (1.0 - np.abs(w) / mot.no_load_speed))
    positive = w >= 0
    hi = np.where(positive, line, mot.peak_torque) * k_tau
    lo = np.where(positive, -mot.peak_torque, -line) * k_tau
    return lo, hi


def mobility(spec: RobotSpec) -> np.ndarray:
    """W = Aᵀ M⁻¹ A, shape (n, n): the change of every contact's speed along d_i per unit traction impulse.

    A is the force matrix and M = diag(m, m, I_z), so this is the chassis'
    side of the contact problem (the simulator solves its impulses through it).
    """
    inv_m, inv_i = 1.0 / spec.mass, 1.0 / spec.yaw_inertia
    A = spec.force_matrix
    return A.T @ np.diag([inv_m, inv_m, inv_i]) @ A


def reflected_inertia(spec: RobotSpec) -> float:
    """The largest inertia a wheel drive sees when the robot moves rigidly [kg m²].

    Rigid motions need wheel torques τ = (J_w I + r² W⁺) ω̇ with W the
    :func:`mobility` (the minimum-norm forces of MODEL.md), so the modes'
    inertias are J_w + r² / μ_k over W's non-zero eigenvalues μ_k (W's null
    space, n > 3, moves no chassis). The largest is the slowest mode: a PI
    drive with proportional gain Kp follows it with a lag of about J_eff / Kp.
    """
    eig = np.linalg.eigvalsh(mobility(spec))
    mu_min = float(np.min(eig[eig > 1e-9 * eig.max()]))
    return spec.wheel_inertia + spec.wheel_radius**2 / mu_min


def roller_map(spec: RobotSpec) -> np.ndarray:
    """B, shape (n, 3): each contact's ground speed across its roller axis per unit CoG velocity (v_G, ω).

    Row i is (e_i, (p_i − c) × e_i) with e_i = ẑ × d_i the roller axis (MODEL.md:
    across it the wheel rolls freely; the simulator adds a small viscous drag).
    """
    rel = spec.positions - np.asarray(spec.cog)
    d = spec.directions
    e = np.column_stack([-d[:, 1], d[:, 0]])  # ẑ × d_i: the roller axis
    return np.column_stack([e[:, 0], e[:, 1], rel[:, 0] * e[:, 1] - rel[:, 1] * e[:, 0]])


def roller_drag_wrench(spec: RobotSpec, damping: float) -> np.ndarray:
    """M, shape (3, 3): the rollers' drag on the chassis (force in body axes, moment about the CoG) = M q.

    Each roller resists with −c v⊥,i e_i, v⊥,i = B_i (v_G, ω) (:func:`roller_map`) and
    (v_G, ω) = S q the CoG's velocity (S: the kinematics of a = a0 + S ξ, one row more),
    so M = −c Bᵀ B S.
    """
    b = roller_map(spec)
    s = np.vstack([linear_maps(spec).accel_xi, [0.0, 0.0, 1.0]])  # the twist at O to the CoG's velocity
    return -damping * (b.T @ b) @ s


def roller_drag_share(spec: RobotSpec, damping: float) -> np.ndarray:
    """D, shape (n, 3): the traction each wheel adds to balance the rollers' drag at twist q, F_drag = D q [N].

    The traction forces that give the planned m a and I_z α besides the drag's
    wrench M q (:func:`roller_drag_wrench`) are A⁺ (m a, I_z α) + D q with
    D = −A⁺ M (A⁺ the minimum-norm solver, as for the model's forces). The normal
    loads do not change: the drag acts at the floor, as the traction does, and
    the load transfer follows the chassis' acceleration.
    """
    return spec.force_pinv @ -roller_drag_wrench(spec, damping)


def roller_drag_accel(spec: RobotSpec, damping: float) -> np.ndarray:
    """K, shape (3, 3): the body acceleration the rollers' drag alone gives the chassis at twist q, besides −a0(q).

    With no traction the chassis feels only the drag's wrench W = M q: a = W_xy / m
    and α = W_z / I_z at the CoG, so ξ = (a + α (c_y, −c_x), α) − (a0(q), 0)
    (MODEL.md's a = a0 + S ξ).
    """
    w = roller_drag_wrench(spec, damping)
    cx, cy = spec.cog
    m, i_z = spec.mass, spec.yaw_inertia
    t = np.array([[1.0 / m, 0.0, cy / i_z], [0.0, 1.0 / m, -cx / i_z], [0.0, 0.0, 1.0 / i_z]])
    return t @ w
