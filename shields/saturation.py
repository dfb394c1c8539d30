"""How the reserve shield saturates a request it cannot meet: along the line (MODEL.md) or per axis.

MODEL.md's step asks for ξ = (q_t − q)/T, reaching the target in one period,
and scales all of it by σ: the twist moves along the straight line from q to
q_t. That is what a planner wants (the robot accelerates in the direction it
was told), and it is the default, ``saturation="line"``.

Under commands that jump every period it has a side effect: q_t − q is
largest on the axes where the robot moves *against* the new target, so a
saturated step spends most of its budget braking, and the twist behaves like
a leaky integrator of the commands (q_{k+1} − q_k = s (q_t − q_k), s ≈ σ).
A per-axis box clips each axis on its own; its twist is a free random walk
and wanders further. ``saturation="axis"`` does what the box does before σ
does what the box cannot: where σ(q, ξ) < 1, each axis of ξ is first clipped
to the largest acceleration that axis alone has at rest (the smaller of its
two directions), and the clipped request is then scaled by σ like any other
(up to the point where an axis would get more than it asked for). It bends
the direction of a planner's acceleration, which costs time-to-goal;
docs/reliability.md has both sides measured.
"""

from __future__ import annotations

import numpy as np

from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec
from shields.constraints import Margins

__all__ = ["SATURATION_MODES", "axis_caps", "axis_saturated_command"]

#: ``line``: MODEL.md's step (the default); ``axis``: each axis clipped to its own reach first.
SATURATION_MODES: tuple[str, ...] = ("line", "axis")


def axis_caps(spec: RobotSpec, margins: Margins) -> np.ndarray:
    """(a_x, a_y, α): the largest acceleration along each body axis alone at rest, the smaller of ± [m/s², rad/s²]."""
    from shields.reserve import acceleration_reserve

    units = np.vstack([np.eye(3), -np.eye(3)])
    sigma = np.asarray(acceleration_reserve(spec, np.zeros((6, 3)), units, margins), dtype=float)
    return np.minimum(sigma[:3], sigma[3:])


def axis_saturated_command(
    spec: RobotSpec, margins: Margins, caps: np.ndarray, q: np.ndarray, command: np.ndarray, dt: float
) -> np.ndarray:
    """The command that makes the reserve step of MODEL.md take the per-axis saturated request.

    Where the line request ξ = (min(1, λ(q_c)) q_c − q)/T is feasible (σ ≥ 1),
    where the clipped request would leave the wheel-speed polytope before σ
    stops it (the top speed binds: the line step is the one that follows the
    polytope toward the target), or where the state or command is not finite,
    the command is returned unchanged.
    Elsewhere ξ_a = clip(ξ, −caps, caps) and the command becomes q + T c ξ_a with
    c = min(max(1, σ(q, ξ_a)), min_i |ξ_i| / |ξ_a,i|, the polytope's reach): the shield then scales
    ξ_a by its own σ and end-of-period checks, so every limit still holds.

    Args:
        spec, margins: the robot and the shield's margins.
        caps: :func:`axis_caps` of them.
        q: planned-from twist, shape (3,) or (B, 3).
        command: commanded twist, same shape.
        dt: control period [s].
    """
    from shields.reserve import acceleration_reserve, velocity_reserve

    q = np.asarray(q, dtype=float)
    command = np.asarray(command, dtype=float)
    one = q.ndim == 1 and command.ndim == 1
    q2, c2 = np.atleast_2d(q), np.atleast_2d(command)
    q2, c2 = np.broadcast_arrays(q2, c2)
    ok = np.isfinite(q2).all(axis=-1) & np.isfinite(c2).all(axis=-1)
    out = c2.copy()
    if not ok.any():
        return out[0] if one else out
    qs, cs = q2[ok], c2[ok]
    lam = np.asarray(velocity_reserve(spec, cs), dtype=float)
    raw = (cs * np.minimum(1.0, lam)[:, None] - qs) / dt
    sigma_raw = np.asarray(acceleration_reserve(spec, qs, raw, margins), dtype=float)
    req = np.clip(raw, -caps, caps)
    sigma_req = np.asarray(acceleration_reserve(spec, qs, req, margins), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        over = np.where(np.abs(req) > 0.0, np.abs(raw) / np.abs(req), np.inf)
    c = np.minimum(np.maximum(1.0, sigma_req), over.min(axis=-1))
    c = np.where(np.isfinite(c), c, 1.0)
    # The shield will apply min(c, σ_req) of the clipped request: where that leaves the speed
    # polytope, the top speed binds, and the line step (along the polytope toward q_t) is kept.
    reach = _polytope_reach(spec, qs, dt * req)
    inside = np.minimum(c, sigma_req) <= reach
    c = np.minimum(c, reach)  # the command itself inside too: the shield's λ would scale it toward rest
    saturated = (sigma_raw < 1.0) & inside
    idx = np.flatnonzero(ok)[saturated]
    out[idx] = qs[saturated] + dt * c[saturated, None] * req[saturated]
    return out[0] if one else out


def _polytope_reach(spec: RobotSpec, q: np.ndarray, step: np.ndarray) -> np.ndarray:
    """The largest c ≥ 0 with q + c step inside the wheel-speed polytope (q inside it), shape (B,).

    The line step stays inside because q and q_t do; the clipped step leaves the
    segment between them (a twist past the polytope would be scaled toward
    rest by the shield's λ, which brakes).
    """
    w_q, w_d = mechanics.wheel_speeds(spec, q), mechanics.wheel_speeds(spec, step)
    top = spec.motor.max_speed
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(w_d > 0.0, (top - w_q) / w_d, np.where(w_d < 0.0, (-top - w_q) / w_d, np.inf))
    return np.maximum(0.0, room.min(axis=-1))
