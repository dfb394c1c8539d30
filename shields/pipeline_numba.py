"""One compiled call for the env's shield step: the estimator's prediction, the shield's step, the commit.

:class:`shields.pipeline.EstimatedShield` around a shield makes three compiled
calls a period for one robot (``estimator_numba.predict_one``, the shield's
one-robot kernel, ``estimator_numba.commit_one``), with Python between them
that checks and wraps what each returns. :func:`reserve_step` (a
:class:`shields.reserve.ReserveShield`), :func:`box_step` (a
:class:`shields.constant.ConstantLimitShield`) and :func:`none_step` (a
:class:`shields.constant.NoShield`) make them in one call, the same kernels in
the same order on the same arrays, so the result and the state left behind
are the same floats (``tests/shields/test_pipeline_kernel.py`` compares the
two paths step for step). The specification stays those kernels and, behind
them, their numpy references.

The cached code holds those kernels and :mod:`shields.sigma_numba`'s helpers,
so it records the files' SHA-256 (see :mod:`shields.kernel_files`).
"""

from __future__ import annotations

import numpy as np

from shields.constant_numba import _box_one_kernel, _none_one_kernel
from shields.estimator_numba import commit_one, jit, predict_one
from shields.kernel_files import check_recorded
from shields.reserve_numba import _reserve_one_kernel

__all__ = ["box_step", "none_step", "reserve_step"]

#: SHA-256 of the files whose kernels this module's cached code contains.
ESTIMATOR_NUMBA_SHA256 = "d0acaca2b0c26eeff423a7541b0ca22b282f1420445012cc6e91ff92d6302336"
RESERVE_NUMBA_SHA256 = "fcbc6b048500dbdee2871f9fadf5232330c5e2e86a45902703debe3dfbbb9aaf"
SIGMA_NUMBA_SHA256 = "020c3655bedd5cae713bd0a0491765034c20a16cda93a21158eed51d2a62c51a"
CONSTANT_NUMBA_SHA256 = "25f4febde1c540330ed34bfab8964dd257902f5e00035df36fa9251161e53e33"
for _path, _recorded, _constant in (
    ("shields/estimator_numba.py", ESTIMATOR_NUMBA_SHA256, "ESTIMATOR_NUMBA_SHA256"),
    ("shields/reserve_numba.py", RESERVE_NUMBA_SHA256, "RESERVE_NUMBA_SHA256"),
    ("shields/sigma_numba.py", SIGMA_NUMBA_SHA256, "SIGMA_NUMBA_SHA256"),
    ("shields/constant_numba.py", CONSTANT_NUMBA_SHA256, "CONSTANT_NUMBA_SHA256"),
):
    check_recorded(_recorded, _path, _constant, "shields/pipeline_numba.py")


@jit
def reserve_step(
    z: np.ndarray,
    state: np.ndarray,
    head: int,
    params: np.ndarray,
    tab: np.ndarray,
    model: np.ndarray,
    qc: np.ndarray,
    dt: float,
    hold: bool,
    brake: bool,
    w: np.ndarray,
    q: np.ndarray,
    out: np.ndarray,
) -> tuple[bool, bool, float, float, float, int, int, bool, bool]:
    """Predict from reading ``z``, take the reserve step from the prediction, commit its setpoints.

    Args as ``predict_one`` (``z``, ``state``, ``head``, ``params``, and ``w``,
    ``q`` out) and the reserve kernel (``tab``, ``model``, the command ``qc``,
    ``dt``, ``hold``, ``brake``, and ``out`` out: the next twist, then the
    wheel setpoints).

    Returns:
        (predicted, committed, λ, σ, correction, binding, binding wheel,
        infeasible, intervened). ``predicted`` False: the reading was not
        finite and nothing ran or was written (the caller takes the reference
        path). ``committed`` False: the setpoints were not finite and the
        estimator kept its state; else the caller moves its ring on.
    """
    if not predict_one(z, state, head, params, w, q):
        return False, False, 0.0, 0.0, 0.0, 0, 0, False, False
    lam, sigma, corr, binding, wheel, infeasible, intervened = _reserve_one_kernel(
        tab, model, q, w, qc, dt, hold, brake, out
    )
    committed = commit_one(out[3:], state, head)
    return True, committed, lam, sigma, corr, binding, wheel, infeasible, intervened


@jit
def box_step(
    z: np.ndarray,
    state: np.ndarray,
    head: int,
    params: np.ndarray,
    tab: np.ndarray,
    model: np.ndarray,
    box: np.ndarray,
    qc: np.ndarray,
    dt: float,
    w: np.ndarray,
    q: np.ndarray,
    out: np.ndarray,
) -> tuple[bool, bool, float, float, float, int, int, bool, bool]:
    """:func:`reserve_step` with a constant box's step (``box``: ``constant_numba.box_params``) in the middle."""
    if not predict_one(z, state, head, params, w, q):
        return False, False, 0.0, 0.0, 0.0, 0, 0, False, False
    lam, sigma, corr, binding, wheel, infeasible, intervened = _box_one_kernel(tab, model, box, q, w, qc, dt, out)
    committed = commit_one(out[3:], state, head)
    return True, committed, lam, sigma, corr, binding, wheel, infeasible, intervened


@jit
def none_step(
    z: np.ndarray,
    state: np.ndarray,
    head: int,
    params: np.ndarray,
    tab: np.ndarray,
    model: np.ndarray,
    qc: np.ndarray,
    dt: float,
    w: np.ndarray,
    q: np.ndarray,
    out: np.ndarray,
) -> tuple[bool, bool, float, float, float, int, int, bool, bool]:
    """:func:`reserve_step` with no shield's step (the firmware's wheel clip) in the middle."""
    if not predict_one(z, state, head, params, w, q):
        return False, False, 0.0, 0.0, 0.0, 0, 0, False, False
    lam, sigma, corr, binding, wheel, infeasible, intervened = _none_one_kernel(tab, model, q, w, qc, dt, out)
    committed = commit_one(out[3:], state, head)
    return True, committed, lam, sigma, corr, binding, wheel, infeasible, intervened
