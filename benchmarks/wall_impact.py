"""What a wall crash does to a tall robot's wheel loads: the impact step's tipover, by heading and speed.

    python benchmarks/wall_impact.py                      # kiwi_tall, 24 headings, 0.3-1.3 m/s
    python benchmarks/wall_impact.py --robot kiwi --no-bumper-stop

The robot starts 0.5 m from the +x wall of a 3 x 3 m arena, cruising straight
at it with its body turned by each heading (so the wall meets it at every
angle relative to its wheels), its wheel setpoints held at that cruise; the
simulator runs until the chassis touches the wall and a few steps more. Per
speed it prints in how many headings the impact reports ``tipped`` (some
N_i < 0 in a substep, MODEL.md's rule), and the lowest load of any substep.

The shield does not model walls (the stop guard keeps the robot away from
them), so this is the simulator's answer to a crash: at the impact the
chassis stops within a substep, the wheels (coasting after the bumper stop)
are braked by the floor, and that friction, bounded by the grip, pushes the
robot into the wall at floor level while the wall pushes back at CoG height
(docs/simulator.md, "A mode iteration that cycles ends on a consistent mode
set"). A diagnosis, not a CI test.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

import numpy as np

from kiwi_env.sim import SimConfig, Simulator
from kiwi_model.mechanics import wheel_speeds
from kiwi_model.spec import load_robot


def impact(robot: str, speed: float, heading_deg: float, bumper_stop: bool, after: int = 5) -> tuple[bool, float]:
    """(tipped at or just after the impact, the lowest load of any substep [N]) of one crash."""
    spec = load_robot(robot)
    sim = Simulator(spec, SimConfig(arena_size=(3.0, 3.0), bumper_stop=bumper_stop))
    th = math.radians(heading_deg)
    q = np.array([speed * math.cos(-th), speed * math.sin(-th), 0.0])  # world +x, in the body frame
    sim.reset(pose=(1.0, 0.0, th), twist=q)
    setpoints = wheel_speeds(spec, q)
    lowest = math.inf
    for _ in range(200):
        rep = sim.step(setpoints)
        lowest = min(lowest, float(rep.min_load.min()))
        if rep.collided:
            tipped = bool(rep.tipped)
            for _ in range(after):
                if tipped:
                    break
                rep = sim.step(setpoints)
                lowest = min(lowest, float(rep.min_load.min()))
                tipped = bool(rep.tipped)
            return tipped, lowest
    return False, lowest  # never reached the wall


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="kiwi_tall", help="robot preset or YAML path (default kiwi_tall)")
    p.add_argument("--speeds", default="0.3,0.5,0.8,1.0,1.3", help="cruise speeds [m/s], comma list")
    p.add_argument("--headings", type=int, default=24, help="body headings, evenly over 360 degrees (default 24)")
    p.add_argument("--no-bumper-stop", action="store_true", help="the drives keep pushing after the contact")
    args = p.parse_args(argv)
    speeds = [float(s) for s in args.speeds.split(",")]
    headings = [360.0 * k / args.headings for k in range(args.headings)]
    bumper = "off" if args.no_bumper_stop else "on"
    print(f"{args.robot}: a crash into a wall, {len(headings)} headings, bumper stop {bumper}")
    print(f"{'speed [m/s]':>12} {'tipped':>10} {'lowest load [N]':>16}")
    for v in speeds:
        runs = [impact(args.robot, v, h, not args.no_bumper_stop) for h in headings]
        tipped = sum(t for t, _ in runs)
        print(f"{v:12.2f} {tipped:>4d} of {len(runs):<3d} {min(low for _, low in runs):16.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
