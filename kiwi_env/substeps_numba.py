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
short): they work in two arrays the caller keeps, laid out by :func:`offsets`,
and read and write them by index, never through slices (a slice is a view
with two atomic reference counts, several times the cost of a substep's
arithmetic; the mode iteration ran at a third of its speed through them).
For the same reason they are compiled without numba's reference counting
(:func:`shields.numba_dispatch.uncounted`, as the shields' helpers are): with it, every
array handed to a helper took an atomic count and a release, and those were
about a third of the period kernel's time on a robot whose wheels slide
(``perf record`` of the kernel alone). The small helpers are inlined into
their callers in numba's IR, where LLVM cannot (each function is a module of
its own): the calls were another tenth.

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

Besides them: ``keys``, ``index`` and ``tab``, the mode solves the caller has so far
(``keys[j]`` = Σ code_i 5^i, ``tab[j]`` its inverse from
``SubstepState._solver``, -1 after the last; ``index`` the hash of the keys that
finds their slots, :func:`index_insert`; a kernel that meets a combination
not in the table returns its key, and the caller adds it and runs the period
again; a mode search passes over such combinations and lists them all in
``ki`` at :func:`wanted_offset`, so that one run asks for every solve it
met), ``rep`` (the report buffer of ``Simulator.step``, written from index
9: ω, loads, forces, torques and smallest loads, the odometry pose and twist)
and ``flags`` (bool (2, n): slid, saturated in any substep).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from kiwi_env.substeps import _MAX_MODE_ITERS, _OK, _SINGULAR
from shields.numba_dispatch import uncounted

#: The compile options of the kernels called from Python and of the larger helpers (module docstring).
_kernel = njit(**uncounted(cache=True, nogil=True))
#: The small helpers': the same, inlined into the caller.
_helper = njit(**uncounted(cache=True, nogil=True, inline="always"))

# Scalars at the head of kf (see pack_constants).
C_N, C_NSUB, C_DT, C_INV_M, C_INV_I, C_R, C_JW, C_J_UNSAT = 0, 1, 2, 3, 4, 5, 6, 7
C_KP, C_KIDT, C_MU_S, C_MU_K, C_TAU_S, C_INV_W0, C_INV_JU, C_R_JU = 8, 9, 10, 11, 12, 13, 14, 15
C_MUS_DT, C_INV_MDT, C_HALF_DT, C_INV_DT, C_HAS_G = 16, 17, 18, 19, 20
N_SCALARS = 21
OK = _OK  # a kernel's return value when the period is done
#: ``resolve``'s and ``period``'s when a substep has no mode set to end on (the caller raises).
SINGULAR = _SINGULAR
_INF = float("inf")
# Scratch per wheel: the period kernel's (14 rows of n) and then resolve's (5 rows).
_WORK_PERIOD, _WORK_ROWS = 14, 19
#: How many missing mode solves one search asks for at once (``ki``'s last entries: a count, then the keys).
WANTED = 64


@_helper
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


@_kernel
def wanted_offset(n: int) -> int:
    """Where in ``ki`` the search's missing solves are: their count, then up to :data:`WANTED` keys."""
    return 11 * n + 3 + 2 * _MAX_MODE_ITERS


def sizes(n: int, nsub: int) -> tuple[int, int]:
    """Lengths of ``kf`` and ``ki`` for ``n`` wheels and ``nsub`` substeps."""
    return offsets.py_func(n, nsub)[-1] + _WORK_ROWS * n, wanted_offset.py_func(n) + 1 + WANTED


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


def index_insert(keys: np.ndarray, index: np.ndarray, slot: int) -> np.ndarray:
    """``index`` with ``keys[slot]`` put in; a new one twice the size when it would be over half full.

    ``index`` is an open-addressing hash of the table's keys (its size a power of
    two, a key's first place ``key & (size - 1)``, then the next places in turn;
    -1 is free): :func:`_slot` finds a solve in a probe or two where a scan of
    the keys took one comparison per solve before it (a 3-wheel table fills all
    125 combinations, and a wheel that slides asks for several a substep).
    """
    held = index[index >= 0].tolist()  # the slots put in so far (keys may hold more, not yet put in)
    if 2 * (len(held) + 1) > index.shape[0]:
        size = index.shape[0]
        while 2 * (len(held) + 1) > size:
            size *= 2
        index = np.full(size, -1, dtype=np.int64)
        for j in held:
            _put(keys, index, j)
    _put(keys, index, slot)
    return index


def _put(keys: np.ndarray, index: np.ndarray, slot: int) -> None:
    mask = index.shape[0] - 1
    h = int(keys[slot]) & mask
    while index[h] >= 0:
        h = (h + 1) & mask
    index[h] = slot


@_helper
def _terms(c: np.ndarray, oc: int, x: np.ndarray, ox: int, n: int) -> float:
    """Σ c_i x_i over ``c[oc:oc + n]``, ``x[ox:ox + n]`` written out, ``c0 x0 + c1 x1 + ...`` (the unrolled sums)."""
    acc = c[oc] * x[ox]
    for i in range(1, n):
        acc += c[oc + i] * x[ox + i]
    return acc


@_helper
def _sum(init: float, c: np.ndarray, oc: int, x: np.ndarray, ox: int, n: int) -> float:
    """``init`` + Σ c_i x_i, left to right (``sum(map(mul, c, x))`` is ``init`` = 0.0)."""
    acc = init
    for i in range(n):
        acc += c[oc + i] * x[ox + i]
    return acc


@_helper
def _row_terms(tab: np.ndarray, slot: int, i: int, x: np.ndarray, ox: int, n: int) -> float:
    """:func:`_terms` of row ``i`` of the mode solve ``tab[slot]``."""
    acc = tab[slot, i, 0] * x[ox]
    for j in range(1, n):
        acc += tab[slot, i, j] * x[ox + j]
    return acc


@_helper
def _row_sum(tab: np.ndarray, slot: int, i: int, x: np.ndarray, ox: int, n: int) -> float:
    """:func:`_sum` from 0.0 of row ``i`` of the mode solve ``tab[slot]``."""
    acc = 0.0
    for j in range(n):
        acc += tab[slot, i, j] * x[ox + j]
    return acc


@_helper
def _mode_key(ki: np.ndarray, o: int, n: int, base: int) -> int:
    """``ki[o:o + n]`` as one number in ``base``: Σ code_i 5^i for the modes, Σ (side_i + 1) 3^i for the sides."""
    key = 0
    mult = 1
    shift = 1 if base == 3 else 0
    for i in range(n):
        key += (ki[o + i] + shift) * mult
        mult *= base
    return key


@_helper
def _repeats(ki: np.ndarray, n: int, t: int) -> bool:
    """After the ``t``-th mode iteration: whether its modes were met before (else they are recorded).

    An iteration's outcome depends only on the wheel modes and motor sides it
    starts from (every other input is fixed within the substep), and it changes
    them whenever it does not stop. So modes seen before mean a cycle that runs
    to the iteration cap without settling: the substep needs the mode search.
    """
    o_hc, o_hs = 5 * n + 1, 5 * n + 2 + _MAX_MODE_ITERS
    ck, sk = _mode_key(ki, 3 * n + 1, n, 5), _mode_key(ki, 4 * n + 1, n, 3)
    for j in range(t):
        if ki[o_hc + j] == ck and ki[o_hs + j] == sk:
            return True
    ki[o_hc + t], ki[o_hs + t] = ck, sk
    return False


@_helper
def _resolve_offsets(n: int, nsub: int) -> tuple[int, ...]:
    """Where :func:`resolve` and its helpers find things in ``kf``.

    Aᵀ's x and y rows, Lᵀ's x and y rows, Nc, W, ω (the state, in the outputs),
    the integrators, the peak torques; the period's P, N, τ, setpoints and
    contact speeds; resolve's lo, hi, ω_free, J_eff and right-hand sides.
    """
    o_a, o_l, o_nc, _, o_w, _, o_in, o_out, _, o_work = offsets(n, nsub)
    o = o_work + _WORK_PERIOD * n
    return (
        o_a, o_a + n, o_l, o_l + n, o_nc, o_w, o_out, o_out + n, o_in + 4 * n + 4,
        o_work, o_work + n, o_work + 2 * n, o_work + 10 * n, o_work + 11 * n,
        o, o + n, o + 2 * n, o + 3 * n, o + 4 * n,
    )  # fmt: skip


@_helper
def _slot(keys: np.ndarray, index: np.ndarray, key: int) -> int:
    """The table slot of the mode combination ``key``, or -1: ``index`` is :func:`index_insert`'s hash of ``keys``."""
    mask = index.shape[0] - 1
    h = key & mask
    while True:
        j = index[h]
        if j < 0 or keys[j] == key:
            return j
        h = (h + 1) & mask


@_kernel
def _solve_modes(
    kf: np.ndarray, ki: np.ndarray, keys: np.ndarray, index: np.ndarray, tab: np.ndarray, gx: float, gy: float
) -> int:
    """``SubstepKernels._mode_solve`` for the modes in ``ki``'s scratch: ω_free, J_eff, the right sides, P and N.

    Returns the table slot of the modes' solve; -1 if that solve is singular (a
    NaN entry: ``SubstepKernels._add_solve``), -2 - key if the table lacks it.
    """
    n = int(kf[C_N])
    o_a, o_ay, o_l, o_ly, o_nc, _, o_om, o_integ, _, o_P, o_N, _, o_sets, o_s, o_lo, o_hi, o_wfree, o_jeff, o_rhs = (
        _resolve_offsets(n, int(kf[C_NSUB]))
    )
    o_code, o_side = 3 * n + 1, 4 * n + 1
    dt, r, kp, jw, j_unsat = kf[C_DT], kf[C_R], kf[C_KP], kf[C_JW], kf[C_J_UNSAT]
    inv_mdt, inv_m, mu_k = kf[C_INV_MDT], kf[C_INV_M], kf[C_MU_K]
    key = 0
    mult = 1
    for i in range(n):
        c, sd = ki[o_code + i], ki[o_side + i]
        wi = kf[o_om + i]
        if sd == 0:
            kf[o_wfree + i] = (jw * wi + dt * (kp * kf[o_sets + i] + kf[o_integ + i])) / j_unsat
            kf[o_jeff + i] = j_unsat
        else:
            kf[o_wfree + i] = wi + (kf[o_hi + i] if sd > 0 else kf[o_lo + i]) * dt / jw
            kf[o_jeff + i] = jw
        if c <= 1:
            kf[o_rhs + i] = r * kf[o_wfree + i] - kf[o_s + i]
        elif c <= 3:
            mu = mu_k if c == 2 else -mu_k
            kf[o_rhs + i] = mu * (dt * kf[o_nc + i] + (kf[o_l + i] * gx + kf[o_ly + i] * gy) * inv_m)
        else:
            kf[o_rhs + i] = 0.0
        key += c * mult
        mult *= 5
    slot = _slot(keys, index, key)
    if slot < 0:
        return -2 - key
    if tab[slot, 0, 0] != tab[slot, 0, 0]:
        return -1
    fx, fy = gx, gy
    for i in range(n):
        p = _row_sum(tab, slot, i, kf, o_rhs, n)
        kf[o_P + i] = p
        fx += kf[o_a + i] * p
        fy += kf[o_ay + i] * p
    ax, ay = fx * inv_mdt, fy * inv_mdt
    for i in range(n):
        kf[o_N + i] = kf[o_nc + i] + kf[o_l + i] * ax + kf[o_ly + i] * ay
    return slot


@_helper
def _contact_move(kf: np.ndarray, ki: np.ndarray, i: int) -> tuple[int, float]:
    """``SubstepKernels._contact_move``: wheel ``i``'s contact code next, and how overloaded, from the last solve."""
    n = int(kf[C_N])
    _, _, _, _, _, o_wm, _, _, _, o_P, o_N, _, _, o_s, _, _, o_wfree, o_jeff, _ = _resolve_offsets(n, int(kf[C_NSUB]))
    dt, r = kf[C_DT], kf[C_R]
    c = ki[3 * n + 1 + i]
    p, Ni = kf[o_P + i], kf[o_N + i]
    if c <= 1:
        # Still sliding from the last substep: kinetic friction must stop it.
        cap = (kf[C_MU_K] if ki[2 * n + i] != 0 else kf[C_MU_S]) * Ni * dt
        if abs(p) > cap:
            return (4 if Ni <= 0.0 else (2 if p > 0 else 3)), (abs(p) / cap if cap > 0.0 else _INF)
    elif c <= 3:
        if Ni < 0.0:
            return 4, 0.0
        slip = r * (kf[o_wfree + i] - r * p / kf[o_jeff + i]) - kf[o_s + i] - _sum(0.0, kf, o_wm + n * i, kf, o_P, n)
        if (slip < 0.0) if c == 2 else (slip > 0.0):
            return (0 if ki[4 * n + 1 + i] == 0 else 1), 0.0
    elif Ni > 0.0:
        return (0 if ki[4 * n + 1 + i] == 0 else 1), 0.0
    return c, 0.0


@_helper
def _move_motor(kf: np.ndarray, ki: np.ndarray, i: int) -> bool:
    """``SubstepKernels._move_motor``: motor ``i`` onto or off its envelope by its PI torque in the last solve."""
    n = int(kf[C_N])
    _, _, _, _, _, _, _, o_integ, _, o_P, _, _, o_sets, _, o_lo, o_hi, o_wfree, o_jeff, _ = _resolve_offsets(
        n, int(kf[C_NSUB])
    )
    o_side = 4 * n + 1
    want = kf[C_KP] * (kf[o_sets + i] - (kf[o_wfree + i] - kf[C_R] * kf[o_P + i] / kf[o_jeff + i])) + kf[o_integ + i]
    sd = ki[o_side + i]
    if sd == 0:
        if want > kf[o_hi + i] or want < kf[o_lo + i]:
            ki[o_side + i] = 1 if want > kf[o_hi + i] else -1
            return True
    elif (want <= kf[o_hi + i]) if sd > 0 else (want >= kf[o_lo + i]):
        ki[o_side + i] = 0
        return True
    return False


@_kernel
def _search(
    kf: np.ndarray, ki: np.ndarray, keys: np.ndarray, index: np.ndarray, tab: np.ndarray, gx: float, gy: float
) -> int:
    """``SubstepKernels._search_modes``, the same sets in the same order.

    Returns 1 when a consistent set is found (its modes in ``ki``'s scratch,
    its solve in ``kf``'s), 0 when none is, or -2 - key for a solve the table
    lacks. Its own scratch in ``ki`` (after the iteration's history): the last
    substep's contacts, the candidate's contacts, the chosen wheels, their digits.

    A candidate whose solve the table lacks is passed over and its key kept at
    :func:`wanted_offset` (up to :data:`WANTED` of them), and the search goes on,
    so that one run of the kernel asks for every solve the search meets: the
    caller adds them all and runs the period again. Whenever a solve was
    missing, the search returns -2 - the first such key, even if a later set
    held: the answer is the first set in order that holds, which the run with
    every solve in the table finds.
    """
    n = int(kf[C_N])
    o_code, o_side = 3 * n + 1, 4 * n + 1
    o_start = 5 * n + 3 + 2 * _MAX_MODE_ITERS  # after the iteration's mode history
    o_cont, o_comb, o_dig = o_start + n, o_start + 2 * n, o_start + 3 * n
    o_want = wanted_offset(n)
    first = -1  # the first missing solve's key
    for i in range(n):
        c = ki[n + i]
        ki[o_start + i] = 0 if c <= 1 else c - 1
    for d in range(n + 1):
        for j in range(d):
            ki[o_comb + j] = j
        while True:  # the d-wheel combinations, lexicographic
            for j in range(d):
                ki[o_dig + j] = 0
            while True:  # each chosen wheel's other contacts, the last wheel fastest
                for i in range(n):
                    ki[o_cont + i] = ki[o_start + i]
                for j in range(d):
                    i, dg = ki[o_comb + j], ki[o_dig + j]
                    ki[o_cont + i] = dg if dg < ki[o_start + i] else dg + 1
                for i in range(n):
                    ki[o_side + i] = ki[i]
                for _ in range(_MAX_MODE_ITERS):
                    for i in range(n):
                        m = ki[o_cont + i]
                        ki[o_code + i] = (0 if ki[o_side + i] == 0 else 1) if m == 0 else m + 1
                    slot = _solve_modes(kf, ki, keys, index, tab, gx, gy)
                    if slot < -1:
                        if first < 0:
                            first = -2 - slot
                        if not _want(ki, o_want, -2 - slot):
                            return -2 - first  # as many as one run asks for: these first
                        break  # passed over: whether it holds is known once the table has its solve
                    if slot == -1:
                        break  # a singular impulse system: this contact set has no single solve
                    held = True
                    for i in range(n):
                        if _contact_move(kf, ki, i)[0] != ki[o_code + i]:
                            held = False
                            break
                    moved = False
                    for i in range(n):
                        if _move_motor(kf, ki, i):
                            moved = True
                    if not moved:
                        if held:
                            return 1 if first < 0 else -2 - first
                        break  # the motors hold: the contacts are what fails
                j = d - 1
                while j >= 0:
                    ki[o_dig + j] += 1
                    if ki[o_dig + j] < 3:
                        break
                    ki[o_dig + j] = 0
                    j -= 1
                if j < 0:
                    break
            j = d - 1
            while j >= 0 and ki[o_comb + j] == n - d + j:
                j -= 1
            if j < 0:
                break
            ki[o_comb + j] += 1
            for k in range(j + 1, d):
                ki[o_comb + k] = ki[o_comb + k - 1] + 1
    return 0 if first < 0 else -2 - first


@_helper
def _want(ki: np.ndarray, o_want: int, key: int) -> bool:
    """Keep ``key`` among the search's missing solves (once); False when :data:`WANTED` are kept already."""
    count = ki[o_want]
    for j in range(count):
        if ki[o_want + 1 + j] == key:
            return True
    if count >= WANTED:
        return False
    ki[o_want + 1 + count] = key
    ki[o_want] = count + 1
    return True


@_kernel
def resolve(
    kf: np.ndarray,
    ki: np.ndarray,
    keys: np.ndarray,
    index: np.ndarray,
    tab: np.ndarray,
    flags: np.ndarray,
    gx: float,
    gy: float,
) -> tuple[bool, int]:
    """``SubstepKernels._resolve``: one substep's wheel modes by active-set iteration, then the search if it cycles.

    Reads the substep's ramped setpoints and contact speeds from the period's
    scratch, updates the wheel state (ω, the integrators, the saturation sides,
    the modes, the slid flags; ``flags``) and writes P, N and τ there; returns
    (tipped, missing): ``missing`` is the key of a mode combination the table
    lacks (the wheel state is then left as it was), :data:`SINGULAR` when the
    search found no set and the iteration's own modes are singular (the Python
    loop raises there), or -1. Every array
    is read and written by index: a slice is a view with two atomic reference
    counts, which cost more than the arithmetic here.
    """
    n = int(kf[C_N])
    _, _, _, _, _, _, o_out, o_integ, o_peak, o_P, o_N, o_tau, o_sets, _, o_lo, o_hi, o_wfree, o_jeff, _ = (
        _resolve_offsets(n, int(kf[C_NSUB]))
    )
    o_code, o_side, o_hc = 3 * n + 1, 4 * n + 1, 5 * n + 1
    o_hs = 5 * n + 2 + _MAX_MODE_ITERS
    r, kp, kidt = kf[C_R], kf[C_KP], kf[C_KIDT]
    tau_s, inv_w0 = kf[C_TAU_S], kf[C_INV_W0]
    for i in range(n):
        wi, pk = kf[o_out + i], kf[o_peak + i]
        line = tau_s * (1.0 - abs(wi) * inv_w0)
        if line > pk:
            line = pk
        if wi >= 0:
            kf[o_hi + i], kf[o_lo + i] = line, -pk
        else:
            kf[o_hi + i], kf[o_lo + i] = pk, -line
        ki[o_side + i] = ki[i]
        c = ki[n + i]
        ki[o_code + i] = c if c >= 2 else (0 if ki[o_side + i] == 0 else 1)
    ki[o_hs] = _mode_key(ki, o_side, n, 3)
    t = 0
    settled = False
    while t < _MAX_MODE_ITERS:
        t += 1
        slot = _solve_modes(kf, ki, keys, index, tab, gx, gy)
        if slot < -1:
            return False, -2 - slot
        if slot == -1:
            break  # a singular impulse system (special parameters only): the search skips it
        if t == 1:
            ki[o_hc] = keys[slot]  # the start modes' key, which the solve just looked up
        changed = False
        worst, worst_i, worst_code = 1.0, -1, 0
        for i in range(n):
            c = ki[o_code + i]
            nxt, ratio = _contact_move(kf, ki, i)
            if c <= 1:
                if nxt != c and (ratio > worst or worst_i < 0):
                    worst, worst_i, worst_code = ratio, i, nxt
            elif nxt != c:
                ki[o_code + i] = nxt
                changed = True
            if _move_motor(kf, ki, i):
                changed = True
            if ki[o_code + i] <= 1:
                ki[o_code + i] = 0 if ki[o_side + i] == 0 else 1
        if worst_i >= 0:
            # Slide the most overloaded wheel, against the slip (the others may then hold).
            ki[o_code + worst_i] = worst_code
            changed = True
        if not changed:
            settled = True
            break
        if t < _MAX_MODE_ITERS and _repeats(ki, n, t):
            break  # a cycle: it would run to the cap without settling
    if not settled:
        o_keep = 9 * n + 3 + 2 * _MAX_MODE_ITERS  # after the search's scratch
        for i in range(n):  # the modes the iteration reached, for when the search finds nothing
            ki[o_keep + i], ki[o_keep + n + i] = ki[o_code + i], ki[o_side + i]
        found = _search(kf, ki, keys, index, tab, gx, gy)
        if found < 0:
            return False, -2 - found
        if found == 0:
            for i in range(n):
                ki[o_code + i], ki[o_side + i] = ki[o_keep + i], ki[o_keep + n + i]
            slot = _solve_modes(kf, ki, keys, index, tab, gx, gy)
            if slot < -1:
                return False, -2 - slot
            if slot == -1:
                return False, SINGULAR
    tipped = False
    for i in range(n):
        wn = kf[o_wfree + i] - r * kf[o_P + i] / kf[o_jeff + i]
        sd = ki[o_side + i]
        if sd == 0:
            e = kf[o_sets + i] - wn
            kf[o_tau + i] = kp * e + kf[o_integ + i]
            ii = kf[o_integ + i] + kidt * e
            pk = kf[o_peak + i]
            kf[o_integ + i] = pk if ii > pk else (-pk if ii < -pk else ii)
        else:
            kf[o_tau + i] = kf[o_hi + i] if sd > 0 else kf[o_lo + i]
            flags[1, i] = True
        kf[o_out + i] = wn
        ki[i] = sd
        ki[n + i] = ki[o_code + i]
        ki[2 * n + i] = 1 if ki[o_code + i] >= 2 else 0
        if ki[2 * n + i]:
            flags[0, i] = True
        if kf[o_N + i] < 0.0:
            tipped = True
    return tipped, -1


@_kernel
def period(
    kf: np.ndarray,
    ki: np.ndarray,
    keys: np.ndarray,
    index: np.ndarray,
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
    the fast path's checks. A key returned is a mode combination missing from the
    table; :data:`SINGULAR` says a substep had no mode set to end on.
    Arrays are read and written by index, as in :func:`resolve`.
    """
    n = int(kf[C_N])
    nsub = int(kf[C_NSUB])
    o_a, o_l, o_nc, o_odo, _, g, o_in, o_out, o_vel, o_work = offsets(n, nsub)
    o_ay, o_ak, o_ly = o_a + n, o_a + 2 * n, o_l + n
    o_odo1, o_odo2 = o_odo + n, o_odo + 2 * n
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
    o_w, o_integ, o_odom = o_out, o_out + n, o_out + 2 * n  # ω, integrators, odometry pose
    # ki: saturation sides at 0, wheel modes at n, slid flags at 2n.
    for i in range(n):
        flags[0, i] = flags[1, i] = False
    o = o_work
    o_P, o_N, o_tau, o_Pf, o_Nf, o_tauf = o, o + n, o + 2 * n, o + 3 * n, o + 4 * n, o + 5 * n
    o_wfree, o_rhs, o_wn, o_err = o + 6 * n, o + 7 * n, o + 8 * n, o + 9 * n
    o_sets, o_s, o_ds, o_min = o + 10 * n, o + 11 * n, o + 12 * n, o + 13 * n
    dw_prev = kf[o_in + 2 * n + 3]
    o_s0, o_target, o_peak = o_in + 2 * n + 4, o_in + 3 * n + 4, o_in + 4 * n + 4
    c = o_in + 5 * n + 4
    vxw, vyw, wz, th = kf[c], kf[c + 1], kf[c + 2], kf[c + 3]
    for i in range(n):
        kf[o_ds + i] = kf[o_target + i] - kf[o_s0 + i]
        kf[o_min + i] = _INF
        kf[o_P + i] = kf[o_N + i] = kf[o_tau + i] = 0.0
    tipped = False
    o_v = o_P  # where the substep's P, N and τ are: the resolved ones, or the fast path's (at o_Pf)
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
            kf[o_sets + i] = kf[o_s0 + i] + kf[o_ds + i] * frac
            kf[o_s + i] = kf[o_a + i] * ux + kf[o_ay + i] * uy + kf[o_ak + i] * wz
            if ki[2 * n + i] != 0 or ki[i] != 0:
                fast = False
        if fast:
            for i in range(n):
                kf[o_wfree + i] = (jw * kf[o_w + i] + dt * (kp * kf[o_sets + i] + kf[o_integ + i])) * inv_ju
                kf[o_rhs + i] = r * kf[o_wfree + i] - kf[o_s + i]
            for i in range(n):
                kf[o_Pf + i] = _row_terms(tab, 0, i, kf, o_rhs, n) if unrolled else _row_sum(tab, 0, i, kf, o_rhs, n)
            if unrolled:
                ax = _sum(gx, kf, o_a, kf, o_Pf, n) * inv_mdt
                ay = _sum(gy, kf, o_ay, kf, o_Pf, n) * inv_mdt
            else:
                ax = (gx + _sum(0.0, kf, o_a, kf, o_Pf, n)) * inv_mdt
                ay = (gy + _sum(0.0, kf, o_ay, kf, o_Pf, n)) * inv_mdt
            for i in range(n):
                Ni = kf[o_nc + i] + kf[o_l + i] * ax + kf[o_ly + i] * ay
                kf[o_Nf + i] = Ni
                p = kf[o_Pf + i]
                # The unrolled loop asks "within μ_s N dt?" (a NaN is not), the generic "beyond it?".
                if not (abs(p) <= mus_dt * Ni) if unrolled else abs(p) > mus_dt * Ni:
                    fast = False
                    break
        if fast:
            for i in range(n):
                wn = kf[o_wfree + i] - r_ju * kf[o_Pf + i]
                kf[o_wn + i] = wn
                e = kf[o_sets + i] - wn
                kf[o_err + i] = e
                kf[o_tauf + i] = kp * e + kf[o_integ + i]
            for i in range(n):
                t, wi, pk = kf[o_tauf + i], kf[o_w + i], kf[o_peak + i]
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
                pk = kf[o_peak + i]
                ii = kf[o_integ + i] + kidt * kf[o_err + i]
                kf[o_integ + i] = pk if ii > pk else (-pk if ii < -pk else ii)
                kf[o_w + i] = kf[o_wn + i]
            o_v = o_Pf
        else:
            tip, missing = resolve(kf, ki, keys, index, tab, flags, gx, gy)
            if missing >= 0:
                return missing
            if missing == SINGULAR:
                return SINGULAR
            tipped = tipped or tip
            o_v = o_P
        for i in range(n):
            if kf[o_v + n + i] < kf[o_min + i]:
                kf[o_min + i] = kf[o_v + n + i]
        if unrolled:
            dw_prev = _terms(kf, o_ak, kf, o_v, n) * inv_I
            ux += _terms(kf, o_a, kf, o_v, n) * inv_m
            uy += _terms(kf, o_ay, kf, o_v, n) * inv_m
        else:
            fx = _sum(0.0, kf, o_a, kf, o_v, n)
            fy = _sum(0.0, kf, o_ay, kf, o_v, n)
            dw_prev = _sum(0.0, kf, o_ak, kf, o_v, n) * inv_I
            ux += fx * inv_m
            uy += fy * inv_m
        wz += dw_prev
        vxw = ct * ux - st * uy
        vyw = st * ux + ct * uy
        v = o_vel + 3 * k
        kf[v], kf[v + 1], kf[v + 2] = vxw, vyw, wz
        th += wz * dt
        if unrolled:
            ovx, ovy, ow = _terms(kf, o_odo, kf, o_w, n), _terms(kf, o_odo1, kf, o_w, n), _terms(kf, o_odo2, kf, o_w, n)
            hm = kf[o_odom + 2] + ow * half_dt
        else:
            ovx = _sum(0.0, kf, o_odo, kf, o_w, n)
            ovy = _sum(0.0, kf, o_odo1, kf, o_w, n)
            ow = _sum(0.0, kf, o_odo2, kf, o_w, n)
            hm = kf[o_odom + 2] + 0.5 * ow * dt
        ch, sh = math.cos(hm), math.sin(hm)
        kf[o_odom] += (ch * ovx - sh * ovy) * dt
        kf[o_odom + 1] += (sh * ovx + ch * ovy) * dt
        kf[o_odom + 2] += ow * dt
    kf[o_out + 2 * n + 3] = dw_prev
    ki[3 * n] = 1 if tipped else 0
    inv_dt = kf[C_INV_DT]
    t = 9 + 5 * n
    for i in range(n):
        rep[9 + i] = kf[o_w + i]
        rep[9 + n + i] = kf[o_v + n + i]
        rep[9 + 2 * n + i] = kf[o_v + i] * inv_dt if unrolled else kf[o_v + i] / dt
        rep[9 + 3 * n + i] = kf[o_v + 2 * n + i]
        rep[9 + 4 * n + i] = kf[o_min + i]
    rep[t], rep[t + 1], rep[t + 2] = kf[o_odom], kf[o_odom + 1], kf[o_odom + 2]
    # The odometry twist as Simulator._odom_twist sums it.
    rep[t + 3] = _sum(0.0, kf, o_odo, kf, o_w, n)
    rep[t + 4] = _sum(0.0, kf, o_odo1, kf, o_w, n)
    rep[t + 5] = _sum(0.0, kf, o_odo2, kf, o_w, n)
    return OK
