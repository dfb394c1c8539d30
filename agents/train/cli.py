"""PPO through a shield: ``kiwi train``.

Trains a stable-baselines3 PPO policy on ``KiwiDrive-v0`` with every action
passing through the chosen shield (``reserve``, ``constant-safe`` or
``none``). The hyper-parameters live in YAML (``configs/train/ppo.yaml``,
rl-zoo3's names, loaded strictly into :class:`TrainConfig`).

Outputs in ``--out`` (default ``runs/ROBOT-SHIELD-sSEED``), small enough to
ship:

``policy.safetensors``
    the final policy's weights (tensors only: loading them runs no code);
    ``kiwi evaluate`` and ``kiwi benchmark --agent ppo:PATH`` take the folder,
    this file or the ``model.zip`` beside it, and rebuild the network from
    ``config.yaml``.
``model.zip``
    the same policy in SB3's format, for SB3's own tools (``PPO.load``); its
    pickles are not read by kiwi.
``config.yaml``
    the effective training config plus the command's robot, shield, env,
    seed and timesteps: enough to rerun, and to rebuild the network; its
    ``run`` block records the weights' SHA-256, checked on every load.
``safety_record.json``
    cumulative tipovers, sliding-wheel steps and collisions counted from
    ``info`` over every training step, and the wall time and steps/s.
``curves.json``
    at every periodic evaluation: timesteps, success rate, mean time-to-goal
    and the cumulative violations so far (``kiwi curves`` draws them).

TensorBoard logs and checkpoints go to ``--logdir`` (default ``OUT/logs``,
keep it out of a shipped folder with ``--logdir runs/NAME``); ``--resume``
continues from the newest checkpoint there, timesteps and records included.
A checkpoint holds the weights, the optimizer state and the counters, no
pickle; a checkpoint zip that holds pickles (SB3's ``model.save``, an older
kiwi train) is refused unless ``--trust-pickle``.
"""

from __future__ import annotations

import argparse
from typing import Any

from agents.train.config import load_train_config
from agents.train.ppo import train
from shields import SHIELD_NAMES

__all__ = ["add_parser"]


def add_parser(sub: Any) -> None:
    """Register ``kiwi train``."""
    p = sub.add_parser(
        "train",
        help="train PPO through a shield (reserve, constant-safe, none)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--shield", required=True, help=f"one of: {', '.join(SHIELD_NAMES)}, or nav2:PATH")
    p.add_argument("--robot", default="kiwi_tall", help="robot preset or YAML path (default kiwi_tall)")
    p.add_argument("--env", default="KiwiDrive-v0", help="environment id (default KiwiDrive-v0)")
    p.add_argument("--timesteps", type=int, default=None, help="env steps (default: the config's n_timesteps)")
    p.add_argument("--seed", type=int, default=0, help="seed of torch, numpy and the envs (default 0)")
    p.add_argument("--config", default=None, help="preset name or YAML path (default configs/train/ppo.yaml)")
    p.add_argument("--out", default=None, help="output folder (default runs/ROBOT-SHIELD-sSEED)")
    p.add_argument("--logdir", default=None, help="TensorBoard logs and checkpoints (default OUT/logs)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --logdir")
    p.add_argument(
        "--trust-pickle",
        action="store_true",
        help="--resume may load a checkpoint zip that holds pickles (runs any code it carries)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    cfg = load_train_config(args.config)
    rec = train(
        cfg,
        args.shield,
        robot=args.robot,
        env_id=args.env,
        timesteps=args.timesteps,
        seed=args.seed,
        out=args.out,
        logdir=args.logdir,
        resume=args.resume,
        progress_bar=not args.no_progress,
        trust_pickle=args.trust_pickle,
    )
    ev, tr = rec["final_eval"], rec["training"]
    ttg = "-" if ev["time_to_goal_mean"] is None else f"{ev['time_to_goal_mean']:.3f}"
    print(
        f"{rec['shield']}: {rec['timesteps']} steps in {rec['wall_time_s']} s ({rec['steps_per_s']} steps/s); "
        f"eval success {ev['success_rate']:.0%}, time-to-goal {ttg} s; training violations: "
        f"{tr['tipovers']} tipovers, {tr['slip_steps']} sliding-wheel steps, {tr['collisions']} collisions"
    )
    return 0
