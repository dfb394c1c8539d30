"""Compiled kernels (numba) of the state estimator's step and the pipeline's jerk limit, for one robot.

The specification is the numpy code they stand in for (any leading axes):
:class:`shields.estimator.StateEstimator`'s ``_predict_reference``,
``_commit_reference`` and ``_start``, and
:class:`shields.pipeline.EstimatedShield`'s ``_jerk_limited`` and its
applied acceleration. The kernels run its floats in its order, wheel by
wheel (axis by axis), so the predictions, the limited commands and the state
they leave behind agree bit for bit (``tests/shields/test_estimator_kernels.py``).
Where numpy has a rule of its own the kernels follow it: ``np.sign`` gives
+0.0 for either zero and NaN for NaN; ``np.maximum`` and ``np.minimum`` keep
a NaN and return their second operand on a tie; ``np.clip`` is
``minimum(maximum(x, lo), hi)``; the twist of the wheel speeds is
:func:`kiwi_model.mechanics.twist_from_wheel_speeds` (the speeds times r
first, then the pseudo-inverse's columns added left to right, as
:func:`kiwi_model.mechanics.matvec` does).

The kernels update the estimator's state array (its last setpoints, tracking
error and setpoints in flight) and the pipeline's last acceleration in
place; no one else holds them. They compile nothing of
:mod:`shields.sigma_numba` (the jerk limit takes λ as an argument, from
:func:`shields.reserve.reserve_functions`), so their cache depends on this
file alone. This module imports numba: the estimator and the pipeline import
it on first use when :func:`shields.numba_dispatch.compiled_kernels` allows it.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["accel_one", "commit_one", "jerk_one", "predict_one", "start_one"]

#: The compiler settings of the shields' kernels: cached, no GIL, numpy's float division, no fastmath.
jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@jit
def _np_sign(x: float) -> float:
    """np.sign: ±1, +0.0 for either zero, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x if x != x else 0.0


@jit
def _beyond(e: float, band: float) -> float:
    """np.sign(e) * np.maximum(np.abs(e) - band, 0.0): the part of the error ``e`` outside the deadband."""
    a = abs(e) - band
    m = a if a > 0.0 or a != a else 0.0  # np.maximum: NaN kept, the second operand on a tie
    return _np_sign(e) * m


@jit
def _all_finite(x: np.ndarray) -> bool:
    """np.isfinite(x).all() of a vector."""
    s = 0.0
    for i in range(x.shape[0]):
        s += x[i] * 0.0  # NaN for ±inf and NaN, else ±0
    return s == 0.0


@jit
def predict_one(z: np.ndarray, state: np.ndarray, head: int, params: np.ndarray, w: np.ndarray, q: np.ndarray) -> bool:
    """StateEstimator.predict for one robot whose state is set: the wheel speeds into ``w`` (n,), the twist into ``q``.

    Args:
        z: this period's encoder reading (n,) [rad/s].
        state: (2 + d + 1, n): the newest setpoints sent, the tracking error
            (updated in place, but in open loop), then the setpoints in flight.
        head: the row of those that the reading reflects.
        params: the gain K (0: open loop), the deadband [rad/s] (0: none), the
            wheel radius r [m], then the Jacobian's pseudo-inverse (3, n) row by row.
        w: out, the predicted wheel speeds (n,).
        q: out, their twist (3,).

    Returns:
        False, with nothing written, when the reading is not finite (the caller passes it through).
    """
    n = z.shape[0]
    if not _all_finite(z):
        return False
    gain, band, r = params[0], params[1], params[2]
    if gain == 0.0:
        for i in range(n):
            w[i] = state[0, i] + 0.0
    else:
        for i in range(n):
            e = state[1, i] + gain * ((z[i] - state[2 + head, i]) - state[1, i])
            state[1, i] = e
            w[i] = state[0, i] + (e if band == 0.0 else _beyond(e, band))
    for j in range(3):
        row = 3 + j * n
        acc = (w[0] * r) * params[row]
        for k in range(1, n):
            acc = acc + (w[k] * r) * params[row + k]
        q[j] = acc
    return True


@jit
def commit_one(u: np.ndarray, state: np.ndarray, head: int) -> bool:
    """StateEstimator.commit for one robot whose state is set: ``u`` (n,) becomes the newest setpoint.

    Writes it into state row 0 and into the ring's row ``head`` (the oldest,
    which the next reading no longer reflects). Returns False, with nothing
    written, when ``u`` is not finite; the caller moves ``head`` on otherwise.
    """
    if not _all_finite(u):
        return False
    for i in range(u.shape[0]):
        state[0, i] = u[i]
        state[2 + head, i] = u[i]
    return True


@jit
def start_one(u: np.ndarray, state: np.ndarray) -> bool:
    """StateEstimator._start for one robot, in place: the drives hold ``u`` (n,), so does every row in flight.

    Returns False, with nothing written, when ``u`` is not finite (the caller refuses it).
    """
    if not _all_finite(u):
        return False
    for i in range(u.shape[0]):
        state[0, i] = u[i]
        state[1, i] = 0.0
        for k in range(2, state.shape[0]):
            state[k, i] = u[i]
    return True


@jit
def jerk_one(
    q: np.ndarray, c: np.ndarray, lam: float, accel: np.ndarray, limit: np.ndarray, dt: float, out: np.ndarray
) -> bool:
    """EstimatedShield._jerk_limited for one robot: command ``c`` moved within ``limit`` T of ``accel``, into ``out``.

    ``lam`` is λ(c). Returns False, with nothing written, when ``q`` or ``c``
    is not finite (the command then goes on as it is).
    """
    if not (_all_finite(q) and _all_finite(c)):
        return False
    f = 1.0 if lam > 1.0 else lam  # np.minimum(1.0, λ): NaN kept, the second operand on a tie
    for i in range(3):
        x = (c[i] * f - q[i]) / dt - accel[i]
        lo, hi = -limit[i] * dt, limit[i] * dt
        v = x if x > lo or x != x else lo  # np.clip = minimum(maximum(x, lo), hi), NaN kept
        s = v if v < hi or v != v else hi
        out[i] = q[i] + dt * (accel[i] + s)
    return True


@jit
def accel_one(twist: np.ndarray, q: np.ndarray, dt: float, accel: np.ndarray) -> None:
    """The acceleration the shield applied, (twist − q) / T, into ``accel`` (3,)."""
    for i in range(3):
        accel[i] = (twist[i] - q[i]) / dt
