"""What the substep kernels read besides the loops themselves: their precomputed state and cached solves.

:class:`SubstepState` is the base of :class:`kiwi_env.substeps.SubstepKernels`
(and so of :class:`kiwi_env.sim.Simulator`): it declares the plain floats and
tuples ``Simulator._prepare`` and ``reset`` set for the kernels, and holds the
two helpers they call outside the all-rolling fast path: ``_solver``, the
inverse of one substep's impulse system per combination of wheel modes
(built once with numpy and cached), and ``_grip``, the friction scale of the
grip patches under each wheel.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import numpy as np
import pymunk

_cp = pymunk.cp  # pymunk's raw Chipmunk functions (no Vec2d wrapper per call), as in the kernels


#: Mode solves by the numbers that define them: every simulator of one robot and drive shares them.
_SOLVES: dict[tuple, dict[tuple, tuple[tuple[float, ...], ...]]] = {}
#: The most robots and drives whose solves a process keeps (the oldest go first; a sweep of random robots).
_SOLVES_KEPT = 64


def shared_solves(sim: SubstepState) -> dict[tuple, tuple[tuple[float, ...], ...]]:
    """The mode-solve cache of every simulator whose impulse systems are ``sim``'s (after ``_prepare``).

    :meth:`SubstepState._solver` builds a solve from the chassis mobility, the
    drive directions, the load map, the wheel radius and inertias and the mass;
    simulators that agree on all of them (an env's episodes, a vector of envs,
    a benchmark's workers' episodes) solve each combination of wheel modes once.
    """
    key = (sim._Wrows, sim._A, sim._L, sim._r, sim._spec.mass, sim._j_unsat, sim._jw)
    solves = _SOLVES.get(key)
    if solves is None:
        if len(_SOLVES) >= _SOLVES_KEPT:
            _SOLVES.pop(next(iter(_SOLVES)))
        solves = _SOLVES[key] = {}
    return solves


class SubstepState:
    """Base of :class:`kiwi_env.substeps.SubstepKernels`: the state the kernels read, the mode solves, the grip."""

    _contacts: int
    _touching: bool  # pymunk resolved a contact in the last period
    _peak: tuple[float, ...]
    _kernels: ModuleType | None  # kiwi_env.substeps_numba, or None for the Python loops
    _unrolled: bool
    # The compiled kernels' workspaces, where their inputs and outputs start, their mode-solve table.
    _kf: np.ndarray
    _ki: np.ndarray
    _k_in: int
    _k_out: int
    _k_end: int
    _k_want: int  # where in _ki the search asks for the mode solves it passed over
    _k_keys: np.ndarray
    _k_index: np.ndarray  # the hash that finds a key's slot in _k_keys (substeps_numba.index_insert)
    _k_tab: np.ndarray
    # Everything else the kernels read is precomputed by Simulator._prepare and reset (see there).
    _A: Any
    _Ak: Any
    _Ax: Any
    _Ay: Any
    _G: Any
    _L: Any
    _Nc: Any
    _W: Any
    _Wrows: Any
    _body: Any
    _codes: Any
    _cog: Any
    _dw_prev: Any
    _hit: Any
    _integ: Any
    _inv_I: Any  # noqa: N815 (the yaw inertia I, as in sim.py)
    _inv_m: Any
    _inv_roll: Any
    _j_unsat: Any
    _jw: Any
    _line: Any
    _mu_k: Any
    _mu_s: Any
    _mus_nominal: Any
    _n: Any
    _odo: Any
    _odom: Any
    _patches: Any
    _pos: Any
    _q_last: Any
    _r: Any
    _resolve_consts: Any
    _sat_side: Any
    _set_prev: Any
    _solves: Any
    _space: Any
    _spec: Any
    _w: Any
    _was_sliding: Any
    config: Any

    def _grip(self) -> list[float]:
        """Friction scale per wheel from the grip patches under its contact point."""
        b = self._body._body
        p = _cp.cpBodyGetPosition(b)
        th = _cp.cpBodyGetAngle(b)
        ct, st = math.cos(th), math.sin(th)
        scales = []
        for px, py in self._pos:
            x, y = p.x + ct * px - st * py, p.y + st * px + ct * py
            s = 1.0
            for patch in self._patches:
                if (x - patch.x) ** 2 + (y - patch.y) ** 2 <= patch.radius**2:
                    s = min(s, patch.mu_scale)
            scales.append(s)
        return scales

    def _solver(self, key: tuple) -> tuple[tuple[float, ...], ...]:
        """Inverse of the substep's impulse system for one combination of wheel modes.

        ``key`` = (codes, mus): per wheel 0 = rolling, 1 = rolling with its motor at
        the envelope, 2 / 3 = sliding forward / backward (P = ±μ N dt, N itself
        depending on every P through the chassis' acceleration), 4 = unloaded (P = 0).
        Rolling rows: (W + diag(r²/J_eff)) P = b; the matrix is constant in the body
        frame, so each combination is inverted once and cached.
        """
        hit = self._solves.get(key)
        if hit is not None:
            return hit
        codes, mus = key
        n, r2, m = self._n, self._r**2, self._spec.mass
        A = np.array(self._A)  # (n, 3)
        L = np.array(self._L)  # (n, 2)
        M = np.zeros((n, n))
        for i, code in enumerate(codes):
            if code <= 1:
                M[i] = self._W[i]
                M[i, i] += r2 / (self._j_unsat if code == 0 else self._jw)
            elif code <= 3:
                sign = 1.0 if code == 2 else -1.0
                M[i] = -sign * mus[i] * (L[i] @ A[:, :2].T) / m
                M[i, i] += 1.0
            else:
                M[i, i] = 1.0
        inv = np.linalg.inv(M)
        entry = tuple(tuple(float(v) for v in row) for row in inv)
        self._solves[key] = entry
        return entry
