"""Where a sliding wheel's traction goes: the plan, the roller drag, the drives' internal forces.

Runs one ``kiwi stress`` rollout (the same env, drive gains and action
stream as ``kiwi stress`` with its defaults) and, on every step on which a
wheel slides away from a collision, splits that wheel's traction in the
step's last substep into

* the model's force for the twist and acceleration the chassis really had
  (MODEL.md's minimum-norm F for q and ξ, what σ plans with),
* the wheel's share of the roller drag the model ignores (MODEL.md, "The
  simulator": a viscous force −c v⊥ across each wheel's rollers, which the
  drives balance between them by the minimum norm, whatever each wheel's load),
* the internal (null-space) part, forces the drives exert on one another,

each as a fraction of the wheel's μ_s N. It also prints the robot's drag
exposure: the largest share of any wheel's static grip μ_s N_i,static that
the roller drag takes at a twist on the velocity limit (docs/model.md,
"Shield margins").

    python benchmarks/slip_budget.py --robot rand-0-0 --position 3 --switch 15
    python benchmarks/slip_budget.py --robot rand-0-0 --position 3 --switch 15 --roller-damping 0
"""

from __future__ import annotations

import argparse
import itertools
import math
from typing import Any

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env.sim import SimConfig, drive_gain_scale
from kiwi_model import mechanics
from kiwi_model.generate import random_robots
from kiwi_model.spec import RobotSpec, load_robot
from kiwi_tools.stress.config import SENSING_FAULTS


def robot(name: str) -> RobotSpec:
    """A preset, or ``rand-SEED-K`` (generated robot K of seed SEED)."""
    if name.startswith("rand-"):
        seed, k = (int(v) for v in name.split("-")[1:])
        return random_robots(seed, k + 1)[k]
    return load_robot(name)


def velocity_vertices(spec: RobotSpec) -> np.ndarray:
    """The vertices of the velocity polytope |J q| <= r Ω_max (every 3 active wheels, every sign)."""
    jac, top = spec.jacobian, spec.wheel_radius * spec.motor.max_speed
    found = []
    for rows in itertools.combinations(range(spec.n_wheels), 3):
        sub = jac[list(rows)]
        if abs(np.linalg.det(sub)) < 1e-12:
            continue
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            q = np.linalg.solve(sub, top * np.array(signs))
            if np.max(np.abs(jac @ q)) <= top * (1 + 1e-9):
                found.append(q)
    return np.array(found)


def drag_exposure(spec: RobotSpec, damping: float) -> tuple[float, int]:
    """(largest drag share of μ_s N_i,static on the velocity limit, its wheel)."""
    share = np.abs(velocity_vertices(spec) @ mechanics.roller_drag_share(spec, damping).T)  # (vertices, n)
    grip = spec.ground.mu_static * mechanics.linear_maps(spec).load_const
    worst = np.max(share / grip, axis=0)
    return float(np.max(worst)), int(np.argmax(worst))


def rollout(spec: RobotSpec, args: argparse.Namespace) -> list[dict[str, Any]]:
    """The stress rollout; per step the simulator's report and whether the chassis hit something."""
    gain = drive_gain_scale(spec)
    env = gym.make(
        "KiwiDrive-v0",
        robot=spec,
        shield="reserve",
        shield_params={} if args.shield_roller_damping is None else {"roller_damping": args.shield_roller_damping},
        faults=SENSING_FAULTS[args.sensing],
        speed_kp=SimConfig.speed_kp * gain,
        speed_ki=SimConfig.speed_ki * gain,
        roller_damping=args.roller_damping,
        time_limit=1e9,
        max_episode_steps=args.steps + 1,
    )
    base: Any = env.unwrapped
    seen: dict[str, Any] = {}
    sim_step = base.sim.step

    def step(setpoints: np.ndarray) -> Any:  # the env keeps one simulator for all its episodes
        seen["report"] = sim_step(setpoints)
        return seen["report"]

    base.sim.step = step
    actions, reset = np.random.SeedSequence([args.seed, args.position]).spawn(2)
    rng = np.random.default_rng(actions)
    env.reset(seed=int(reset.generate_state(1)[0]))
    out: list[dict[str, Any]] = []
    action: np.ndarray = np.zeros(3)
    for k in range(args.steps):
        if k % args.switch == 0:
            action = rng.integers(0, 2, size=3) * 2.0 - 1.0
        _, _, terminated, truncated, info = env.step(action)
        out.append({"report": seen["report"], "collided": info["collided"]})
        if terminated or truncated:
            env.reset()
    env.close()
    return out


def split(spec: RobotSpec, steps: list[dict[str, Any]], damping: float) -> np.ndarray:
    """Per sliding step away from a collision and per sliding wheel: |F| and its parts, over μ_s N.

    Columns: simulated traction, the model's F at the chassis' real twist and
    acceleration, the drag share, the internal part, the rest (the drives' lag
    within the period), each signed along the simulated traction.
    """
    force = spec.force_matrix
    null = np.eye(spec.n_wheels) - np.linalg.pinv(force) @ force
    drag = mechanics.roller_drag_share(spec, damping)
    rows = []
    for s in steps:
        rep = s["report"]
        if s["collided"] or not rep.sliding.any():
            continue
        model = mechanics.wheel_forces(spec, rep.twist, rep.accel)
        parts = (rep.forces, model, drag @ rep.twist, null @ rep.forces)
        for i in np.flatnonzero(rep.sliding):
            grip = spec.ground.mu_static * rep.loads[i]
            sign = math.copysign(1.0, rep.forces[i])
            f, m, d, n = (sign * p[i] / grip for p in parts)
            rows.append((f, m, d, n, f - m - d - n, float(i)))
    return np.array(rows).reshape(-1, 6)


def main() -> None:
    """Print the robot's drag exposure and the traction budget of its sliding steps."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="rand-0-0", help="a preset or rand-SEED-K")
    p.add_argument("--position", type=int, default=3, help="the robot's place in the kiwi stress run (seeds actions)")
    p.add_argument("--switch", type=int, default=15, help="action period [steps]")
    p.add_argument("--sensing", default="clean", choices=sorted(SENSING_FAULTS))
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--roller-damping", type=float, default=SimConfig.roller_damping, help="the simulator's [N s/m]")
    p.add_argument(
        "--shield-roller-damping", type=float, default=None, help="the shield's [N s/m] (default: its own, 0.5)"
    )
    args = p.parse_args()
    spec = robot(args.robot)
    exposure, wheel = drag_exposure(spec, args.roller_damping)
    loads = mechanics.linear_maps(spec).load_const / (spec.mass * spec.gravity)
    print(f"{args.robot}: {spec.n_wheels} wheels, {spec.mass:.1f} kg, mu_s {spec.ground.mu_static:.3f}")
    print(f"static load shares: {', '.join(f'{v:.1%}' for v in loads)}")
    print(f"roller drag on the velocity limit: up to {exposure:.0%} of wheel {wheel}'s static grip")
    table = split(spec, rollout(spec, args), args.roller_damping)
    wheels = np.bincount(table[:, 5].astype(int), minlength=spec.n_wheels)
    print(f"wheel-steps sliding away from a collision, per wheel: {wheels.tolist()}")
    if len(table):
        f, m, d, n, rest = np.mean(table[:, :5], axis=0)
        print(f"mean over them, as a share of mu_s N: traction {f:.2f} = model at the real motion {m:.2f}")
        print(f"  + roller drag {d:.2f} + internal {n:.2f} + the rest {rest:.2f}")


if __name__ == "__main__":
    main()
