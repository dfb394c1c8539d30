"""Stopping distance from the acceleration reserve, by direction.

A robot moving at twist q that brakes as hard as its limits allow, along −q
(the twist shrinks, its direction kept), passes through the states u q for u
from 1 down to 0. At each the largest deceleration is σ(u q, −q) |q| (σ of
the braking direction, with the shield's margins), so with ``du/dt = −σ(u q, −q)``:

    time to rest      T(q) = ∫₀¹ du / σ(u q, −q)
    distance to rest  D(q) = |v| ∫₀¹ u du / σ(u q, −q)

(v is q's translation). Both are integrals of one profile, so the braking
distance from βq, any β in [0, 1], is ``|v| ∫₀^β u du / σ(u q, −q)``: one
profile per direction gives the whole curve the stop guard needs. The
integrals are upper Riemann sums on :data:`GRID` steps (σ falls with speed,
so the integrand grows with u and the sums bound the integral from above). A
reaction time adds ``|v| t_r`` (the command delay, the period the command
waits, the drive's lag).

A robot that cannot brake at some u (σ = 0: the state already violates a
limit) gets an infinite distance from there on. On a tall kiwi the braking
reserve differs about twofold between directions, and so do these distances
(``kiwi limits`` plots them around the robot).

The stop guard asks for a profile every control period; it runs compiled
(:mod:`shields.stopping_numba`, the same floats) when numba is there and
``KIWI_KERNELS`` does not ask for the numpy reference here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kiwi_model.spec import RobotSpec
from shields.constraints import Margins
from shields.numba_dispatch import compiled_kernels
from shields.reserve import acceleration_reserve, velocity_reserve

__all__ = ["GRID", "BrakingProfile", "StopEstimate", "braking_profile", "constant_decel_distance", "stopping_distance"]

#: Steps of the braking integrals over u in [0, 1].
GRID = 16

#: The grid u_k of every compiled profile, shared and read-only.
_GRID_U = np.linspace(0.0, 1.0, GRID + 1)
_GRID_U.flags.writeable = False


@dataclass(frozen=True)
class StopEstimate:
    """Distance and time to rest, braking at the reserve along −q.

    Attributes:
        distance: path length of the translation until rest [m] (reaction included).
        time: time until rest [s] (reaction included).
    """

    distance: np.ndarray | float
    time: np.ndarray | float


@dataclass(frozen=True)
class BrakingProfile:
    """The braking integrals of one direction on the grid u_k = k / :data:`GRID`.

    Attributes:
        u: the grid, (GRID + 1,).
        distance: braking distance from u_k q to rest [m], (..., GRID + 1), 0 at u = 0.
        time: braking time from u_k q to rest [s], (..., GRID + 1).
        speed: |v| of q [m/s], (...).
    """

    u: np.ndarray
    distance: np.ndarray
    time: np.ndarray
    speed: np.ndarray


def braking_profile(
    spec: RobotSpec, twist: np.ndarray, margins: Margins | None = None, keep_spin: bool = False
) -> BrakingProfile:
    """Braking distance and time from every u q, u on the grid, to rest (batched over twists).

    With ``keep_spin`` only the translation brakes (states (u v, ω), acceleration
    (−v, 0)) and the robot keeps turning: the stop a guard needs, and often a
    shorter one than braking the spin along with it.
    """
    if not compiled_kernels():
        return _braking_profile_numpy(spec, twist, margins, keep_spin)
    from shields import sigma_numba, stopping_numba

    q = np.asarray(twist, dtype=float)
    if q.shape[-1:] != (3,):
        raise ValueError(f"twist must have shape (3,) or (N, 3), got {q.shape}")
    distance, time = stopping_numba.braking_arrays(sigma_numba.pack(spec, margins), q, keep_spin, GRID)
    return BrakingProfile(_GRID_U, distance, time, np.hypot(q[..., 0], q[..., 1]))


def _braking_profile_numpy(
    spec: RobotSpec, twist: np.ndarray, margins: Margins | None = None, keep_spin: bool = False
) -> BrakingProfile:
    """:func:`braking_profile` in numpy: the specification of the compiled kernel."""
    q = np.asarray(twist, dtype=float)
    u = np.linspace(0.0, 1.0, GRID + 1)
    scale = np.stack([u, u, np.ones_like(u) if keep_spin else u], axis=-1)  # (GRID + 1, 3)
    states = scale * q[..., None, :]  # (..., GRID + 1, 3)
    brake = np.concatenate([-q[..., :2], np.zeros_like(q[..., 2:]) if keep_spin else -q[..., 2:]], axis=-1)
    xi = np.broadcast_to(brake[..., None, :], states.shape)
    sigma = np.asarray(acceleration_reserve(spec, states[..., 1:, :], xi[..., 1:, :], margins), dtype=float)
    with np.errstate(divide="ignore"):
        inv = np.where(sigma > 0, 1.0 / np.where(sigma > 0, sigma, 1.0), np.inf)  # σ = inf (q = 0) gives 0
    du = 1.0 / GRID
    speed = np.hypot(q[..., 0], q[..., 1])
    # Upper sums: each step [u_{k-1}, u_k] at its right end, where the integrand is largest.
    time = np.concatenate([np.zeros((*q.shape[:-1], 1)), np.cumsum(inv * du, axis=-1)], axis=-1)
    dist_steps = u[1:] * inv * du
    dist = np.concatenate([np.zeros((*q.shape[:-1], 1)), np.cumsum(dist_steps, axis=-1)], axis=-1)
    with np.errstate(invalid="ignore"):
        distance = np.where(np.isinf(dist), np.inf, speed[..., None] * dist)
    return BrakingProfile(u, np.where(speed[..., None] > 0, distance, 0.0), time, speed)


def stopping_distance(
    spec: RobotSpec, twist: np.ndarray, margins: Margins | None = None, reaction_time: float = 0.0
) -> StopEstimate:
    """Distance and time to rest from ``twist``, braking at the largest feasible deceleration along −q.

    Args:
        spec: the robot.
        twist: body twist (3,) or (N, 3) [m/s, m/s, rad/s]; a twist past the
            wheel-speed limit is taken at the limit (the drives cannot go faster).
        margins: the shield's margins (default: the exact model boundary).
        reaction_time: time at full speed before braking starts [s].

    Returns:
        :class:`StopEstimate`, scalars for one twist.
    """
    q = np.asarray(twist, dtype=float)
    if q.shape[-1:] != (3,):
        raise ValueError(f"twist must have shape (3,) or (N, 3), got {q.shape}")
    if not (np.isfinite(reaction_time) and reaction_time >= 0):
        raise ValueError(f"reaction_time must be a finite number >= 0 s, got {reaction_time!r}")
    q = q * np.minimum(1.0, np.asarray(velocity_reserve(spec, q)))[..., None]
    prof = braking_profile(spec, q, margins)
    distance = prof.distance[..., -1] + prof.speed * reaction_time
    time = prof.time[..., -1] + reaction_time * (prof.speed > 0)
    if q.ndim == 1:
        return StopEstimate(float(distance), float(time))
    return StopEstimate(distance, time)


def constant_decel_distance(speed: np.ndarray | float, decel: float, reaction_time: float = 0.0) -> np.ndarray:
    """Nav2-style stopping distance with one deceleration for every direction: v t_r + v² / (2 a)."""
    v = np.asarray(speed, dtype=float)
    return v * reaction_time + v * v / (2.0 * decel)
