"""The simulator's substep kernels: stick/slip and motor-envelope resolution, one period at a time.

:class:`SubstepKernels` is the part of :class:`kiwi_env.sim.Simulator` that
integrates one control period in 2 ms substeps (see that module's docstring
for the physics): ``_simulate3`` is the unrolled fast path for three wheels,
``_simulate`` the general one, ``_resolve`` settles the wheel modes of a
substep that leaves the all-rolling fast path (``_search_modes`` where its
iteration cycles). They work on the plain floats
and tuples that ``Simulator._prepare`` precomputes (declared, with the cached
mode solves and the grip lookup the kernels call, in
:mod:`kiwi_env.substep_state`); the world itself (the pymunk space, contacts,
reset, the report) lives in :mod:`kiwi_env.sim`.

These Python loops are the specification. ``_advance`` runs a period through
their compiled twins in :mod:`kiwi_env.substeps_numba` when numba is there
(:func:`compiled_kernels`, ``KIWI_KERNELS``), bit for bit the same, and hands
back to them what the twins leave out: the rest of a period once pymunk
resolves a contact, and grip patches.
"""

from __future__ import annotations

import itertools
import math
import operator
import os
import warnings
from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np
import pymunk

from kiwi_env.flight import FreeFlight

# pymunk's raw Chipmunk functions: the property wrappers build a Vec2d per call, several
# times the cost of the raw call; the hot loop reads and writes the chassis state every substep.
_cp = pymunk.cp
_MAX_MODE_ITERS = 12
#: The compiled period kernel's answers besides a missing mode solve's key: the period is done; a substep had no
#: mode set to end on (the search found none and the iteration's own modes have a singular solve).
_OK, _SINGULAR = -1, -2

#: The environment variable that picks the kernels (shared with the shields' compiled kernels).
KERNELS_ENV = "KIWI_KERNELS"
KERNEL_CHOICES = ("auto", "numba", "reference")
_compiled: ModuleType | None = None
_numba_missing = False


def compiled_kernels() -> ModuleType | None:
    """The compiled substep kernels (:mod:`kiwi_env.substeps_numba`), or None for the Python loops.

    ``KIWI_KERNELS`` chooses: ``reference`` runs the Python loops (the
    specification), ``numba`` the compiled kernels (an ImportError without
    numba), unset or ``auto`` the compiled kernels when numba imports, else the
    Python loops with one warning per process. Read when a simulator is built.

    Raises:
        ValueError: ``KIWI_KERNELS`` holds something else (the message lists the choices).
    """
    global _compiled, _numba_missing
    choice = os.environ.get(KERNELS_ENV, "").strip().lower() or "auto"
    if choice not in KERNEL_CHOICES:
        raise ValueError(f"{KERNELS_ENV}={choice!r} is not a kernel choice; choose one of: {', '.join(KERNEL_CHOICES)}")
    if choice == "reference":
        return None
    if _compiled is None and (choice == "numba" or not _numba_missing):
        try:
            from kiwi_env import substeps_numba
        except ImportError as exc:
            if choice == "numba":
                raise ImportError(f"{KERNELS_ENV}=numba needs numba: pip install 'kiwi-reserve[fast]'") from exc
            if not _numba_missing:
                warnings.warn(
                    f"numba is not importable ({exc}): the simulator runs its Python substep loops, "
                    "several times slower; pip install 'kiwi-reserve[fast]' for the compiled kernels",
                    RuntimeWarning,
                    stacklevel=3,
                )
            _numba_missing = True
            return None
        _compiled = substeps_numba
    return _compiled


class SubstepKernels(FreeFlight):
    """Mixin of :class:`kiwi_env.sim.Simulator`: the substep loops (their inputs are declared in the base)."""

    def _advance(self, target: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, bool]:
        """One control period towards ``target``: the compiled kernel where it applies, else the Python loop.

        Returns the report buffer of :meth:`kiwi_env.sim.Simulator.step` from index 9 on
        (ω, loads, forces, torques, smallest loads, odometry pose and twist; the
        pose, twist and acceleration before them are the caller's), the (2, n)
        slid and saturated flags, and whether the robot tipped. Grip patches take the
        Python loop (the kernels leave the world out, and a patch is found from the pose),
        and so does a period after one with a contact: a chassis pressed against a wall
        touches it every substep, which would void the kernel's run each time.
        """
        contacts = self._contacts
        if self._kernels is not None and not self._patches and not self._touching:
            out = self._advance_compiled(target)
        else:
            out = self._buffers(self._simulate3(target) if self._unrolled else self._simulate(target))
        self._touching = self._contacts != contacts
        return out

    def _buffers(self, result: tuple) -> tuple[np.ndarray, np.ndarray, bool]:
        """The Python loop's lists as :meth:`_advance` returns them."""
        sliding, saturated, loads, forces, torques, min_load, tipped = result
        head = [0.0] * 9  # pose, twist, acceleration: the caller's
        rep = np.array([*head, *self._w, *loads, *forces, *torques, *min_load, *self._odom, *self._odom_twist()])
        return rep, np.array([sliding, saturated]), tipped

    def _advance_compiled(self, target: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, bool]:
        """The period in the compiled kernel, its chassis velocities replayed into pymunk substep by substep.

        pymunk integrates the pose and finds the contacts exactly as under the Python
        loop. If it resolves a contact, the kernel's later substeps are void: the
        kernel runs again up to the contact and the Python loop finishes the period.
        """
        n, nsub = self._n, self.config.substeps
        body = self._body._body
        v = _cp.cpBodyGetVelocity(body)
        a0 = _cp.cpBodyGetAngle(body)
        kf, ki, o_in, o_out = self._kf, self._ki, self._k_in, self._k_out
        kf[o_in:o_out] = [
            *self._w,
            *self._integ,
            *self._odom,
            self._dw_prev,
            *self._set_prev,
            *target,
            *self._peak,
            v.x,
            v.y,
            _cp.cpBodyGetAngularVelocity(body),
            a0,
            *self._sat_side,
            *self._codes,
            *self._was_sliding,
        ]
        rep = np.empty(15 + 5 * n)
        flags = np.empty((2, n), dtype=bool)
        self._run_kernel(nsub, rep, flags)
        if self._can_fly and self._fly(self._k_vel, nsub, a0):
            return rep, flags, self._commit(kf[o_out : self._k_vel].tolist(), ki[: 3 * n + 1].tolist())
        f = kf[o_out : self._k_end].tolist()
        done = self._replay(f[2 * n + 4 :])
        if done < nsub:
            self._run_kernel(done, rep, flags)
            self._commit(kf[o_out : self._k_end].tolist(), ki[: 3 * n + 1].tolist())
            carry = (flags[0].tolist(), flags[1].tolist(), rep[9 + 4 * n : 9 + 5 * n].tolist(), bool(ki[3 * n]))
            loop = self._simulate3 if self._unrolled else self._simulate
            return self._buffers(loop(target, done, carry))
        tipped = self._commit(f, ki[: 3 * n + 1].tolist())
        return rep, flags, tipped

    def _run_kernel(self, limit: int, rep: np.ndarray, flags: np.ndarray) -> None:
        """The kernel over ``limit`` substeps, adding the mode solves it asks for until it has them all.

        Raises:
            numpy.linalg.LinAlgError: a substep had no mode set to end on (the search
                found none and the iteration's own modes have a singular solve), where
                the Python loop raises it too.
        """
        kern = self._kernels.period  # type: ignore[union-attr]
        o_want = self._k_want
        args = (limit, self._unrolled, rep, flags)
        while (key := kern(self._kf, self._ki, self._k_keys, self._k_index, self._k_tab, *args)) >= 0:
            # A search asks for every solve it passed over (the key it returns is the first of them).
            wanted = [int(key), *self._ki[o_want + 1 : o_want + 1 + self._ki[o_want]].tolist()]
            self._ki[o_want] = 0
            for k in dict.fromkeys(wanted):
                if k not in self._k_keys:
                    self._add_solve(k)
        if key == _SINGULAR:
            raise np.linalg.LinAlgError("Singular matrix (no wheel-mode set holds, and the iteration's is singular)")

    def _add_solve(self, key: int) -> None:
        """Put the mode combination ``key`` (Σ code_i 5^i) into the kernels' table, solved by :meth:`_solver`."""
        n = self._n
        codes = tuple((key // 5**i) % 5 for i in range(n))
        try:
            inv: Any = self._solver((codes, self._mus_nominal[0]))
        except np.linalg.LinAlgError:
            inv = np.full((n, n), np.nan)  # singular: the kernels' iteration and search skip it
        free = np.flatnonzero(self._k_keys < 0)
        if free.size <= 1:  # keep one -1 after the last entry: it ends the kernels' search
            size = len(self._k_keys)
            self._k_keys = np.concatenate([self._k_keys, np.full(size, -1, dtype=np.int64)])
            self._k_tab = np.concatenate([self._k_tab, np.zeros_like(self._k_tab)])
            free = np.flatnonzero(self._k_keys < 0)
        slot = int(free[0])
        self._k_tab[slot] = inv
        self._k_keys[slot] = key
        self._k_index = self._kernels.index_insert(self._k_keys, self._k_index, slot)  # type: ignore[union-attr]

    def _replay(self, vel: list[float]) -> int:
        """Set each substep's chassis velocity and step pymunk; returns the substeps done (fewer after a contact)."""
        body, space, dt = self._body._body, self._space._space, self.config.sim_dt
        setv, setw, cpstep = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity, _cp.cpSpaceStep
        contacts = self._contacts
        done = 0
        it = iter(vel)
        for vx, vy, wz in zip(it, it, it, strict=True):
            setv(body, (vx, vy))
            setw(body, wz)
            cpstep(space, dt)
            done += 1
            if self._contacts != contacts:
                break
        return done

    def _commit(self, f: list[float], i: list[int]) -> bool:
        """Take the kernel's end state (its outputs as lists); returns tipped."""
        n = self._n
        self._w, self._integ, self._odom = f[:n], f[n : 2 * n], f[2 * n : 2 * n + 3]
        self._dw_prev = f[2 * n + 3]
        self._sat_side, self._codes = i[:n], i[n : 2 * n]
        self._was_sliding = [b != 0 for b in i[2 * n : 3 * n]]
        return i[3 * n] != 0

    def _setup_kernels(self) -> None:
        """The compiled kernels' workspaces (constants written) and mode-solve table (after ``_prepare``)."""
        kern = self._kernels
        if kern is None:
            return
        n, nsub = self._n, self.config.substeps
        size_f, size_i = kern.sizes(n, nsub)
        self._kf = np.zeros(size_f)
        self._ki = np.zeros(size_i, dtype=np.int64)
        kern.pack_constants(self, self._kf)
        offsets = kern.offsets.py_func(n, nsub)
        self._k_in, self._k_out, self._k_vel = offsets[6], offsets[7], offsets[8]
        self._k_want = kern.wanted_offset.py_func(n)  # the search's missing solves: a count, then their keys
        self._k_end = offsets[8] + 3 * nsub  # the outputs end after the substeps' velocities
        from kiwi_env.flight_numba import flight  # numba is there: the kernels are

        self._flight_kernel = flight
        self._can_fly = self._cog == (0.0, 0.0)
        self._k_keys = np.full(8, -1, dtype=np.int64)
        self._k_tab = np.zeros((8, n, n))
        self._k_keys[0] = 0  # all rolling: the fast path's solve, first in the table
        self._k_tab[0] = self._inv_roll
        self._k_index = kern.index_insert(self._k_keys, np.full(16, -1, dtype=np.int64), 0)
        mus = self._mus_nominal[0]
        for codes, m in list(self._solves):  # what simulators of this robot solved before
            if m == mus and any(codes):
                self._add_solve(sum(c * 5**i for i, c in enumerate(codes)))
        # No substeps: numba compiles or loads the kernel now, when the simulator is built, not in a first step.
        self._run_kernel(0, np.empty(15 + 5 * n), np.empty((2, n), dtype=bool))

    def _odom_twist(self, w: Sequence[float] | None = None) -> list[float]:
        """The twist the wheel odometry reads from wheel speeds ``w`` (default: the current ones)."""
        speeds = self._w if w is None else w
        return [sum(map(operator.mul, row, speeds)) for row in self._odo]

    def _simulate(self, target: tuple[float, ...], start: int = 0, carry: tuple | None = None) -> tuple:
        """The substep loop (see the module docstring); returns per-step wheel data.

        The common substep (every wheel was rolling and no motor saturated) takes a
        fast path: one solve with the all-rolling inverse, then a check that no
        wheel needs more than μ_s N dt and every PI torque lies in the envelope.
        Anything else goes to :meth:`_resolve`, which settles the wheel modes.

        ``start`` and ``carry`` (sliding, saturated, smallest loads, tipped so far)
        resume a period at a substep (after a compiled kernel's first substeps).
        """
        cfg = self.config
        n, nsub, dt = self._n, cfg.substeps, cfg.sim_dt
        body = self._body._body
        space = self._space._space
        getv, getw, geta = _cp.cpBodyGetVelocity, _cp.cpBodyGetAngularVelocity, _cp.cpBodyGetAngle
        setv, setw, cpstep = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity, _cp.cpSpaceStep
        cos, sin, mul = math.cos, math.sin, operator.mul
        A, Ax, Ay, Ak, Nc, L = self._A, self._Ax, self._Ay, self._Ak, self._Nc, self._L
        inv_m, inv_I, r = self._inv_m, self._inv_I, self._r
        inv_ju, r_ju = 1.0 / self._j_unsat, r / self._j_unsat
        kp, kidt = cfg.speed_kp, cfg.speed_ki * dt
        G = self._G
        mus_dt = self._mu_s * dt
        mot = self._spec.motor
        tau_s, inv_w0 = mot.stall_torque, 1.0 / mot.no_load_speed
        r0, r1, r2 = self._odo
        inv_mdt = inv_m / dt
        inv_roll = self._inv_roll
        jw = self._jw
        w, integ, sat_side, was = self._w, self._integ, self._sat_side, self._was_sliding
        s0 = self._set_prev
        ds = [t - a for t, a in zip(target, s0, strict=True)]
        sliding, saturated, min_load, tipped = carry or ([False] * n, [False] * n, [math.inf] * n, False)
        odom = self._odom
        patches = bool(self._patches)
        dw_prev = self._dw_prev
        # The chassis state is read in the first substep and then only after pymunk resolved a contact.
        contacts = -1
        P = N = tau = [0.0] * n
        for k in range(start, nsub):
            if self._contacts != contacts:
                contacts = self._contacts
                v = getv(body)
                vxw, vyw = v.x, v.y
                wz = getw(body)
                th = geta(body)
                peak = self._peak  # a bumper stop cuts the drives
            # Body axes at the END of the substep (pymunk turns the body by ω_new dt after we
            # set the velocity): rolling then holds in the frame the next substep sees, and the
            # centripetal ω × v force is a traction impulse like any other.
            th_end = th + (wz + dw_prev) * dt
            ct, st = cos(th_end), sin(th_end)
            ux = ct * vxw + st * vyw
            uy = -st * vxw + ct * vyw
            if G is not None:
                # Roller axis: free rolling with a small viscous force (explicit; c dt / m is ~1e-4).
                g0, g1, g2 = G
                gx = g0[0] * ux + g0[1] * uy + g0[2] * wz
                gy = g1[0] * ux + g1[1] * uy + g1[2] * wz
                gz = g2[0] * ux + g2[1] * uy + g2[2] * wz
                ux += gx * inv_m
                uy += gy * inv_m
                wz += gz * inv_I
            else:
                gx = gy = 0.0
            frac = (k + 1) / nsub
            sets = [a + d * frac for a, d in zip(s0, ds, strict=True)]
            s = [ax * ux + ay * uy + ak * wz for ax, ay, ak in A]
            fast = not (patches or any(was) or any(sat_side))
            if fast:
                wfree = [(jw * wi + dt * (kp * si + ii)) * inv_ju for wi, si, ii in zip(w, sets, integ, strict=True)]
                rhs = [r * f - c for f, c in zip(wfree, s, strict=True)]
                P = [sum(map(mul, row, rhs)) for row in inv_roll]
                # Loads from the chassis' actual acceleration under these impulses.
                ax_ = (gx + sum(map(mul, Ax, P))) * inv_mdt
                ay_ = (gy + sum(map(mul, Ay, P))) * inv_mdt
                N = [c + lx * ax_ + ly * ay_ for c, (lx, ly) in zip(Nc, L, strict=True)]
                for p, ni in zip(P, N, strict=True):
                    if abs(p) > mus_dt * ni:
                        fast = False
                        break
            if fast:
                wn = [f - r_ju * p for f, p in zip(wfree, P, strict=True)]
                err = [a - b for a, b in zip(sets, wn, strict=True)]
                tau = [kp * e + ii for e, ii in zip(err, integ, strict=True)]
                for t, wi, pk in zip(tau, w, peak, strict=True):
                    # Outside the envelope (mechanics.torque_bounds): the current limit on either
                    # side, the torque–speed line only when motoring.
                    if t > pk or t < -pk or ((t > 0) == (wi >= 0) and abs(t) > tau_s * (1.0 - abs(wi) * inv_w0)):
                        fast = False
                        break
            if fast:
                for i, (e, pk) in enumerate(zip(err, peak, strict=True)):
                    ii = integ[i] + kidt * e
                    integ[i] = pk if ii > pk else (-pk if ii < -pk else ii)
                w[:] = wn
            else:
                P, N, tau, tip = self._resolve(sets, s, gx, gy, sliding, saturated)
                tipped = tipped or tip
            min_load = list(map(min, min_load, N))
            fx = sum(map(mul, Ax, P))
            fy = sum(map(mul, Ay, P))
            dw_prev = sum(map(mul, Ak, P)) * inv_I
            ux += fx * inv_m
            uy += fy * inv_m
            wz += dw_prev
            vxw = ct * ux - st * uy
            vyw = st * ux + ct * uy
            setv(body, (vxw, vyw))
            setw(body, wz)
            th += wz * dt  # what pymunk's integrator does (re-read after a contact and every step)
            # Wheel odometry (midpoint heading), as the base driver integrates encoder speeds.
            ovx = sum(map(mul, r0, w))
            ovy = sum(map(mul, r1, w))
            ow = sum(map(mul, r2, w))
            hm = odom[2] + 0.5 * ow * dt
            ch, sh = cos(hm), sin(hm)
            odom[0] += (ch * ovx - sh * ovy) * dt
            odom[1] += (sh * ovx + ch * ovy) * dt
            odom[2] += ow * dt
            cpstep(space, dt)
        self._dw_prev = dw_prev
        forces = [p / dt for p in P]
        return sliding, saturated, N, forces, tau, min_load, tipped

    def _simulate3(self, target: tuple[float, ...], start: int = 0, carry: tuple | None = None) -> tuple:
        """:meth:`_simulate` unrolled for three wheels (the kiwi drive): same physics, same order.

        Python spends several times longer on a 3-element comprehension than on the
        same sum written out, so the fast path keeps every per-wheel quantity in a local.
        """
        cfg = self.config
        nsub, dt = cfg.substeps, cfg.sim_dt
        body = self._body._body
        space = self._space._space
        getv, getw, geta = _cp.cpBodyGetVelocity, _cp.cpBodyGetAngularVelocity, _cp.cpBodyGetAngle
        setv, setw, cpstep = _cp.cpBodySetVelocity, _cp.cpBodySetAngularVelocity, _cp.cpSpaceStep
        cos, sin = math.cos, math.sin
        (a0x, a0y, a0k), (a1x, a1y, a1k), (a2x, a2y, a2k) = self._A
        n0, n1, n2 = self._Nc
        (l0x, l0y), (l1x, l1y), (l2x, l2y) = self._L
        (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = self._inv_roll
        (o00, o01, o02), (o10, o11, o12), (o20, o21, o22) = self._odo
        inv_m, inv_I, r = self._inv_m, self._inv_I, self._r
        inv_ju, r_ju = 1.0 / self._j_unsat, r / self._j_unsat
        jw = self._jw
        kp, kidt = cfg.speed_kp, cfg.speed_ki * dt
        G = self._G
        mus_dt = self._mu_s * dt
        mot = self._spec.motor
        tau_s, inv_w0 = mot.stall_torque, 1.0 / mot.no_load_speed
        inv_mdt = inv_m / dt
        w, integ, sat_side, was = self._w, self._integ, self._sat_side, self._was_sliding
        w0, w1, w2 = w
        i0, i1, i2 = integ
        q0, q1, q2 = self._set_prev
        d0, d1, d2 = target[0] - q0, target[1] - q1, target[2] - q2
        sliding, saturated, (mn0, mn1, mn2), tipped = carry or ([False] * 3, [False] * 3, [math.inf] * 3, False)
        odom = self._odom
        ox, oy, oth = odom
        patches = bool(self._patches)
        slow = patches or any(was) or any(sat_side)
        dw_prev = self._dw_prev
        contacts = -1  # the chassis state is read in the first substep, then only after a contact (see _simulate)
        P0 = P1 = P2 = N0 = N1 = N2 = T0 = T1 = T2 = 0.0
        half_dt = 0.5 * dt
        for k in range(start, nsub):
            if self._contacts != contacts:
                contacts = self._contacts
                v = getv(body)
                vxw, vyw = v.x, v.y
                wz = getw(body)
                th = geta(body)
                p0, p1, p2 = self._peak  # a bumper stop cuts the drives
            th_end = th + (wz + dw_prev) * dt  # see _simulate
            ct, st = cos(th_end), sin(th_end)
            ux = ct * vxw + st * vyw
            uy = -st * vxw + ct * vyw
            if G is not None:
                g0, g1, g2 = G
                gx = g0[0] * ux + g0[1] * uy + g0[2] * wz
                gy = g1[0] * ux + g1[1] * uy + g1[2] * wz
                gz = g2[0] * ux + g2[1] * uy + g2[2] * wz
                ux += gx * inv_m
                uy += gy * inv_m
                wz += gz * inv_I
            else:
                gx = gy = 0.0
            frac = (k + 1) / nsub
            e0, e1, e2 = q0 + d0 * frac, q1 + d1 * frac, q2 + d2 * frac  # the ramped setpoints
            s0 = a0x * ux + a0y * uy + a0k * wz
            s1 = a1x * ux + a1y * uy + a1k * wz
            s2 = a2x * ux + a2y * uy + a2k * wz
            fast = not slow
            if fast:
                f0 = (jw * w0 + dt * (kp * e0 + i0)) * inv_ju
                f1 = (jw * w1 + dt * (kp * e1 + i1)) * inv_ju
                f2 = (jw * w2 + dt * (kp * e2 + i2)) * inv_ju
                b0, b1, b2 = r * f0 - s0, r * f1 - s1, r * f2 - s2
                P0 = m00 * b0 + m01 * b1 + m02 * b2
                P1 = m10 * b0 + m11 * b1 + m12 * b2
                P2 = m20 * b0 + m21 * b1 + m22 * b2
                ax = (gx + a0x * P0 + a1x * P1 + a2x * P2) * inv_mdt
                ay = (gy + a0y * P0 + a1y * P1 + a2y * P2) * inv_mdt
                N0 = n0 + l0x * ax + l0y * ay
                N1 = n1 + l1x * ax + l1y * ay
                N2 = n2 + l2x * ax + l2y * ay
                fast = abs(P0) <= mus_dt * N0 and abs(P1) <= mus_dt * N1 and abs(P2) <= mus_dt * N2
                if fast:
                    wn0, wn1, wn2 = f0 - r_ju * P0, f1 - r_ju * P1, f2 - r_ju * P2
                    T0 = kp * (e0 - wn0) + i0
                    T1 = kp * (e1 - wn1) + i1
                    T2 = kp * (e2 - wn2) + i2
                    # Inside the envelope: the current limit either way, the torque–speed line when motoring.
                    fast = (
                        -p0 <= T0 <= p0
                        and -p1 <= T1 <= p1
                        and -p2 <= T2 <= p2
                        and ((T0 > 0) != (w0 >= 0) or abs(T0) <= tau_s * (1.0 - abs(w0) * inv_w0))
                        and ((T1 > 0) != (w1 >= 0) or abs(T1) <= tau_s * (1.0 - abs(w1) * inv_w0))
                        and ((T2 > 0) != (w2 >= 0) or abs(T2) <= tau_s * (1.0 - abs(w2) * inv_w0))
                    )
                    if fast:
                        i0 += kidt * (e0 - wn0)
                        i1 += kidt * (e1 - wn1)
                        i2 += kidt * (e2 - wn2)
                        i0 = p0 if i0 > p0 else (-p0 if i0 < -p0 else i0)
                        i1 = p1 if i1 > p1 else (-p1 if i1 < -p1 else i1)
                        i2 = p2 if i2 > p2 else (-p2 if i2 < -p2 else i2)
                        w0, w1, w2 = wn0, wn1, wn2
            if not fast:
                w[0], w[1], w[2] = w0, w1, w2
                integ[0], integ[1], integ[2] = i0, i1, i2
                P, N, tau, tip = self._resolve([e0, e1, e2], [s0, s1, s2], gx, gy, sliding, saturated)
                P0, P1, P2 = P
                N0, N1, N2 = N
                T0, T1, T2 = tau
                w0, w1, w2 = w
                i0, i1, i2 = integ
                tipped = tipped or tip
                slow = patches or any(was) or any(sat_side)
            if mn0 > N0:
                mn0 = N0
            if mn1 > N1:
                mn1 = N1
            if mn2 > N2:
                mn2 = N2
            dw_prev = (a0k * P0 + a1k * P1 + a2k * P2) * inv_I
            ux += (a0x * P0 + a1x * P1 + a2x * P2) * inv_m
            uy += (a0y * P0 + a1y * P1 + a2y * P2) * inv_m
            wz += dw_prev
            vxw = ct * ux - st * uy
            vyw = st * ux + ct * uy
            setv(body, (vxw, vyw))
            setw(body, wz)
            th += wz * dt
            # Wheel odometry (midpoint heading).
            ovx = o00 * w0 + o01 * w1 + o02 * w2
            ovy = o10 * w0 + o11 * w1 + o12 * w2
            ow = o20 * w0 + o21 * w1 + o22 * w2
            hm = oth + ow * half_dt
            ch, sh = cos(hm), sin(hm)
            ox += (ch * ovx - sh * ovy) * dt
            oy += (sh * ovx + ch * ovy) * dt
            oth += ow * dt
            cpstep(space, dt)
        w[0], w[1], w[2] = w0, w1, w2
        integ[0], integ[1], integ[2] = i0, i1, i2
        odom[0], odom[1], odom[2] = ox, oy, oth
        self._dw_prev = dw_prev
        inv_dt = 1.0 / dt
        return (
            sliding,
            saturated,
            [N0, N1, N2],
            [P0 * inv_dt, P1 * inv_dt, P2 * inv_dt],
            [T0, T1, T2],
            [mn0, mn1, mn2],
            tipped,
        )

    def _resolve(
        self,
        sets: list[float],
        s: list[float],
        gx: float,
        gy: float,
        sliding: list[bool],
        saturated: list[bool],
    ) -> tuple[list[float], list[float], list[float], bool]:
        """One substep's wheel modes, settled by active-set iteration; updates the wheel state.

        Starting from the last substep's modes: solve, compute the loads, slide the
        most overloaded rolling wheel (against its slip, with μ_k N dt), let a
        sliding wheel roll again when kinetic friction would reverse its slip
        within the substep, lift a wheel whose load is negative, move motors onto
        or off the envelope, and repeat until nothing changes. The iteration changes
        several wheels in a pass, so it can cycle between mode sets next to the
        consistent one: after ``_MAX_MODE_ITERS`` solves without settling (or at a
        singular solve), :meth:`_search_modes` finds the consistent set nearest the
        last substep's (if it finds none, the substep ends on the modes the
        iteration reached, solved). Returns (P, N, τ, tipped).
        """
        n, _, r, kp, kidt, *_ = self._resolve_consts
        rng = range(n)
        peak = self._peak
        w, integ, sat_side, was = self._w, self._integ, self._sat_side, self._was_sliding
        bounds = self._mode_bounds()
        lo, hi, _, _ = bounds
        # Warm start: the last substep's modes (a sliding wheel keeps sliding unless its slip reverses).
        side = list(sat_side)
        code = [c if c >= 2 else (0 if sd == 0 else 1) for c, sd in zip(self._codes, side, strict=True)]
        P, N = [0.0] * n, [0.0] * n
        wfree, jeff, rhs = [0.0] * n, [0.0] * n, [0.0] * n
        out = (P, N, wfree, jeff, rhs)
        settled = False
        for _ in range(_MAX_MODE_ITERS):
            try:
                self._mode_solve(code, side, sets, s, gx, gy, bounds, out)
            except np.linalg.LinAlgError:
                break  # a singular impulse system (special parameters only): the search skips it
            changed = False
            worst, worst_i, worst_code = 1.0, -1, 0
            for i in rng:
                c = code[i]
                nxt, ratio = self._contact_move(i, code, side, s, bounds, out)
                if c <= 1:
                    if nxt != c and (ratio > worst or worst_i < 0):
                        worst, worst_i, worst_code = ratio, i, nxt
                elif nxt != c:
                    code[i] = nxt
                    changed = True
                if self._move_motor(i, side, sets, bounds, out):
                    changed = True
                if code[i] <= 1:
                    code[i] = 0 if side[i] == 0 else 1
            if worst_i >= 0:
                # Slide the most overloaded wheel, against the slip (the others may then hold).
                code[worst_i] = worst_code
                changed = True
            if not changed:
                settled = True
                break
        if not settled:
            found = self._search_modes(sets, s, gx, gy, bounds, out)
            if found is None:
                self._mode_solve(code, side, sets, s, gx, gy, bounds, out)  # raises if these are singular
            else:
                code, side = found
        tau = [0.0] * n
        tipped = False
        for i in rng:
            wn = wfree[i] - r * P[i] / jeff[i]
            sd = side[i]
            if sd == 0:
                e = sets[i] - wn
                tau[i] = kp * e + integ[i]
                ii = integ[i] + kidt * e
                pk = peak[i]
                integ[i] = pk if ii > pk else (-pk if ii < -pk else ii)
            else:
                tau[i] = hi[i] if sd > 0 else lo[i]  # conditional integration: a saturated drive does not wind up
                saturated[i] = True
            w[i] = wn
            sat_side[i] = sd
            self._codes[i] = code[i]
            was[i] = code[i] >= 2
            if was[i]:
                sliding[i] = True
            if N[i] < 0.0:
                tipped = True
        return P, N, tau, tipped

    def _mode_bounds(self) -> tuple[list[float], list[float], tuple[float, ...], tuple[float, ...]]:
        """The substep's (lo, hi, μ_k, μ_s) per wheel: the motor envelope at the wheel's speed, the grip under it."""
        n, peak, w = self._n, self._peak, self._w
        if self._patches:
            grip = self._grip()
            mus_k = tuple(self._mu_k * g for g in grip)
            mus_s = tuple(self._mu_s * g for g in grip)
        else:
            mus_k, mus_s = self._mus_nominal
        tau_s, inv_w0 = self._line
        lo, hi = [0.0] * n, [0.0] * n
        for i in range(n):
            # Motor envelope at the substep's start speed (mechanics.torque_bounds, per wheel).
            wi, pk = w[i], peak[i]
            line = tau_s * (1.0 - abs(wi) * inv_w0)
            if line > pk:
                line = pk
            if wi >= 0:
                hi[i], lo[i] = line, -pk
            else:
                hi[i], lo[i] = pk, -line
        return lo, hi, mus_k, mus_s

    def _mode_solve(
        self,
        code: list[int],
        side: list[int],
        sets: list[float],
        s: list[float],
        gx: float,
        gy: float,
        bounds: tuple,
        out: tuple[list[float], ...],
    ) -> None:
        """Solve the substep under one mode set: each wheel's free speed and inertia, the impulses P, the loads N.

        ``code`` and ``side`` are the wheel modes and motor sides (:meth:`SubstepState._solver`'s
        codes); ``bounds`` = (lo, hi, μ_k, μ_s) per wheel; ``out`` = (P, N, wfree, jeff, rhs),
        written in place.
        """
        n, dt, r, kp, _, jw, j_unsat, inv_mdt = self._resolve_consts
        A, Nc, L, inv_m = self._A, self._Nc, self._L, self._inv_m
        w, integ = self._w, self._integ
        lo, hi, mus_k, _ = bounds
        P, N, wfree, jeff, rhs = out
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
                mu = mus_k[i] if c == 2 else -mus_k[i]
                rhs[i] = mu * (dt * Nc[i] + (L[i][0] * gx + L[i][1] * gy) * inv_m)
            else:
                rhs[i] = 0.0
        key = (tuple(code), mus_k)
        inv = self._solves.get(key) or self._solver(key)
        fx, fy = gx, gy
        for i in range(n):
            P[i] = sum(map(operator.mul, inv[i], rhs))
            fx += A[i][0] * P[i]
            fy += A[i][1] * P[i]
        ax, ay = fx * inv_mdt, fy * inv_mdt
        for i in range(n):
            N[i] = Nc[i] + L[i][0] * ax + L[i][1] * ay

    def _search_modes(
        self, sets: list[float], s: list[float], gx: float, gy: float, bounds: tuple, out: tuple[list[float], ...]
    ) -> tuple[list[int], list[int]] | None:
        """A consistent mode set, the nearest the last substep's in the wheels' contacts, or None; its solve in ``out``.

        Consistent: no wheel's contact (:meth:`_contact_move`) and no motor
        (:meth:`_move_motor`) would move, what the iteration of :meth:`_resolve`
        stops on. The contact sets (each wheel rolling, sliding either way or
        lifted) are tried in order of how many wheels' contacts differ from the last
        substep's, then wheel by wheel and contact by contact in a fixed order: all
        4ⁿ of them. For each, the motor sides start from the last substep's and move
        onto or off the envelope as the iteration moves them, until they stop moving
        (at most ``_MAX_MODE_ITERS`` solves). The first consistent set is taken:
        nearest first keeps the modes continuous where more than one is consistent.
        """
        n = self._n
        start = [0 if c <= 1 else c - 1 for c in self._codes]
        code = [0] * n
        for d in range(n + 1):
            for wheels in itertools.combinations(range(n), d):
                for contacts in itertools.product(*([m for m in range(4) if m != start[i]] for i in wheels)):
                    contact = list(start)
                    for i, m in zip(wheels, contacts, strict=True):
                        contact[i] = m
                    side = list(self._sat_side)
                    for _ in range(_MAX_MODE_ITERS):
                        for i in range(n):
                            code[i] = (0 if side[i] == 0 else 1) if contact[i] == 0 else contact[i] + 1
                        try:
                            self._mode_solve(code, side, sets, s, gx, gy, bounds, out)
                        except np.linalg.LinAlgError:
                            break  # a singular impulse system: this contact set has no single solve
                        held = all(self._contact_move(i, code, side, s, bounds, out)[0] == code[i] for i in range(n))
                        moved = False
                        for i in range(n):
                            if self._move_motor(i, side, sets, bounds, out):
                                moved = True
                        if not moved:
                            if held:
                                return code, side
                            break  # the motors hold: the contacts are what fails
        return None

    def _move_motor(
        self, i: int, side: list[int], sets: list[float], bounds: tuple, out: tuple[list[float], ...]
    ) -> bool:
        """Move motor ``i`` onto or off its envelope by the torque its PI asks for in the solve ``out``; moved?"""
        _, _, r, kp, *_ = self._resolve_consts
        lo, hi, _, _ = bounds
        P, _, wfree, jeff, _ = out
        want = kp * (sets[i] - (wfree[i] - r * P[i] / jeff[i])) + self._integ[i]
        sd = side[i]
        if sd == 0:
            if want > hi[i] or want < lo[i]:
                side[i] = 1 if want > hi[i] else -1
                return True
        elif (want <= hi[i]) if sd > 0 else (want >= lo[i]):
            side[i] = 0
            return True
        return False

    def _contact_move(
        self, i: int, code: list[int], side: list[int], s: list[float], bounds: tuple, out: tuple[list[float], ...]
    ) -> tuple[int, float]:
        """Where the iteration moves wheel ``i``'s contact, from the solve ``out``: (its code next, how overloaded).

        A rolling wheel past its friction (μ_k N dt after a slide, else μ_s N dt)
        slides against its impulse, or lifts at N ≤ 0; the second value is |P| over
        that cap (inf for a cap ≤ 0), and the iteration moves only the most overloaded
        rolling wheel a pass. A sliding wheel lifts at N < 0 and rolls again when
        kinetic friction would reverse its slip within the substep; a lifted wheel
        lands at N > 0. A contact that holds returns (``code[i]``, 0.0).
        """
        _, dt, r, *_ = self._resolve_consts
        _, _, mus_k, mus_s = bounds
        P, N, wfree, jeff, _ = out
        c, Ni = code[i], N[i]
        if c <= 1:
            # Still sliding from the last substep: kinetic friction must stop it.
            cap = (mus_k[i] if self._was_sliding[i] else mus_s[i]) * Ni * dt
            if abs(P[i]) > cap:
                return (4 if Ni <= 0.0 else (2 if P[i] > 0 else 3)), (abs(P[i]) / cap if cap > 0.0 else math.inf)
        elif c <= 3:
            if Ni < 0.0:
                return 4, 0.0  # the wheel lifts: no traction
            slip = r * (wfree[i] - r * P[i] / jeff[i]) - s[i] - sum(map(operator.mul, self._Wrows[i], P))
            if (slip < 0.0) if c == 2 else (slip > 0.0):
                return (0 if side[i] == 0 else 1), 0.0
        elif Ni > 0.0:
            return (0 if side[i] == 0 else 1), 0.0  # back on the ground
        return c, 0.0

    # ------------------------------------------------------------ sensing
