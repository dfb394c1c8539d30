"""Cost of the simulator: µs per control step and per substep, and where the time goes.

Usage: ``python benchmarks/bench_sim.py [--robot kiwi_tall] [--steps 20000] [--no-profile]``

Three scenarios on one core: ``cruise`` (a wobbly circle well inside the limits:
every wheel rolls, the common case), ``aggressive`` (setpoints far beyond the
limits: wheels slide and motors saturate, the slow path) and ``bare`` (a pymunk
space with one body and the arena walls, stepped the same number of substeps:
the floor under any pymunk simulator). Then a cProfile summary of ``cruise``.
Times are CPU time of this process (``time.process_time``), best of three, so other
load on the machine inflates them less than wall-clock time would.

``kiwi perf`` gives the simulator's cost in one steady scenario
(:func:`kiwi_tools.perf.sim_rows`: constant setpoints on a circle, wall clock, in the
same run as the env and shield rows). This script is the closer look at the simulator
alone: a varying drive that rolls, one that slides, the bare-pymunk floor, CPU time,
and a profile; none of these is a ``kiwi perf`` row.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import pstats
import time

import numpy as np
import pymunk

from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec, load_robot


def _setpoints(spec: RobotSpec, steps: int, aggressive: bool) -> list[np.ndarray]:
    out = []
    for k in range(steps):
        if aggressive:
            q = (1.6 * math.sin(0.05 * k), 1.2 * math.cos(0.07 * k), 4.0 * math.sin(0.11 * k))
        else:
            q = (0.8 + 0.2 * math.sin(0.1 * k), 0.2 * math.cos(0.13 * k), 0.8)
        out.append(mechanics.wheel_speeds(spec, np.array(q)))
    return out


def _time_sim(sim: Simulator, setpoints: list[np.ndarray], repeats: int = 3) -> float:
    best = math.inf
    start = tuple(mechanics.twist_from_wheel_speeds(sim.spec, setpoints[0]))
    for _ in range(repeats):
        sim.reset(twist=start)
        t0 = time.process_time()
        for sp in setpoints:
            sim.step(sp)
        best = min(best, time.process_time() - t0)
    return best / len(setpoints)


def _time_bare(cfg: SimConfig, steps: int) -> float:
    space = pymunk.Space()
    hw, hh = cfg.arena_size[0] / 2, cfg.arena_size[1] / 2
    pts = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
    space.add(*[pymunk.Segment(space.static_body, a, b, 0.05) for a, b in zip(pts, pts[1:] + pts[:1], strict=True)])
    body = pymunk.Body(10.0, 0.5)
    space.add(body, pymunk.Circle(body, 0.28))
    body.velocity = (0.3, 0.1)
    n = cfg.substeps
    t0 = time.process_time()
    for _ in range(steps):
        for _ in range(n):
            space.step(cfg.sim_dt)
    return (time.process_time() - t0) / steps


def main(argv: list[str] | None = None) -> None:
    """Print the timings and the profile."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", default="kiwi_tall")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--no-profile", action="store_true")
    args = ap.parse_args(argv)
    spec = load_robot(args.robot)
    cfg = SimConfig()
    n = cfg.substeps
    print(f"robot {spec.name}, {spec.n_wheels} wheels, control_dt {cfg.control_dt} s, {n} substeps of {cfg.sim_dt} s")
    for name, aggressive in (("cruise", False), ("aggressive", True)):
        sim = Simulator(spec, cfg)
        sps = _setpoints(spec, args.steps, aggressive)
        per_step = _time_sim(sim, sps)
        sim.reset(twist=tuple(mechanics.twist_from_wheel_speeds(spec, sps[0])))
        slid = sum(sim.step(sp).sliding.any() for sp in sps[:500])
        print(
            f"{name:10s}: {per_step * 1e6:7.1f} µs per control step, {per_step * 1e6 / n:5.2f} µs per substep "
            f"({1 / per_step:,.0f} steps/s; {slid}/500 steps with a sliding wheel)"
        )
    bare = _time_bare(cfg, args.steps)
    print(f"{'bare':10s}: {bare * 1e6:7.1f} µs per control step, {bare * 1e6 / n:5.2f} µs per substep (pymunk only)")
    if args.no_profile:
        return
    sim = Simulator(spec, cfg)
    sps = _setpoints(spec, args.steps, False)
    sim.reset(twist=tuple(mechanics.twist_from_wheel_speeds(spec, sps[0])))
    prof = cProfile.Profile()
    prof.enable()
    for sp in sps:
        sim.step(sp)
    prof.disable()
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(12)
    print("\nprofile (cruise, sorted by own time):")
    print("\n".join(line for line in buf.getvalue().splitlines() if line.strip())[:4000])


if __name__ == "__main__":
    main()
