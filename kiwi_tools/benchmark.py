"""The time-to-goal benchmark: ``kiwi benchmark``.

For every robot × shield × agent, it drives the default suite and records
per episode: success, time-to-goal, sliding-wheel steps, tipover, collision,
final odometry error, mean λ and σ use, the time-optimal reference time and
the ratio to it. The suite (``configs/benchmark/default.yaml``):

* open arena: from rest, ``directions`` goal directions (every 360°/n from
  the body's +x, i.e. from wheel 0) × ``distances``; start and goal placed
  symmetrically about the arena's centre so every move fits, heading fixed
  at 0 at the start so the direction relative to the wheels is what varies;
* ``obstacle_layouts`` seeded layouts of ``KiwiDriveObstacles-v0`` (start,
  goal and obstacles drawn from the seed).

Outputs in ``--out`` (default ``out/benchmark``):

``results.json``
    ``{"schema": 1, "config": {...}, "episodes": [record, ...]}``, one record
    per episode with the keys :data:`RECORD_FIELDS` (times in s, NaN written
    as null for episodes that did not reach the goal).
``summary.csv``
    one row per robot × shield × agent × suite (the printed table).
``time_to_goal.png``, ``direction.png``, ``trajectories.png``, ``reserves.png``
    time-to-goal by shield; time-to-goal against goal direction (the front-
    vs rear-wheel-driven effect); the same goal's path under each shield; λ
    and σ over one episode.

Episodes run in ``--workers`` processes; records come back in suite order,
so ``results.json`` does not depend on the worker count.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing as mp
import time
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents.jsonio import write_json
from kiwi_model.config import ConfigError, FieldError, build, load_yaml, require, resolve_config
from kiwi_model.spec import load_robot
from shields import SHIELD_NAMES

__all__ = ["RECORD_FIELDS", "BenchmarkConfig", "Task", "add_parser", "run_benchmark", "run_episode", "tasks_for"]

#: keys of every episode record in results.json
RECORD_FIELDS: tuple[str, ...] = (
    "robot",
    "shield",
    "margins",
    "fault",
    "agent",
    "suite",
    "scenario",
    "direction_deg",
    "distance",
    "seed",
    "success",
    "time_to_goal",
    "episode_time",
    "slip_steps",
    "tipped",
    "collided",
    "odometry_error",
    "lambda_use",
    "sigma_use",
    "intervention_rate",
    "reference_time",
    "ratio_to_reference",
)


@dataclass(frozen=True)
class BenchmarkConfig:
    """What the benchmark runs (``configs/benchmark/*.yaml``).

    Attributes:
        robots: robot presets or YAML paths.
        shields: shield names (see :data:`shields.SHIELD_NAMES`).
        agents: ``goto`` (the scripted planner; the path-following variant on
            obstacle layouts) and/or ``ppo:PATH`` (a trained policy zip; it runs
            with the robot and shield it was trained with, on the open arena only).
        directions: number of goal directions in the open arena.
        distances: open-arena move lengths [m].
        heading_deg: start heading in the open arena [deg].
        obstacle_layouts: number of seeded obstacle layouts.
        obstacle_seed: seed of the first layout (then +1, +2, ...).
        reference: compute the time-optimal reference (cached) for open scenarios.
        reference_method: ``collocation`` (free path and heading) or ``straight_line``.
        time_limit: episode time limit [s].
        trace_scenario: open-arena direction [deg] and distance [m] whose
            trajectories and λ/σ traces are plotted.
        trace_robot: robot whose traces are plotted.
        env_options: extra :class:`kiwi_env.envs.EnvConfig` options for every episode.
        faults: named fault sets (:class:`kiwi_env.envs.FaultConfig` fields), each a
            run of the suite; empty = no faults.
        margins: named reserve-shield margins (``k_mu``, ``k_n``, ``k_tau``), each
            a run of the ``reserve`` shield; empty = the exact boundary.
    """

    robots: tuple[str, ...] = ("kiwi", "kiwi_tall")
    shields: tuple[str, ...] = ("reserve", "constant-safe", "constant-datasheet", "none")
    agents: tuple[str, ...] = ("goto",)
    directions: int = 24
    distances: tuple[float, ...] = (1.0, 3.0)
    heading_deg: float = 0.0
    obstacle_layouts: int = 10
    obstacle_seed: int = 1000
    reference: bool = True
    reference_method: str = "collocation"
    time_limit: float = 20.0
    trace_scenario: tuple[float, float] = (180.0, 3.0)
    trace_robot: str = "kiwi_tall"
    env_options: dict[str, Any] = field(default_factory=dict)
    faults: dict[str, Any] = field(default_factory=dict)
    margins: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from kiwi_env.envs import FaultConfig
        from shields import Margins

        for name, f in self.faults.items():
            if not isinstance(f, dict):
                raise FieldError(f"faults.{name}", f"expected a mapping of FaultConfig fields, got {f!r}")
            try:
                build(FaultConfig, f, "", prefix=f"faults.{name}.")
            except ConfigError as exc:
                raise FieldError(exc.field, exc.problem) from None
        for name, m in self.margins.items():
            if not isinstance(m, dict):
                raise FieldError(f"margins.{name}", f"expected a mapping of k_mu/k_n/k_tau, got {m!r}")
            try:
                build(Margins, m, "", prefix=f"margins.{name}.")
            except ConfigError as exc:
                raise FieldError(exc.field, exc.problem) from None
        require(len(self.robots) > 0, "robots", "need at least one robot")
        for s in self.shields:
            require(s in SHIELD_NAMES, "shields", f"unknown shield {s!r}; choose from: {', '.join(SHIELD_NAMES)}")
        for a in self.agents:
            require(a == "goto" or a.startswith("ppo:"), "agents", f"unknown agent {a!r}; use goto or ppo:PATH")
        require(self.directions >= 0, "directions", f"must be >= 0, got {self.directions}")
        require(all(d > 0 for d in self.distances), "distances", f"every distance must be > 0 m, got {self.distances}")
        require(self.obstacle_layouts >= 0, "obstacle_layouts", f"must be >= 0, got {self.obstacle_layouts}")
        require(
            self.reference_method in ("collocation", "straight_line"),
            "reference_method",
            f"got {self.reference_method!r}; choose collocation or straight_line",
        )
        require(self.time_limit > 0, "time_limit", f"must be > 0 s, got {self.time_limit}")

    @classmethod
    def load(cls, path: str | Path | None = None, **overrides: Any) -> BenchmarkConfig:
        """From a preset name / YAML path (default ``configs/benchmark/default.yaml``) plus overrides."""
        p = resolve_config("benchmark", path or "default")
        data = load_yaml(p)
        data.update({k: v for k, v in overrides.items() if v is not None})
        return build(cls, data, str(p))


@dataclass(frozen=True)
class Task:
    """One episode to run."""

    index: int
    robot: str
    shield: str
    margins: str
    fault: str
    agent: str
    suite: str  # "open" or "obstacles"
    scenario: str
    direction_deg: float
    distance: float
    seed: int
    start: tuple[float, float, float]
    goal: tuple[float, float]
    trace: bool
    time_limit: float
    env_options: dict[str, Any]
    shield_params: dict[str, Any]


def _open_scenarios(cfg: BenchmarkConfig) -> list[tuple[str, float, float, tuple, tuple]]:
    out = []
    th = math.radians(cfg.heading_deg)
    for dist in cfg.distances:
        for k in range(cfg.directions):
            deg = 360.0 * k / cfg.directions
            # Direction in the body frame at the start heading; world = body rotated by θ.
            a = math.radians(deg) + th
            ux, uy = math.cos(a), math.sin(a)
            start = (-dist / 2 * ux, -dist / 2 * uy, th)
            goal = (dist / 2 * ux, dist / 2 * uy)
            out.append((f"open/{dist:g}m/{deg:g}deg", deg, dist, start, goal))
    return out


def _policy_exists(path: Path) -> bool:
    """SB3 loads ``PATH`` or ``PATH.zip``."""
    return path.is_file() or path.with_name(path.name + ".zip").is_file()


def ppo_path(agent: str) -> Path:
    """The policy file of a ``ppo:PATH`` agent: PATH as given, else beside the shipped configs.

    A source checkout keeps ``policies/`` next to ``configs/``; a wheel carries both
    inside ``kiwi_model``. So ``ppo:policies/kiwi_tall-reserve/model.zip`` works from
    any working directory.
    """
    from kiwi_model.config import config_dir

    path = Path(agent.split(":", 1)[1])
    if path.is_absolute() or _policy_exists(path):
        return path
    rooted = config_dir().parent / path
    return rooted if _policy_exists(rooted) else path


def _trained_on(agents: Sequence[str]) -> dict[str, tuple[str | None, str | None]]:
    """(robot stem, shield) each ``ppo:PATH`` agent was trained with, from the ``config.yaml``
    ``kiwi train`` writes beside the model; None where it does not say (the policy then
    runs with every robot or shield of the suite)."""
    from agents.evaluate import trained_with

    out: dict[str, tuple[str | None, str | None]] = {}
    for agent in agents:
        if agent.startswith("ppo:"):
            meta = trained_with(ppo_path(agent))
            robot = Path(str(meta["robot"])).stem if "robot" in meta else None
            out[agent] = (robot, meta.get("shield"))
    return out


def tasks_for(cfg: BenchmarkConfig) -> list[Task]:
    """Every episode of the suite, in a fixed order."""
    tasks: list[Task] = []
    opens = _open_scenarios(cfg)
    faults = cfg.faults or {"none": {}}
    trained = _trained_on(cfg.agents)  # a ppo:PATH policy runs only with the robot and shield it was trained with
    for robot in cfg.robots:
        for fault, fault_opts in faults.items():
            env_options = {**cfg.env_options, "faults": fault_opts} if fault_opts else dict(cfg.env_options)
            for shield in cfg.shields:
                margin_sets = cfg.margins if (cfg.margins and shield == "reserve") else {"default": {}}
                for margins, params in margin_sets.items():
                    for agent in cfg.agents:
                        t_robot, t_shield = trained.get(agent, (None, None))
                        if t_robot not in (None, Path(robot).stem) or t_shield not in (None, shield):
                            continue
                        common: dict[str, Any] = {
                            "robot": robot,
                            "shield": shield,
                            "margins": margins,
                            "fault": fault,
                            "agent": agent,
                            "time_limit": cfg.time_limit,
                            "env_options": env_options,
                            "shield_params": dict(params),
                        }
                        for name, deg, dist, start, goal in opens:
                            trace = (
                                Path(robot).stem == Path(cfg.trace_robot).stem
                                and fault == next(iter(faults))
                                and margins == next(iter(margin_sets))
                                and abs(deg - cfg.trace_scenario[0]) < 1e-9
                                and abs(dist - cfg.trace_scenario[1]) < 1e-9
                            )
                            tasks.append(
                                Task(
                                    index=len(tasks),
                                    suite="open",
                                    scenario=name,
                                    direction_deg=deg,
                                    distance=dist,
                                    seed=0,
                                    start=start,
                                    goal=goal,
                                    trace=trace,
                                    **common,
                                )
                            )
                        if agent.startswith("ppo:"):
                            continue  # policies trained on the open arena have no range sensors
                        for j in range(cfg.obstacle_layouts):
                            seed = cfg.obstacle_seed + j
                            tasks.append(
                                Task(
                                    index=len(tasks),
                                    suite="obstacles",
                                    scenario=f"obstacles/seed{seed}",
                                    direction_deg=math.nan,
                                    distance=math.nan,
                                    seed=seed,
                                    start=(0.0, 0.0, 0.0),
                                    goal=(0.0, 0.0),
                                    trace=False,
                                    **common,
                                )
                            )
    return tasks


# ------------------------------------------------------------------ episodes
_ENVS: dict[tuple, Any] = {}
_AGENTS: dict[str, Any] = {}


def _env(task: Task) -> Any:
    from kiwi_env.envs import KiwiDriveEnv, KiwiDriveObstaclesEnv

    key = (task.robot, task.shield, task.suite, task.time_limit, json.dumps([task.env_options, task.shield_params]))
    env = _ENVS.get(key)
    if env is None:
        cls = KiwiDriveObstaclesEnv if task.suite == "obstacles" else KiwiDriveEnv
        env = cls(
            robot=task.robot,
            shield=task.shield,
            shield_params=task.shield_params,
            time_limit=task.time_limit,
            **task.env_options,
        )
        _ENVS[key] = env
    return env


class _PPOAgent:
    """A trained stable-baselines3 policy, acting deterministically."""

    def __init__(self, path: str) -> None:
        import torch
        from stable_baselines3 import PPO

        torch.set_num_threads(1)
        self.model = PPO.load(path, device="cpu")

    def reset(self) -> None:
        """Policies are memoryless here."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(obs, deterministic=True)
        return action


def _agent(task: Task, env: Any) -> Any:
    from agents.planners import GotoPlanner, PathPlanner

    if task.agent == "goto":
        return PathPlanner.from_env(env) if task.suite == "obstacles" else GotoPlanner.from_env(env)
    path = str(ppo_path(task.agent))
    if path not in _AGENTS:
        _AGENTS[path] = _PPOAgent(path)
    return _AGENTS[path]


def run_episode(task: Task) -> dict[str, Any]:
    """Run one episode and return its record (plus a trace when ``task.trace``)."""
    env = _env(task)
    if task.suite == "open":
        obs, info = env.reset(seed=task.index, options={"start": task.start, "goal": task.goal})
    else:
        obs, info = env.reset(seed=task.seed)
    agent = _agent(task, env)
    agent.reset()
    slip_steps = steps = interventions = 0
    lam_use = sig_use = 0.0
    trace: dict[str, list] = {"x": [], "y": [], "t": [], "lambda": [], "sigma": []}
    tipped = collided = success = False
    while True:
        obs, _, terminated, truncated, info = env.step(agent(obs))
        steps += 1
        slip_steps += int(np.any(info["slipping"]))
        interventions += int(info["shield_intervened"])
        lam, sig = info["lambda"], info["sigma"]
        lam_use += min(1.0, 1.0 / lam) if lam > 0 else 1.0
        sig_use += min(1.0, 1.0 / sig) if sig > 0 else 1.0
        tipped |= info["tipped"]
        collided |= info["collided"]
        success |= info["is_success"]
        if task.trace:
            pose = env.unwrapped.sim.pose
            trace["x"].append(float(pose[0]))
            trace["y"].append(float(pose[1]))
            trace["t"].append(info["time"])
            trace["lambda"].append(lam if math.isfinite(lam) else None)
            trace["sigma"].append(sig if math.isfinite(sig) else None)
        if terminated or truncated:
            break
    record: dict[str, Any] = {
        "robot": Path(task.robot).stem,
        "shield": task.shield,
        "margins": task.margins,
        "fault": task.fault,
        "agent": task.agent,
        "suite": task.suite,
        "scenario": task.scenario,
        "direction_deg": task.direction_deg,
        "distance": task.distance,
        "seed": task.seed,
        "success": bool(success),
        "time_to_goal": info["time"] if success else math.nan,
        "episode_time": info["time"],
        "slip_steps": slip_steps,
        "tipped": bool(tipped),
        "collided": bool(collided),
        "odometry_error": info["odometry_error"],
        "lambda_use": lam_use / steps,
        "sigma_use": sig_use / steps,
        "intervention_rate": interventions / steps,
        "reference_time": math.nan,
        "ratio_to_reference": math.nan,
    }
    if task.trace:
        record["trace"] = trace
    return record


def _attach_reference(records: list[dict[str, Any]], tasks: Sequence[Task], cfg: BenchmarkConfig) -> None:
    from agents.optimal import reference_time

    todo = [(r, t) for r, t in zip(records, tasks, strict=True) if t.suite == "open"]
    cache: dict[tuple, float] = {}
    for rec, task in tqdm(todo, desc="reference times", unit="ep", leave=False, disable=not todo):
        dx, dy = task.goal[0] - task.start[0], task.goal[1] - task.start[1]
        key = (task.robot, round(dx, 6), round(dy, 6), task.start[2])
        if key not in cache:
            cache[key] = reference_time(task.robot, (dx, dy), task.start[2], method=cfg.reference_method)
        rec["reference_time"] = cache[key]
        if rec["success"]:
            rec["ratio_to_reference"] = rec["time_to_goal"] / cache[key]


# ------------------------------------------------------------------ summary
def _mean(xs: Iterable[float]) -> float:
    vals = [x for x in xs if x is not None and not math.isnan(x)]
    return float(np.mean(vals)) if vals else math.nan


def _median(xs: Iterable[float]) -> float:
    vals = [x for x in xs if x is not None and not math.isnan(x)]
    return float(np.median(vals)) if vals else math.nan


def summarize(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per robot × shield × agent × suite (and "all")."""
    rows = []
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in records:
        for suite in (r["suite"], "all"):
            groups.setdefault((r["robot"], r["fault"], r["shield"], r["margins"], r["agent"], suite), []).append(r)
    for (robot, fault, shield, margins, agent, suite), rs in groups.items():
        rows.append(
            {
                "robot": robot,
                "fault": fault,
                "shield": shield,
                "margins": margins,
                "agent": agent,
                "suite": suite,
                "episodes": len(rs),
                "success_rate": sum(r["success"] for r in rs) / len(rs),
                "median_ttg": _median(r["time_to_goal"] for r in rs),
                "mean_ttg": _mean(r["time_to_goal"] for r in rs),
                "mean_ratio": _mean(r["ratio_to_reference"] for r in rs),
                "slip_steps": sum(r["slip_steps"] for r in rs),
                "slip_episodes": sum(r["slip_steps"] > 0 for r in rs),
                "tipovers": sum(r["tipped"] for r in rs),
                "collisions": sum(r["collided"] for r in rs),
                "mean_odometry_error": _mean(r["odometry_error"] for r in rs),
            }
        )
    order = {"open": 0, "obstacles": 1, "all": 2}
    rows.sort(key=lambda r: (r["robot"], r["fault"], r["agent"], order.get(r["suite"], 3), r["shield"], r["margins"]))
    return rows


def agent_label(agent: str) -> str:
    """A short name for tables: ``goto``, or ``ppo:`` and the policy's folder (``ppo:kiwi_tall-reserve``)."""
    if not agent.startswith("ppo:"):
        return agent
    path = Path(agent.split(":", 1)[1])
    return f"ppo:{path.parent.name if path.stem == 'model' and path.parent.name else path.stem}"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """The summary as an aligned text table."""
    extra = any(r["fault"] != "none" or r["margins"] != "default" for r in rows)
    head = (
        (f"{'fault':<11} {'margins':<11} " if extra else "")
        + f"{'robot':<10} {'suite':<9} {'agent':<24} {'shield':<19} {'eps':>4} {'success':>8} {'med TTG':>8} "
        f"{'mean TTG':>9} {'/ optimum':>9} {'slip st':>8} {'slip ep':>8} {'tipped':>7} {'collided':>8} {'odo err':>8}"
    )
    lines = [head, "-" * len(head)]

    def num(x: float, fmt: str = ".2f") -> str:
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)

    for r in rows:
        lines.append(
            (f"{r['fault'][:11]:<11} {r['margins'][:11]:<11} " if extra else "")
            + f"{r['robot']:<10} {r['suite']:<9} {agent_label(r['agent'])[:24]:<24} {r['shield']:<19} "
            f"{r['episodes']:>4} "
            f"{100 * r['success_rate']:>7.1f}% {num(r['median_ttg']):>8} {num(r['mean_ttg']):>9} "
            f"{num(r['mean_ratio'], '.3f'):>9} {r['slip_steps']:>8} {r['slip_episodes']:>8} {r['tipovers']:>7} "
            f"{r['collisions']:>8} {num(r['mean_odometry_error'], '.3f'):>8}"
        )
    return "\n".join(lines)


def write_outputs(out: Path, cfg: BenchmarkConfig, records: list[dict[str, Any]], rows: list[dict[str, Any]]) -> None:
    """results.json, summary.csv and the figures."""
    out.mkdir(parents=True, exist_ok=True)
    episodes = [{k: r[k] for k in RECORD_FIELDS} for r in records]
    doc = {"schema": 1, "config": asdict(cfg), "record_fields": list(RECORD_FIELDS), "episodes": episodes}
    write_json(out / "results.json", doc)
    traces = [{k: r[k] for k in ("robot", "shield", "agent", "scenario", "trace")} for r in records if "trace" in r]
    write_json(out / "traces.json", traces, indent=None)
    with (out / "summary.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["robot"])
        writer.writeheader()
        writer.writerows(rows)
    from kiwi_tools.benchmark_plots import plot_all

    plot_all(out, records, traces)


# ------------------------------------------------------------------ runner
def run_benchmark(
    cfg: BenchmarkConfig, workers: int = 1, progress: bool = True
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Run every episode of ``cfg``; returns (records, summary rows)."""
    for robot in cfg.robots:
        load_robot(robot)  # fail early, with the config error, before any process starts
    for agent in cfg.agents:
        if agent.startswith("ppo:") and not _policy_exists(ppo_path(agent)):
            raise ConfigError(
                "kiwi benchmark", "agents", f"{agent}: no such file; give a model.zip written by kiwi train"
            )
    tasks = tasks_for(cfg)
    bar = tqdm(total=len(tasks), desc="benchmark", unit="ep", disable=not progress)
    records: list[dict[str, Any]] = []
    try:
        if workers <= 1:
            for t in tasks:
                records.append(run_episode(t))
                bar.update()
        else:
            ctx = mp.get_context("spawn" if mp.get_start_method(allow_none=True) == "spawn" else "fork")
            with ctx.Pool(workers, initializer=_worker_init) as pool:
                for rec in pool.imap(run_episode, tasks, chunksize=4):
                    records.append(rec)
                    bar.update()
    finally:
        bar.close()  # also on an error, so the CLI's one-line message starts a line of its own
    if cfg.reference:
        _attach_reference(records, tasks, cfg)
    return records, summarize(records)


def _worker_init() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # training extra not installed: PPO agents unavailable anyway
        pass


def add_parser(sub: Any) -> None:
    """Register ``kiwi benchmark``."""
    p = sub.add_parser(
        "benchmark",
        help="the time-to-goal benchmark (default suite: 2 robots x 4 shields, open arena + obstacles)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", default=None, help="preset name or YAML path (default: configs/benchmark/default.yaml)")
    p.add_argument("--robot", action="append", help="robot preset or YAML path (repeatable; replaces the config's)")
    p.add_argument("--shield", action="append", help=f"shield (repeatable): {', '.join(SHIELD_NAMES)}")
    p.add_argument("--agent", action="append", help="goto or ppo:PATH (repeatable)")
    p.add_argument("--workers", type=int, default=1, help="processes running episodes (default 1)")
    p.add_argument("--out", default="out/benchmark", help="output folder (default out/benchmark)")
    p.add_argument("--no-reference", action="store_true", help="skip the time-optimal reference")
    p.add_argument("--quick", action="store_true", help="a small suite: 8 directions, 2 layouts")
    p.add_argument(
        "--faults",
        action="store_true",
        help="the fault suite (configs/benchmark/faults.yaml unless --config): faults x reserve margins",
    )
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    if args.workers < 1:
        raise ConfigError("kiwi benchmark", "--workers", f"must be >= 1, got {args.workers}")
    over: dict[str, Any] = {
        "robots": args.robot,
        "shields": args.shield,
        "agents": args.agent,
    }
    if args.no_reference:
        over["reference"] = False
    if args.quick:
        over.update(directions=8, obstacle_layouts=2)
    config = args.config or ("faults" if args.faults else None)
    cfg = BenchmarkConfig.load(config, **over)
    t0 = time.perf_counter()
    records, rows = run_benchmark(cfg, workers=args.workers)
    out = Path(args.out)
    write_outputs(out, cfg, records, rows)
    print(format_table(rows))
    print(f"\n{len(records)} episodes in {time.perf_counter() - t0:.1f} s; results in {out}/")
    return 0
