"""Compiled kernels (numba) of the state estimator's step for one robot.

The specification is :class:`shields.estimator.StateEstimator`'s numpy code
(``_predict_reference`` and ``_commit_reference``, any leading axes): the
kernels here run its floats in its order, wheel by wheel, so the prediction
and the state they leave behind agree bit for bit
(``tests/shields/test_estimator_kernels.py``). Where numpy has a rule of its
own the kernels follow it: ``np.sign`` gives +0.0 for either zero and NaN
for NaN; ``np.maximum(x, 0.0)`` keeps a NaN and returns its second operand
(+0.0) on a tie; the twist of the wheel speeds is
:func:`kiwi_model.mechanics.twist_from_wheel_speeds` (the speeds times r
first, then the pseudo-inverse's columns added left to right, as
:func:`kiwi_model.mechanics.matvec` does).

The kernels update the estimator's arrays in place (its tracking error, its
last setpoints and the ring of setpoints in flight), which no one else
holds. They compile nothing of :mod:`shields.sigma_numba`, so their cache
depends on this file alone. This module imports numba: the estimator
imports it on first use when :func:`shields.numba_dispatch.compiled_kernels`
allows it.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["commit_one", "predict_one"]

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
def predict_one(
    z: np.ndarray,
    last: np.ndarray,
    err: np.ndarray,
    ring: np.ndarray,
    head: int,
    gain: float,
    band: float,
    pinv: np.ndarray,
    r: float,
    w: np.ndarray,
    q: np.ndarray,
) -> bool:
    """StateEstimator.predict for one robot whose state is set: the wheel speeds into ``w`` (n,), the twist into ``q``.

    Args:
        z: this period's encoder reading (n,) [rad/s].
        last: the newest setpoints sent (n,).
        err: the estimated tracking error (n,), updated in place (not in open loop).
        ring: the setpoints in flight (d + 1, n); row ``head`` is the one the reading reflects.
        head: that row's index.
        gain: the correction gain K (0: open loop).
        band: the deadband [rad/s] (0: none).
        pinv: the Jacobian's pseudo-inverse (3, n).
        r: the wheel radius [m].
        w: out, the predicted wheel speeds (n,).
        q: out, their twist (3,).

    Returns:
        False, with nothing written, when the reading is not finite (the caller passes it through).
    """
    n = z.shape[0]
    if not _all_finite(z):
        return False
    if gain == 0.0:
        for i in range(n):
            w[i] = last[i] + 0.0
    else:
        for i in range(n):
            e = err[i] + gain * ((z[i] - ring[head, i]) - err[i])
            err[i] = e
            w[i] = last[i] + (e if band == 0.0 else _beyond(e, band))
    for j in range(3):
        acc = (w[0] * r) * pinv[j, 0]
        for k in range(1, n):
            acc = acc + (w[k] * r) * pinv[j, k]
        q[j] = acc
    return True


@jit
def commit_one(u: np.ndarray, last: np.ndarray, ring: np.ndarray, head: int) -> bool:
    """StateEstimator.commit for one robot whose state is set: ``u`` (n,) becomes the newest setpoint.

    Writes it into ``last`` and into ring row ``head`` (the oldest, which the
    next reading no longer reflects). Returns False, with nothing written, when
    ``u`` is not finite; the caller moves ``head`` on otherwise.
    """
    if not _all_finite(u):
        return False
    for i in range(u.shape[0]):
        last[i] = u[i]
        ring[head, i] = u[i]
    return True
