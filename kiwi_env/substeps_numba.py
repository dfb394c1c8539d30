"""Compiled twins of the substep loops in :mod:`kiwi_env.substeps` (numba; the ``fast`` extra).

:func:`period` is ``SubstepKernels._simulate3`` (its ``unrolled`` argument
set) or ``SubstepKernels._simulate``, with ``_resolve`` as :func:`resolve`:
the same floating-point operations in the same order (no fastmath, so no
fused multiply-adds and no reassociation), hence bit-identical results; the
tests in ``tests/kiwi_env/test_kernels.py`` hold them to that. The Python
loops stay the specification: change the physics there first, then here.

A kernel integrates one control period (or its first ``limit`` substeps) as if
the chassis touched nothing: it takes the chassis state given, never calls
pymunk, and writes every substep's chassis velocity for the caller to replay
into the pymunk space (``SubstepKernels._advance_compiled``, which also
handles a contact by finishing the period in Python). It never writes its
inputs, so the caller can run it again.

The kernels allocate nothing (that keeps both the call and the compile
short): they work in two arrays the caller keeps, laid out by :func:`offsets`.

* ``kf`` (float64): the constants of the robot and the drives (the ``C_*``
  scalars, then the rows of Aᵀ (3, n) and Lᵀ (2, n), ``Nc`` (n), the
  odometry rows (3, n), ``W`` (n, n), ``G`` (3, 3); :func:`pack_constants`); the inputs (ω,
  the integrators, the odometry pose, the last yaw change, the previous and
  new setpoints, the peak torques, the chassis' world velocity, yaw rate and
  angle, the motors' saturation sides, the wheel modes, the slid-last-substep
  flags); the outputs (ω, the integrators, the odometry pose, the last yaw
  change, then each substep's world (v_x, v_y, ω_z)); scratch.
* ``ki`` (int64): the outputs (saturation sides, wheel modes, slid flags,
  tipped), then scratch.

Besides them: ``keys`` and ``tab``, the mode solves the caller has so far
(``keys[j]`` = Σ code_i 5^i, ``tab[j]`` its inverse from
``SubstepState._solver``, -1 after the last; a kernel that meets a combination
not in the table returns its key, and the caller adds it and runs the period
again), ``rep`` (the report buffer of ``Simulator.step``, written from index
9: ω, loads, forces, torques and smallest loads, the odometry pose and twist)
and ``flags`` (bool (2, n): slid, saturated in any substep).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from kiwi_env.substeps import _MAX_MODE_ITERS

# Scalars at the head of kf (see pack_constants).
C_N, C_NSUB, C_DT, C_INV_M, C_INV_I, C_R, C_JW, C_J_UNSAT = 0, 1, 2, 3, 4, 5, 6, 7
C_KP, C_KIDT, C_MU_S, C_MU_K, C_TAU_S, C_INV_W0, C_INV_JU, C_R_JU = 8, 9, 10, 11, 12, 13, 14, 15
C_MUS_DT, C_INV_MDT, C_HALF_DT, C_INV_DT, C_HAS_G = 16, 17, 18, 19, 20
N_SCALARS = 21
OK = -1  # a kernel's return value when the period is done
_INF = float("inf")
# Scratch per wheel: the period kernel's (14 rows of n) and then resolve's (5 rows).
_WORK_PERIOD, _WORK_ROWS = 14, 19


@njit(cache=True, nogil=True)
def offsets(n: int, nsub: int) -> tuple[int, int, int, int, int, int, int, int, int, int]:
    """Where each part of ``kf`` starts: Aᵀ, Lᵀ, Nc, odometry rows, W, G, inputs, outputs, velocities, scratch."""
    o_a = N_SCALARS
    o_l = o_a + 3 * n
    o_nc = o_l + 2 * n
    o_odo = o_nc + n
    o_w = o_odo + 3 * n
    o_g = o_w + n * n
    o_in = o_g + 9
    o_out = o_in + 8 * n + 8
    o_vel = o_out + 2 * n + 4
    o_work = o_vel + 3 * nsub
    return o_a, o_l, o_nc, o_odo, o_w, o_g, o_in, o_out, o_vel, o_work


def sizes(n: int, nsub: int) -> tuple[int, int]:
    """Lengths of ``kf`` and ``ki`` for ``n`` wheels and ``nsub`` substeps."""
    return offsets.py_func(n, nsub)[-1] + _WORK_ROWS * n, 5 * n + 3 + 2 * _MAX_MODE_ITERS


def pack_constants(sim: Any, kf: np.ndarray) -> None:
    """Write the constants of one robot and drive setting into ``kf``, from what ``Simulator._prepare`` set.

    Every derived value is computed by the expression the Python loops use, so it is the same double.
    """
    cfg = sim.config
    n, dt, r = sim._n, cfg.sim_dt, sim._r
    mot = sim._spec.motor
    j_unsat = sim._j_unsat
    head = [0.0] * N_SCALARS
    head[C_N], head[C_NSUB], head[C_DT] = n, cfg.substeps, dt
    head[C_INV_M], head[C_INV_I], head[C_R] = sim._inv_m, sim._inv_I, r
    head[C_JW], head[C_J_UNSAT] = sim._jw, j_unsat
    head[C_KP], head[C_KIDT] = cfg.speed_kp, cfg.speed_ki * dt
    head[C_MU_S], head[C_MU_K] = sim._mu_s, sim._mu_k
    head[C_TAU_S], head[C_INV_W0] = mot.stall_torque, 1.0 / mot.no_load_speed
    head[C_INV_JU], head[C_R_JU] = 1.0 / j_unsat, r / j_unsat
    head[C_MUS_DT], head[C_INV_MDT] = sim._mu_s * dt, sim._inv_m / dt
    head[C_HALF_DT], head[C_INV_DT] = 0.5 * dt, 1.0 / dt
    head[C_HAS_G] = 0.0 if sim._G is None else 1.0
    G = sim._G or ((0.0,) * 3,) * 3
    blocks = (zip(*sim._A, strict=True), zip(*sim._L, strict=True), [sim._Nc], sim._odo, sim._Wrows, G)
    flat = head + [float(v) for block in blocks for row in block for v in row]
    kf[: len(flat)] = flat


@njit(cache=True, nogil=True)
def _terms(c: np.ndarray, x: np.ndarray) -> float:
    """Σ c_i x_i written out, ``c0 x0 + c1 x1 + ...`` (the unrolled loop's sums)."""
    acc = c[0] * x[0]
    for i in range(1, x.shape[0]):
        acc += c[i] * x[i]
    return acc


@njit(cache=True, nogil=True)
def _sum(init: float, c: np.ndarray, x: np.ndarray) -> float:
    """``init`` + Σ c_i x_i, left to right (``sum(map(mul, c, x))`` is ``init`` = 0.0)."""
    acc = init
    for i in range(x.shape[0]):
        acc += c[i] * x[i]
    return acc


@njit(cache=True, nogil=True)
def _side_key(side: np.ndarray) -> int:
    """The motors' saturation sides (-1, 0, 1 each) as one number, Σ (side_i + 1) 3^i."""
    key = 0
    mult = 1
    for i in range(side.shape[0]):
        key += (side[i] + 1) * mult
        mult *= 3
    return key


@njit(cache=True, nogil=True)
def _skip_cycle(code: np.ndarray, side: np.ndarray, hist_code: np.ndarray, hist_side: np.ndarray, t: int) -> int:
    """After the ``t``-th mode iteration: record its modes, and on a repeat jump to the last iteration's start.

    An iteration's outcome depends only on the wheel modes and motor sides it
    starts from (every other input is fixed within the substep), and it changes
    them whenever it does not stop. So modes seen before mean a cycle that runs
    to the iteration cap: the modes the last iteration starts from are found
    along the cycle, written back, and the returned count makes the caller run
    only that iteration, with the same floats the full run ends with.
    """
    n = code.shape[0]
    ck = 0
    mult = 1
    for i in range(n):
        ck += code[i] * mult
        mult *= 5
    sk = _side_key(side)
    for j in range(t):
        if hist_code[j] == ck and hist_side[j] == sk:
            last = _MAX_MODE_ITERS - 1
            at = j + (last - j) % (t - j)
            ck, sk = hist_code[at], hist_side[at]
            for i in range(n):
                code[i] = ck % 5
                side[i] = sk % 3 - 1
                ck //= 5
                sk //= 3
            return last
    hist_code[t], hist_side[t] = ck, sk
    return t


@njit(cache=True, nogil=True)
def resolve(
    kf: np.ndarray,
    ki: np.ndarray,
    keys: np.ndarray,
    tab: np.ndarray,
    sets: np.ndarray,
    s: np.ndarray,
    gx: float,
    gy: float,
    w: np.ndarray,
    integ: np.ndarray,
    side_state: np.ndarray,
    codes: np.ndarray,
    was: np.ndarray,
    sliding: np.ndarray,
    saturated: np.ndarray,
    peak: np.ndarray,
    P: np.ndarray,
    N: np.ndarray,
    tau: np.ndarray,
) -> tuple[bool, int]:
    """``SubstepKernels._resolve``: one substep's wheel modes by active-set iteration.

    Updates the wheel state (``w``, ``integ``, ``side_state``, ``codes``, ``was``,
    ``sliding``, ``saturated``) and writes ``P``, ``N``, ``tau``; returns
    (tipped, missing): ``missing`` is the key of a mode combination the table
    lacks (the wheel state is then left as it was) or -1.
    """
    n = w.shape[0]
    off = offsets(n, int(kf[C_NSUB]))
    o_a, o_l, o_nc, o_w, o_work = off[0], off[1], off[2], off[4], off[9]
    Ax, Ay = kf[o_a : o_a + n], kf[o_a + n : o_a + 2 * n]
    Lx, Ly, Nc = kf[o_l : o_l + n], kf[o_l + n : o_l + 2 * n], kf[o_nc : o_nc + n]
    dt, r, kp, kidt = kf[C_DT], kf[C_R], kf[C_KP], kf[C_KIDT]
    jw, j_unsat, inv_mdt, inv_m = kf[C_JW], kf[C_J_UNSAT], kf[C_INV_MDT], kf[C_INV_M]
    mu_k, mu_s, tau_s, inv_w0 = kf[C_MU_K], kf[C_MU_S], kf[C_TAU_S], kf[C_INV_W0]
    o = o_work + _WORK_PERIOD * n
    lo, hi = kf[o : o + n], kf[o + n : o + 2 * n]
    wfree, jeff, rhs = kf[o + 2 * n : o + 3 * n], kf[o + 3 * n : o + 4 * n], kf[o + 4 * n : o + 5 * n]
    code, side = ki[3 * n + 1 : 4 * n + 1], ki[4 * n + 1 : 5 * n + 1]
    for i in range(n):
        wi, pk = w[i], peak[i]
        line = tau_s * (1.0 - abs(wi) * inv_w0)
        if line > pk:
            line = pk
        if wi >= 0:
            hi[i], lo[i] = line, -pk
        else:
            hi[i], lo[i] = pk, -line
        side[i] = side_state[i]
        c = codes[i]
        code[i] = c if c >= 2 else (0 if side[i] == 0 else 1)
    hist_code, hist_side = ki[5 * n + 1 : 5 * n + 2 + _MAX_MODE_ITERS], ki[5 * n + 2 + _MAX_MODE_ITERS :]
    hist_side[0] = _side_key(side)
    t = 0
    while t < _MAX_MODE_ITERS:
        t += 1
        key = 0
        mult = 1
        for i in range(n):
            c, sd = code[i], side[i]
            if sd == 0:
                wfree[i] = (jw * w[i] + dt * (kp * sets[i] + integ[i])) / j_unsat
                jeff[i] = j_unsat
            else:
                wfree[i] = w[i] + (hi[i] if sd > 0 else lo[i]) * dt / jw
                jeff[i] = jw
            if c <= 1:
                rhs[i] = r * wfree[i] - s[i]
            elif c <= 3:
                mu = mu_k if c == 2 else -mu_k
                rhs[i] = mu * (dt * Nc[i] + (Lx[i] * gx + Ly[i] * gy) * inv_m)
            else:
                rhs[i] = 0.0
            key += c * mult
            mult *= 5
        slot = -1
        for j in range(keys.shape[0]):
            if keys[j] == key:
                slot = j
                break
            if keys[j] < 0:
                break
        if slot < 0:
            return False, key
        if t == 1:
            hist_code[0] = key
        fx, fy = gx, gy
        for i in range(n):
            P[i] = _sum(0.0, tab[slot, i], rhs)
            fx += Ax[i] * P[i]
            fy += Ay[i] * P[i]
        ax, ay = fx * inv_mdt, fy * inv_mdt
        changed = False
        worst, worst_i = 1.0, -1
        for i in range(n):
            Ni = Nc[i] + Lx[i] * ax + Ly[i] * ay
            N[i] = Ni
            c = code[i]
            if c <= 1:
                # Still sliding from the last substep: kinetic friction must stop it.
                cap = (mu_k if was[i] else mu_s) * Ni * dt
                if abs(P[i]) > cap:
                    ratio = abs(P[i]) / cap if cap > 0.0 else _INF
                    if ratio > worst or worst_i < 0:
                        worst, worst_i = ratio, i
            elif c <= 3:
                if Ni < 0.0:
                    code[i] = 4
                    changed = True
                else:
                    slip = r * (wfree[i] - r * P[i] / jeff[i]) - s[i] - _sum(0.0, kf[o_w + n * i : o_w + n * i + n], P)
                    if (slip < 0.0) if c == 2 else (slip > 0.0):
                        code[i] = 0 if side[i] == 0 else 1
                        changed = True
            elif Ni > 0.0:
                code[i] = 0 if side[i] == 0 else 1
                changed = True
            want = kp * (sets[i] - (wfree[i] - r * P[i] / jeff[i])) + integ[i]
            sd = side[i]
            if sd == 0:
                if want > hi[i] or want < lo[i]:
                    side[i] = 1 if want > hi[i] else -1
                    changed = True
            elif (want <= hi[i]) if sd > 0 else (want >= lo[i]):
                side[i] = 0
                changed = True
            if code[i] <= 1:
                code[i] = 0 if side[i] == 0 else 1
        if worst_i >= 0:
            code[worst_i] = 4 if N[worst_i] <= 0.0 else (2 if P[worst_i] > 0 else 3)
            changed = True
        if not changed:
            break
        if t < _MAX_MODE_ITERS:
            t = _skip_cycle(code, side, hist_code, hist_side, t)
    tipped = False
    for i in range(n):
        wn = wfree[i] - r * P[i] / jeff[i]
        sd = side[i]
        if sd == 0:
            e = sets[i] - wn
            tau[i] = kp * e + integ[i]
            ii = integ[i] + kidt * e
            pk = peak[i]
            integ[i] = pk if ii > pk else (-pk if ii < -pk else ii)
        else:
            tau[i] = hi[i] if sd > 0 else lo[i]
            saturated[i] = True
        w[i] = wn
        side_state[i] = sd
        codes[i] = code[i]
        was[i] = 1 if code[i] >= 2 else 0
        if was[i]:
            sliding[i] = True
        if N[i] < 0.0:
            tipped = True
    return tipped, -1


@njit(cache=True, nogil=True)
def period(
    kf: np.ndarray,
    ki: np.ndarray,
    keys: np.ndarray,
    tab: np.ndarray,
    limit: int,
    unrolled: bool,
    rep: np.ndarray,
    flags: np.ndarray,
) -> int:
    """One period's first ``limit`` substeps with pymunk left out (module docstring); returns :data:`OK` or a key.

    ``unrolled`` takes ``SubstepKernels._simulate3``'s order of operations (three
    wheels), else ``_simulate``'s: they differ in how a few sums associate, in a
    division by dt against a product with 1/dt, and in how a NaN falls through
    the fast path's checks. The key returned is a mode combination missing from the table.
    """
    n = int(kf[C_N])
    nsub = int(kf[C_NSUB])
    o_a, o_l, o_nc, o_odo, _, g, o_in, o_out, o_vel, o_work = offsets(n, nsub)
    Ax, Ay, Ak = kf[o_a : o_a + n], kf[o_a + n : o_a + 2 * n], kf[o_a + 2 * n : o_a + 3 * n]
    Lx, Ly, Nc = kf[o_l : o_l + n], kf[o_l + n : o_l + 2 * n], kf[o_nc : o_nc + n]
    odo0, odo1, odo2 = kf[o_odo : o_odo + n], kf[o_odo + n : o_odo + 2 * n], kf[o_odo + 2 * n : o_odo + 3 * n]
    dt, inv_m, inv_I, r = kf[C_DT], kf[C_INV_M], kf[C_INV_I], kf[C_R]
    jw, kp, kidt = kf[C_JW], kf[C_KP], kf[C_KIDT]
    tau_s, inv_w0, inv_ju, r_ju = kf[C_TAU_S], kf[C_INV_W0], kf[C_INV_JU], kf[C_R_JU]
    mus_dt, inv_mdt, half_dt = kf[C_MUS_DT], kf[C_INV_MDT], kf[C_HALF_DT]
    has_G = kf[C_HAS_G] != 0.0
    if keys[0] != 0:
        return 0  # the all-rolling solve comes first in the table
    # The state starts as the inputs' copy in the outputs, where the substeps update it.
    for j in range(2 * n + 4):  # ω, integrators, odometry pose, last yaw change
        kf[o_out + j] = kf[o_in + j]
    for j in range(3 * n):  # saturation sides, wheel modes, slid flags
        ki[j] = int(kf[o_in + 5 * n + 8 + j])
    w, integ = kf[o_out : o_out + n], kf[o_out + n : o_out + 2 * n]
    odom = kf[o_out + 2 * n : o_out + 2 * n + 3]
    sat_side, codes, was = ki[0:n], ki[n : 2 * n], ki[2 * n : 3 * n]
    sliding, saturated = flags[0], flags[1]
    for i in range(n):
        sliding[i] = saturated[i] = False
    o = o_work
    P, N, tau = kf[o : o + n], kf[o + n : o + 2 * n], kf[o + 2 * n : o + 3 * n]
    Pf, Nf, tauf = kf[o + 3 * n : o + 4 * n], kf[o + 4 * n : o + 5 * n], kf[o + 5 * n : o + 6 * n]
    wfree, rhs, wn = kf[o + 6 * n : o + 7 * n], kf[o + 7 * n : o + 8 * n], kf[o + 8 * n : o + 9 * n]
    err, sets, s = kf[o + 9 * n : o + 10 * n], kf[o + 10 * n : o + 11 * n], kf[o + 11 * n : o + 12 * n]
    ds, min_load = kf[o + 12 * n : o + 13 * n], kf[o + 13 * n : o + 14 * n]
    dw_prev = kf[o_in + 2 * n + 3]
    s0 = kf[o_in + 2 * n + 4 : o_in + 3 * n + 4]
    target = kf[o_in + 3 * n + 4 : o_in + 4 * n + 4]
    peak = kf[o_in + 4 * n + 4 : o_in + 5 * n + 4]
    c = o_in + 5 * n + 4
    vxw, vyw, wz, th = kf[c], kf[c + 1], kf[c + 2], kf[c + 3]
    for i in range(n):
        ds[i] = target[i] - s0[i]
        min_load[i] = _INF
        P[i] = N[i] = tau[i] = 0.0
    tipped = False
    Pv, Nv, tv = P, N, tau
    for k in range(limit):
        th_end = th + (wz + dw_prev) * dt
        ct, st = math.cos(th_end), math.sin(th_end)
        ux = ct * vxw + st * vyw
        uy = -st * vxw + ct * vyw
        if has_G:
            gx = kf[g] * ux + kf[g + 1] * uy + kf[g + 2] * wz
            gy = kf[g + 3] * ux + kf[g + 4] * uy + kf[g + 5] * wz
            gz = kf[g + 6] * ux + kf[g + 7] * uy + kf[g + 8] * wz
            ux += gx * inv_m
            uy += gy * inv_m
            wz += gz * inv_I
        else:
            gx = gy = 0.0
        frac = (k + 1) / nsub
        fast = True
        for i in range(n):
            sets[i] = s0[i] + ds[i] * frac
            s[i] = Ax[i] * ux + Ay[i] * uy + Ak[i] * wz
            if was[i] != 0 or sat_side[i] != 0:
                fast = False
        if fast:
            for i in range(n):
                wfree[i] = (jw * w[i] + dt * (kp * sets[i] + integ[i])) * inv_ju
                rhs[i] = r * wfree[i] - s[i]
            for i in range(n):
                Pf[i] = _terms(tab[0, i], rhs) if unrolled else _sum(0.0, tab[0, i], rhs)
            if unrolled:
                ax = _sum(gx, Ax, Pf) * inv_mdt
                ay = _sum(gy, Ay, Pf) * inv_mdt
            else:
                ax = (gx + _sum(0.0, Ax, Pf)) * inv_mdt
                ay = (gy + _sum(0.0, Ay, Pf)) * inv_mdt
            for i in range(n):
                Nf[i] = Nc[i] + Lx[i] * ax + Ly[i] * ay
                # The unrolled loop asks "within μ_s N dt?" (a NaN is not), the generic "beyond it?".
                if not (abs(Pf[i]) <= mus_dt * Nf[i]) if unrolled else abs(Pf[i]) > mus_dt * Nf[i]:
                    fast = False
                    break
        if fast:
            for i in range(n):
                wn[i] = wfree[i] - r_ju * Pf[i]
                err[i] = sets[i] - wn[i]
                tauf[i] = kp * err[i] + integ[i]
            for i in range(n):
                t, wi, pk = tauf[i], w[i], peak[i]
                line = tau_s * (1.0 - abs(wi) * inv_w0)
                if unrolled:  # "inside the envelope?" (a NaN is not)
                    out = not (-pk <= t <= pk and ((t > 0) != (wi >= 0) or abs(t) <= line))
                else:  # "outside it?"
                    out = t > pk or t < -pk or ((t > 0) == (wi >= 0) and abs(t) > line)
                if out:
                    fast = False
                    break
        if fast:
            for i in range(n):
                pk = peak[i]
                ii = integ[i] + kidt * err[i]
                integ[i] = pk if ii > pk else (-pk if ii < -pk else ii)
                w[i] = wn[i]
            Pv, Nv, tv = Pf, Nf, tauf
        else:
            tip, missing = resolve(
                kf, ki, keys, tab, sets, s, gx, gy, w, integ, sat_side, codes, was, sliding, saturated, peak, P, N, tau
            )
            if missing >= 0:
                return missing
            tipped = tipped or tip
            Pv, Nv, tv = P, N, tau
        for i in range(n):
            if Nv[i] < min_load[i]:
                min_load[i] = Nv[i]
        if unrolled:
            dw_prev = _terms(Ak, Pv) * inv_I
            ux += _terms(Ax, Pv) * inv_m
            uy += _terms(Ay, Pv) * inv_m
        else:
            fx = _sum(0.0, Ax, Pv)
            fy = _sum(0.0, Ay, Pv)
            dw_prev = _sum(0.0, Ak, Pv) * inv_I
            ux += fx * inv_m
            uy += fy * inv_m
        wz += dw_prev
        vxw = ct * ux - st * uy
        vyw = st * ux + ct * uy
        v = o_vel + 3 * k
        kf[v], kf[v + 1], kf[v + 2] = vxw, vyw, wz
        th += wz * dt
        if unrolled:
            ovx, ovy, ow = _terms(odo0, w), _terms(odo1, w), _terms(odo2, w)
            hm = odom[2] + ow * half_dt
        else:
            ovx, ovy, ow = _sum(0.0, odo0, w), _sum(0.0, odo1, w), _sum(0.0, odo2, w)
            hm = odom[2] + 0.5 * ow * dt
        ch, sh = math.cos(hm), math.sin(hm)
        odom[0] += (ch * ovx - sh * ovy) * dt
        odom[1] += (sh * ovx + ch * ovy) * dt
        odom[2] += ow * dt
    kf[o_out + 2 * n + 3] = dw_prev
    ki[3 * n] = 1 if tipped else 0
    inv_dt = kf[C_INV_DT]
    t = 9 + 5 * n
    for i in range(n):
        rep[9 + i] = w[i]
        rep[9 + n + i] = Nv[i]
        rep[9 + 2 * n + i] = Pv[i] * inv_dt if unrolled else Pv[i] / dt
        rep[9 + 3 * n + i] = tv[i]
        rep[9 + 4 * n + i] = min_load[i]
    rep[t], rep[t + 1], rep[t + 2] = odom[0], odom[1], odom[2]
    # The odometry twist as Simulator._odom_twist sums it.
    rep[t + 3], rep[t + 4], rep[t + 5] = _sum(0.0, odo0, w), _sum(0.0, odo1, w), _sum(0.0, odo2, w)
    return OK
