"""The wheel drives' response to a jump in the planned acceleration, substep by substep.

Runs the simulator with the control period equal to one substep, so each
setpoint ramp lasts one substep and the realised body acceleration can be
read per substep. Prints the fraction of each jump reached in the first
substeps (docs/model.md, "Hold the end of the period").

    python benchmarks/drive_step.py --robot kiwi_tall
"""

from __future__ import annotations

import argparse

import numpy as np

from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import mechanics
from kiwi_model.spec import load_robot


def main() -> None:
    """Plan 0 → 2 → −2 m/s² along x (10 substeps each) from 0.5 m/s and print the drives' response."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="kiwi_tall")
    args = p.parse_args()
    spec = load_robot(args.robot)
    dt = SimConfig().sim_dt
    sim = Simulator(spec, SimConfig(control_dt=dt, sim_dt=dt))
    q = np.array([0.5, 0.0, 0.0])
    sim.reset(twist=tuple(q))
    prev = sim.twist.copy()
    plan = [0.0] * 10 + [2.0] * 10 + [-2.0] * 10
    last = 0.0
    for k, ax in enumerate(plan):
        q = q + dt * np.array([ax, 0.0, 0.0])
        rep = sim.step(mechanics.wheel_speeds(spec, q))
        acc = (rep.twist[0] - prev[0]) / dt
        prev = rep.twist.copy()
        if k % 10 == 0:
            jump_from = last
        if ax != jump_from:
            share = (acc - jump_from) / (ax - jump_from)
            print(f"substep {k:2d}: plan {ax:+.1f} m/s², realised {acc:+.3f} ({share:.1%} of the jump)")
        last = ax if k % 10 == 9 else last


if __name__ == "__main__":
    main()
