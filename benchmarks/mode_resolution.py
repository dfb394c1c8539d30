"""How often does the simulator's wheel-mode iteration not settle, and where do its tipovers come from?

    python benchmarks/mode_resolution.py                      # the benchmark's goto episodes, kiwi_tall
    python benchmarks/mode_resolution.py --random-actions 1000 --shields none

A substep in which a wheel slides, lifts or a motor meets its envelope takes
the mode resolution (``SubstepKernels._resolve``): an active-set iteration of
at most ``_MAX_MODE_ITERS`` solves. One that does not settle (it changes
several wheels a pass and can cycle) goes to ``SubstepKernels._search_modes``,
which tries the contact sets nearest the last substep's for one that meets
every condition the iteration stops on. This script runs the reference loop
(``KIWI_KERNELS=reference``; the compiled kernels hand those substeps to it)
and counts, per shield: the resolutions, the searches, the searches that found
a consistent set, and the tipovers by how their first tipped substep ended
(settled, found by the search, or not found: then on the iteration's modes,
solved). A tipover at a settled or found substep is the model's: a wheel whose
load the other wheels' traction takes below zero. A diagnosis, not a CI test.
"""

from __future__ import annotations

import argparse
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
_SEARCH = substeps.SubstepKernels._search_modes


class Watch:
    """Wraps ``_resolve`` and ``_search_modes``: counts them and keeps how the first tipped substep ended."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()
        self.first: str | None = None
        self._ended = "settled"

    def resolve(self, sim: Any, *args: Any) -> tuple:
        """``_resolve``, counted; the first tipped substep of an episode is kept in :attr:`first`."""
        self._ended = "settled"
        out = _RESOLVE(sim, *args)
        self.counts["resolutions"] += 1
        if out[3] and self.first is None:
            self.first = self._ended
        return out

    def search(self, sim: Any, *args: Any) -> Any:
        """``_search_modes``, counted."""
        found = _SEARCH(sim, *args)
        self._ended = "found by the search" if found is not None else "not found"
        self.counts["searches"] += 1
        self.counts["found"] += found is not None
        return found


def main(argv: Sequence[str] | None = None) -> int:
    """Print the counts."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="kiwi_tall", help="robot preset (default kiwi_tall)")
    p.add_argument("--shields", default="constant-datasheet,none", help="comma list (default constant-datasheet,none)")
    p.add_argument(
        "--random-actions", type=int, default=0, help="KiwiDrive-v0 steps of random actions, not the goto episodes"
    )
    args = p.parse_args(argv)
    watch = Watch()
    substeps.SubstepKernels._resolve = lambda sim, *a: watch.resolve(sim, *a)  # type: ignore[method-assign]
    substeps.SubstepKernels._search_modes = lambda sim, *a: watch.search(sim, *a)  # type: ignore[method-assign]
    for shield in args.shields.split(","):
        watch.counts.clear()
        ends: Counter[str] = Counter()
        episodes = successes = 0
        if args.random_actions:
            env = gym.make("KiwiDrive-v0", robot=args.robot, shield=shield)
            env.reset(seed=0)
            env.action_space.seed(0)
            watch.first = None
            for _ in range(args.random_actions):
                _, _, terminated, truncated, info = env.step(env.action_space.sample())
                if info["tipped"]:
                    ends[watch.first or "?"] += 1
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
                    ends[watch.first or "?"] += 1
        c = watch.counts
        share = 100.0 * c["searches"] / max(c["resolutions"], 1)
        print(f"{args.robot} {shield}: {episodes} episodes, {successes} reached the goal")
        print(f"  {c['resolutions']} substeps took the mode resolution; {c['searches']} ({share:.2f} %) did not "
              f"settle in {substeps._MAX_MODE_ITERS} solves, and the search found a consistent set in "
              f"{c['found']} of them")  # fmt: skip
        print(
            f"  tipovers: {sum(ends.values())}; their first tipped substep: "
            + ("; ".join(f"{k}: {v}" for k, v in ends.most_common()) or "none")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
