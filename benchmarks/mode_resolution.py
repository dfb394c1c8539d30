"""Does the simulator's wheel-mode iteration settle, and do the tipovers it reports have a consistent state?

    python benchmarks/mode_resolution.py                      # the benchmark's goto episodes, kiwi_tall
    python benchmarks/mode_resolution.py --random-actions 1000 --shields none

A substep in which a wheel slides, lifts or a motor meets its envelope takes
the mode resolution (``SubstepKernels._resolve``): an active-set iteration
that changes one thing at a time until nothing changes, for at most
``_MAX_MODE_ITERS`` solves. This script runs the reference substep loop
(``KIWI_KERNELS=reference``; the compiled kernels follow the same iteration)
and, for every substep that takes the resolution, runs the iteration again
with one more solve allowed: where the loads differ, it had not settled.

For each episode that ended in a tipover it then looks at the first substep
that reported N_i < 0 and searches every mode set there (each wheel rolling,
sliding either way or lifted; each motor free or held on either side of its
envelope; robots of up to four wheels) for one that meets every condition the
iteration checks: a rolling wheel within its friction, a sliding one loaded
and sliding the way its friction acts, a lifted one unloaded, each motor where
its PI torque puts it. A tipover whose substep has such a set with every wheel
on the ground is one the iteration stopped short of, not one the model
predicts. A diagnosis, not a CI test (it steps slowly: it solves each
resolution twice and enumerates hundreds of mode sets per tipover).
"""

from __future__ import annotations

import argparse
import itertools
import operator
import os
import sys
from collections import Counter
from collections.abc import Sequence
from typing import Any

os.environ["KIWI_KERNELS"] = "reference"  # the Python substep loop, which this script watches

import gymnasium as gym

import kiwi_env  # noqa: F401  (registers the envs)
import kiwi_env.substeps as substeps

_RESOLVE = substeps.SubstepKernels._resolve
_CAP = substeps._MAX_MODE_ITERS


def consistent_sets(sim: Any, sets: list[float], s: list[float], gx: float, gy: float) -> list[tuple]:
    """Every (wheel codes, motor sides, loads) that meets the iteration's conditions in this substep.

    Codes as ``_resolve`` has them: 0/1 rolling (motor free / held), 2 and 3 sliding
    either way, 4 lifted. The formulas are ``_resolve``'s, for one mode set at a time.
    """
    n, dt, r, kp, _kidt, jw, j_unsat, inv_mdt = sim._resolve_consts
    A, Nc, L, inv_m, peak = sim._A, sim._Nc, sim._L, sim._inv_m, sim._peak
    w, integ = sim._w, sim._integ
    if sim._patches:
        grip = sim._grip()
        mus_k, mus_s = tuple(sim._mu_k * g for g in grip), tuple(sim._mu_s * g for g in grip)
    else:
        mus_k, mus_s = sim._mus_nominal
    tau_s, inv_w0 = sim._line
    lo, hi = [0.0] * n, [0.0] * n
    for i in range(n):
        line = min(tau_s * (1.0 - abs(w[i]) * inv_w0), peak[i])
        hi[i], lo[i] = (line, -peak[i]) if w[i] >= 0 else (peak[i], -line)
    found = []
    for modes in itertools.product(range(4), repeat=n):  # rolling, sliding +, sliding -, lifted
        for sides in itertools.product((-1, 0, 1), repeat=n):
            code = [(0 if sides[i] == 0 else 1) if m == 0 else m + 1 for i, m in enumerate(modes)]
            wfree, jeff, rhs = [0.0] * n, [0.0] * n, [0.0] * n
            for i in range(n):
                if sides[i] == 0:
                    wfree[i], jeff[i] = (jw * w[i] + dt * (kp * sets[i] + integ[i])) / j_unsat, j_unsat
                else:
                    wfree[i], jeff[i] = w[i] + (hi[i] if sides[i] > 0 else lo[i]) * dt / jw, jw
                if code[i] <= 1:
                    rhs[i] = r * wfree[i] - s[i]
                elif code[i] <= 3:
                    mu = mus_k[i] if code[i] == 2 else -mus_k[i]
                    rhs[i] = mu * (dt * Nc[i] + (L[i][0] * gx + L[i][1] * gy) * inv_m)
            key = (tuple(code), mus_k)
            inv = sim._solves.get(key) or sim._solver(key)
            P = [sum(map(operator.mul, inv[i], rhs)) for i in range(n)]
            ax = (gx + sum(A[i][0] * P[i] for i in range(n))) * inv_mdt
            ay = (gy + sum(A[i][1] * P[i] for i in range(n))) * inv_mdt
            N = [Nc[i] + L[i][0] * ax + L[i][1] * ay for i in range(n)]
            if all(_holds(i, code, sides, P, N, wfree, jeff, (sim, sets, s, lo, hi, mus_k, mus_s)) for i in range(n)):
                found.append((tuple(code), tuple(sides), tuple(round(x, 1) for x in N), (P, N, wfree, jeff, lo, hi)))
    return found


def take(sim: Any, chosen: tuple, sets: list[float], sliding: list, saturated: list) -> tuple:
    """End the substep on the mode set ``chosen`` (from :func:`consistent_sets`): ``_resolve``'s tail, its formulas."""
    code, sides, _, (P, N, wfree, jeff, lo, hi) = chosen
    n, _dt, r, kp, kidt, *_ = sim._resolve_consts
    tau, tipped = [0.0] * n, False
    for i in range(n):
        wn = wfree[i] - r * P[i] / jeff[i]
        if sides[i] == 0:
            e = sets[i] - wn
            tau[i] = kp * e + sim._integ[i]
            ii, pk = sim._integ[i] + kidt * e, sim._peak[i]
            sim._integ[i] = pk if ii > pk else (-pk if ii < -pk else ii)
        else:
            tau[i] = hi[i] if sides[i] > 0 else lo[i]
            saturated[i] = True
        sim._w[i], sim._sat_side[i], sim._codes[i] = wn, sides[i], code[i]
        sim._was_sliding[i] = code[i] >= 2
        if code[i] >= 2:
            sliding[i] = True
        tipped = tipped or N[i] < 0.0
    return P, N, tau, tipped


def _holds(
    i: int, code: list[int], sides: tuple[int, ...], P: list[float], N: list[float], wfree: list[float],
    jeff: list[float], ctx: tuple,
) -> bool:  # fmt: skip
    """Wheel i meets the conditions ``_resolve`` stops on (``ctx``: the substep's inputs and bounds)."""
    sim, sets, s, lo, hi, mus_k, mus_s = ctx
    _n, dt, r, kp, *_ = sim._resolve_consts
    c, sd = code[i], sides[i]
    if c <= 1 and abs(P[i]) > (mus_k[i] if sim._was_sliding[i] else mus_s[i]) * N[i] * dt:
        return False  # rolling beyond its friction
    if c in (2, 3):
        slip = r * (wfree[i] - r * P[i] / jeff[i]) - s[i] - sum(map(operator.mul, sim._Wrows[i], P))
        if N[i] < 0.0 or ((slip < 0.0) if c == 2 else (slip > 0.0)):
            return False  # sliding unloaded, or kinetic friction would stop the slip
    if c == 4 and N[i] > 0.0:
        return False  # lifted, but loaded
    want = kp * (sets[i] - (wfree[i] - r * P[i] / jeff[i])) + sim._integ[i]
    return (lo[i] <= want <= hi[i]) if sd == 0 else (want > hi[i]) if sd > 0 else (want < lo[i])


class Watch:
    """Wraps ``_resolve``: counts the resolutions that had not settled and keeps the first tipped one's verdict."""

    def __init__(self, complete: bool = False) -> None:
        self.counts: Counter[str] = Counter()
        self.first: str | None = None
        self.complete = complete  # end an unsettled resolution on a consistent mode set instead

    def __call__(
        self, sim: Any, sets: list[float], s: list[float], gx: float, gy: float, sliding: list, saturated: list
    ) -> tuple:
        keep = [list(x) for x in (sim._w, sim._integ, sim._sat_side, sim._was_sliding, sim._codes)]
        substeps._MAX_MODE_ITERS = _CAP + 1
        _, n_more, _, _ = _RESOLVE(sim, sets, s, gx, gy, list(sliding), list(saturated))
        for dst, src in zip((sim._w, sim._integ, sim._sat_side, sim._was_sliding, sim._codes), keep, strict=True):
            dst[:] = src
        substeps._MAX_MODE_ITERS = _CAP
        verdict = None
        if self.first is None and sim._spec.n_wheels <= 4 and not self.complete:
            candidates = consistent_sets(sim, sets, s, gx, gy)
            on_ground = any(4 not in c[0] for c in candidates)
            verdict = "on the ground" if on_ground else "lifted only" if candidates else "none"
            verdict = f"a consistent mode set: {verdict}"
        flags = (list(sliding), list(saturated))
        P, N, tau, tipped = _RESOLVE(sim, sets, s, gx, gy, sliding, saturated)
        settled = max(abs(a - b) for a, b in zip(N, n_more, strict=True)) < 1e-9
        self.counts["resolutions"] += 1
        self.counts["not settled"] += not settled
        if self.complete and not settled:
            for dst, src in zip((sim._w, sim._integ, sim._sat_side, sim._was_sliding, sim._codes), keep, strict=True):
                dst[:] = src
            sliding[:], saturated[:] = flags
            found = consistent_sets(sim, sets, s, gx, gy)
            ground = [f for f in found if 4 not in f[0]]
            if found:
                self.counts["ended on a consistent set"] += 1
                return take(sim, (ground or found)[0], sets, sliding, saturated)
            P, N, tau, tipped = _RESOLVE(sim, sets, s, gx, gy, sliding, saturated)  # none: as the iteration ends
        if tipped and self.first is None:
            self.first = f"{'settled' if settled else 'not settled'}, {verdict or 'not searched'}"
        return P, N, tau, tipped


def main(argv: Sequence[str] | None = None) -> int:
    """Print the counts."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="kiwi_tall", help="robot preset (default kiwi_tall)")
    p.add_argument("--shields", default="constant-datasheet,none", help="comma list (default constant-datasheet,none)")
    p.add_argument(
        "--random-actions", type=int, default=0, help="KiwiDrive-v0 steps of random actions, not the goto episodes"
    )
    p.add_argument(
        "--complete",
        action="store_true",
        help="an experiment: end each unsettled resolution on its first consistent mode set (on the ground first)",
    )
    args = p.parse_args(argv)
    watch = Watch(args.complete)
    substeps.SubstepKernels._resolve = lambda sim, *a: watch(sim, *a)  # type: ignore[method-assign]
    for shield in args.shields.split(","):
        watch.counts.clear()
        verdicts: Counter[str] = Counter()
        episodes = successes = 0
        if args.random_actions:
            env = gym.make("KiwiDrive-v0", robot=args.robot, shield=shield)
            env.reset(seed=0)
            env.action_space.seed(0)
            watch.first = None
            for _ in range(args.random_actions):
                _, _, terminated, truncated, info = env.step(env.action_space.sample())
                if info["tipped"]:
                    verdicts[watch.first or "?"] += 1
                if terminated or truncated:
                    successes += info["is_success"]
                    episodes += 1
                    env.reset()
                    watch.first = None
        else:
            from kiwi_tools.benchmark.config import BenchmarkConfig
            from kiwi_tools.benchmark.episode import run_episode
            from kiwi_tools.benchmark.tasks import tasks_for

            cfg = BenchmarkConfig.load(None, reference=False, agents=["goto"], shields=[shield], robots=[args.robot])
            for task in tasks_for(cfg):
                watch.first = None
                episodes += 1
                record = run_episode(task)
                successes += record["success"]
                if record["tipped"]:
                    verdicts[watch.first or "?"] += 1
        c = watch.counts
        print(f"{args.robot} {shield}: {episodes} episodes; {c['resolutions']} substeps took the mode resolution, "
              f"{c['not settled']} ({100.0 * c['not settled'] / max(c['resolutions'], 1):.1f} %) had not settled "
              f"after {_CAP} solves")  # fmt: skip
        ended = f"; {c['ended on a consistent set']} ended on a consistent mode set" if args.complete else ""
        print(f"  {successes} of {episodes} episodes reached the goal{ended}")
        print(
            f"  tipovers: {sum(verdicts.values())}; their first tipped substep: "
            + ("; ".join(f"{k}: {v}" for k, v in verdicts.most_common()) or "none")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
