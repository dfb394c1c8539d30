"""The compiled period kernel alone, on control periods recorded from an env: µs a period.

    python benchmarks/substep_kernel.py                         # kiwi_tall, no shield: every substep slides
    python benchmarks/substep_kernel.py --shield reserve
    git show f50ad2e:kiwi_env/substeps_numba.py > /tmp/old_kernel.py
    python benchmarks/substep_kernel.py --compare /tmp/old_kernel.py

Drives ``KiwiDrive-v0`` with random actions and records the kernel's
workspaces at the start of every whole period (the kernel never writes its
inputs, so a period can run again from them), then times
``substeps_numba.period`` over the recorded periods, best-of-rounds CPU
time. ``--compare FILE`` loads another version of
``kiwi_env/substeps_numba.py`` beside this one (an older one takes the mode
table without its hash) and times both in alternating rounds on the same
periods, after checking that both give the same floats. The env step's own
cost is ``kiwi perf``'s; this is the closer look at the kernel.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env import substeps, substeps_numba


def record(robot: str, shield: str, periods: int, seed: int = 0) -> tuple[Any, list[tuple[np.ndarray, np.ndarray]]]:
    """The simulator after the drive, and the workspaces (kf, ki) at the start of its first ``periods`` periods."""
    env = gym.make("KiwiDrive-v0", robot=robot, shield=shield)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    sim = env.unwrapped.sim
    if sim._kernels is None:
        env.close()
        raise SystemExit("this times the compiled kernel; KIWI_KERNELS=reference (or no numba) runs the Python loops")
    kept: list[tuple[np.ndarray, np.ndarray]] = []
    run = substeps.SubstepKernels._run_kernel

    def recording(self: Any, limit: int, rep: np.ndarray, flags: np.ndarray) -> None:
        if self is sim and limit == self.config.substeps and len(kept) < periods:
            kept.append((self._kf.copy(), self._ki.copy()))
        run(self, limit, rep, flags)

    substeps.SubstepKernels._run_kernel = recording  # type: ignore[method-assign]
    try:
        while len(kept) < periods:
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
    finally:
        substeps.SubstepKernels._run_kernel = run  # type: ignore[method-assign]
    return sim, kept


def _load(path: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"substeps_numba_{Path(path).stem}", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"--compare {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _runner(kern: ModuleType, sim: Any) -> Any:
    """``kern.period`` on a recorded workspace, with the table in the form that version takes."""
    keys, tab, n = sim._k_keys, sim._k_tab, sim._n
    rep, flags, nsub, unrolled = np.empty(15 + 5 * n), np.empty((2, n), dtype=bool), sim.config.substeps, sim._unrolled
    if hasattr(kern, "index_insert"):
        index = np.full(16, -1, dtype=np.int64)
        for slot in np.flatnonzero(keys >= 0).tolist():
            index = kern.index_insert(keys, index, slot)
        return lambda kf, ki: kern.period(kf, ki, keys, index, tab, nsub, unrolled, rep, flags)
    return lambda kf, ki: kern.period(kf, ki, keys, tab, nsub, unrolled, rep, flags)


def main(argv: Sequence[str] | None = None) -> int:
    """Record, check, time, print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="kiwi_tall")
    ap.add_argument("--shield", default="none")
    ap.add_argument("--periods", type=int, default=4000)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--compare", metavar="FILE", help="another version of kiwi_env/substeps_numba.py")
    args = ap.parse_args(argv)
    if args.periods < 1 or args.rounds < 1:
        ap.error("--periods and --rounds must be at least 1")
    sim, periods = record(args.robot, args.shield, args.periods)
    kernels = {"this": _runner(substeps_numba, sim)}
    if args.compare:
        kernels["compared"] = _runner(_load(args.compare), sim)
    outputs = {}
    for name, run in kernels.items():  # compiles or loads it, and keeps what it computes
        copies = [(kf.copy(), ki.copy()) for kf, ki in periods]
        codes = [run(kf, ki) for kf, ki in copies]
        # The integers' outputs: saturation sides, wheel modes, slid flags, tipped (the rest is scratch).
        ki_out = np.concatenate([ki[: 3 * sim._n + 1] for _, ki in copies])
        outputs[name] = (codes, np.concatenate([kf for kf, _ in copies]), ki_out)
    ours = outputs["this"]
    same = all(  # the return codes, the float workspace (state, velocities), the modes and flags
        a[0] == ours[0] and np.array_equal(a[1], ours[1], equal_nan=True) and np.array_equal(a[2], ours[2])
        for a in outputs.values()
    )
    best = dict.fromkeys(kernels, float("inf"))
    for _ in range(args.rounds):
        for name, run in kernels.items():
            copies = [(kf.copy(), ki.copy()) for kf, ki in periods]
            t0 = time.process_time()
            for kf, ki in copies:
                run(kf, ki)
            best[name] = min(best[name], (time.process_time() - t0) / len(copies))
    table = int((sim._k_keys >= 0).sum())
    print(f"{args.robot}, shield {args.shield}: {len(periods):,} periods, {table} mode solves in the table")
    for name, t in best.items():
        print(f"  {name}: {t * 1e6:.2f} µs a period (best of {args.rounds} rounds, CPU time)")
    if args.compare:
        print(f"  same floats: {'yes' if same else 'NO'}; this / compared {best['this'] / best['compared']:.3f}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
