"""``kiwi perf``: what the env, the shields and the simulator cost, beside the alternatives, in one run.

One process run measures and prints a table (and writes ``DIR/perf.json``):

* env steps/s of ``KiwiDrive-v0`` with every shield and of
  ``KiwiDriveObstacles-v0`` (reserve), random actions (sampled before the
  clock starts), resets included, median of the repeats;
* the same for Gymnasium's ``CartPole-v1`` (a floor: almost no physics) and
  for gym-pusht's ``PushT-v0`` (a pymunk env, state observations), the peer,
  run in a subprocess with another interpreter (``--peer-python``) because
  gym-pusht 0.1.8 pins pymunk < 7; the ratio ours/peer;
* :func:`shields.acceleration_reserve` and the whole :class:`ReserveShield`
  step, µs per call for one robot and per robot for batches;
* :class:`shields.qp.QPShield` (an OSQP projection onto the same set) per call
  and its ratio to the reserve shield;
* :class:`kiwi_env.sim.Simulator` per control step and per substep (constant
  wheel setpoints);
* where an env step's time goes (shield, simulator, the rest).

Every figure is a wall-clock median (``time.perf_counter``) with the process
pinned to one core; the table's header gives the core and the load average,
because on a shared machine both matter. These are measurements, not tests.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import math
import os
import platform
import pstats
import statistics
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import kiwi_env  # noqa: F401  (registers the envs)
from kiwi_env.sim import SimConfig, Simulator
from kiwi_model import load_robot
from kiwi_model.spec import RobotSpec
from shields import ReserveShield, acceleration_reserve, velocity_reserve

__all__ = [
    "PEER_MISSING",
    "PerfConfig",
    "Row",
    "add_parser",
    "env_rows",
    "format_table",
    "measure",
    "peer_rows",
    "profile_env",
    "qp_rows",
    "share_rows",
    "shield_rows",
    "sim_rows",
]

#: What the table and the JSON say when the peer interpreter is missing.
PEER_MISSING = "peer not available (make peer-venv)"
SHIELDS: tuple[str, ...] = ("reserve", "constant-safe", "constant-datasheet", "none", "qp")
PEER_ENV = "gym_pusht/PushT-v0"


@dataclass(frozen=True)
class PerfConfig:
    """Sizes of one ``kiwi perf`` run.

    Attributes:
        robot: robot preset for the shields and the simulator.
        env_steps: env steps per repeat.
        repeats: repeats of each env measurement (the median is reported).
        batches: batch sizes of the batched shield measurements.
        shield_calls: single-robot shield calls per repeat.
        qp_calls: QPShield calls per repeat.
        sim_steps: Simulator control steps per repeat.
        share_steps: env steps of the time-breakdown run.
        timing_repeats: repeats of the micro-measurements.
        seed: seeds the envs, the action samples and the random states.
    """

    robot: str = "kiwi_tall"
    env_steps: int = 20_000
    repeats: int = 3
    batches: tuple[int, ...] = (100, 10_000, 100_000)
    shield_calls: int = 20_000
    qp_calls: int = 2_000
    sim_steps: int = 2_000
    share_steps: int = 5_000
    timing_repeats: int = 5
    seed: int = 0

    @classmethod
    def quick(cls, **kw: Any) -> PerfConfig:
        """``--quick``: 2k env steps, one repeat, no 100k batch."""
        base = {
            "env_steps": 2_000,
            "repeats": 1,
            "batches": (100, 10_000),
            "shield_calls": 5_000,
            "qp_calls": 300,
            "sim_steps": 500,
            "share_steps": 1_000,
            "timing_repeats": 3,
        }
        return cls(**{**base, **kw})


@dataclass(frozen=True)
class Row:
    """One line of the table.

    Attributes:
        key: stable id (the JSON's key).
        section: group shown in the first column.
        what: the measurement.
        value: the figure, None where it could not be measured.
        unit: its unit.
        target: the issue's goal, as text ("" for none).
        met: whether the goal is met (None without a goal or a value).
        note: why a value is missing, or what it depends on.
    """

    key: str
    section: str
    what: str
    value: float | None
    unit: str
    target: str = ""
    met: bool | None = None
    note: str = ""


# ---------------------------------------------------------------- helpers
def _median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def _time_calls(fn: Callable[[], object], number: int, repeats: int) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` runs of ``number`` calls."""
    per = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        per.append((time.perf_counter() - t0) / number)
    return _median(per)


def _at_least(value: float | None, goal: float) -> bool | None:
    return None if value is None or not math.isfinite(value) else value >= goal


def _at_most(value: float | None, goal: float) -> bool | None:
    return None if value is None or not math.isfinite(value) else value <= goal


@contextlib.contextmanager
def one_core() -> Iterator[dict[str, Any]]:
    """Pin this process to one core of its affinity set for the measurements (restored after)."""
    info: dict[str, Any] = {"cpus_available": os.cpu_count()}
    if not hasattr(os, "sched_getaffinity"):
        info["pinned"] = None
        yield info
        return
    before = os.sched_getaffinity(0)
    core = min(before)
    info.update(affinity_before=sorted(before), pinned=core)
    try:
        os.sched_setaffinity(0, {core})
    except OSError as exc:
        info["pinned"] = f"not pinned: {exc}"
    try:
        yield info
    finally:
        os.sched_setaffinity(0, before)


# ---------------------------------------------------------------- envs
def env_rate(env_id: str, steps: int, repeats: int, seed: int = 0, **make_kw: Any) -> float:
    """Median env steps/s of ``gym.make(env_id, **make_kw)`` under random actions (resets included)."""
    env = gym.make(env_id, **make_kw)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - t0))
    env.close()
    return _median(rates)


def env_rows(cfg: PerfConfig) -> list[Row]:
    """Steps/s of KiwiDrive-v0 with each shield, KiwiDriveObstacles-v0 (reserve) and CartPole-v1."""
    rows = []
    for shield in SHIELDS:
        rate = env_rate("KiwiDrive-v0", cfg.env_steps, cfg.repeats, cfg.seed, robot=cfg.robot, shield=shield)
        target, met = ("≥ 10,000", _at_least(rate, 10_000)) if shield == "reserve" else ("", None)
        rows.append(
            Row(f"env.KiwiDrive-v0.{shield}", "env", f"KiwiDrive-v0, shield {shield}", rate, "steps/s", target, met)
        )
    rate = env_rate("KiwiDriveObstacles-v0", cfg.env_steps, cfg.repeats, cfg.seed, robot=cfg.robot)
    rows.append(
        Row("env.KiwiDriveObstacles-v0.reserve", "env", "KiwiDriveObstacles-v0, shield reserve", rate, "steps/s")
    )
    rate = env_rate("CartPole-v1", cfg.env_steps, cfg.repeats, cfg.seed)
    rows.append(Row("env.CartPole-v1", "floor", "CartPole-v1 (Gymnasium, no physics engine)", rate, "steps/s"))
    return rows


_PEER_SCRIPT = textwrap.dedent(
    """
    import json, sys, time, statistics, importlib.metadata as md
    import gymnasium as gym, gym_pusht  # noqa: F401
    env_id, steps, repeats, seed = sys.argv[1], *(int(v) for v in sys.argv[2:5])
    env = gym.make(env_id, obs_type="state")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - t0))
    versions = {k: md.version(k) for k in ("gym-pusht", "pymunk", "gymnasium")}
    print(json.dumps({"rate": statistics.median(rates), "versions": versions, "python": sys.version.split()[0]}))
    """
)


def peer_rate(peer_python: str | Path | None, steps: int, repeats: int, seed: int = 0) -> tuple[float | None, str]:
    """PushT-v0 steps/s measured by ``peer_python`` in a subprocess; (None, why) when it cannot run."""
    if peer_python is None or not Path(peer_python).is_file():
        return None, PEER_MISSING
    cmd = [str(peer_python), "-c", _PEER_SCRIPT, PEER_ENV, str(steps), str(repeats), str(seed)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return None, f"{PEER_MISSING}: {exc}"
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return None, f"{PEER_MISSING}: {last}"
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    versions = ", ".join(f"{k} {v}" for k, v in doc["versions"].items())
    return float(doc["rate"]), f"{versions}, Python {doc['python']}"


def peer_rows(cfg: PerfConfig, peer_python: str | Path | None, ours: float | None) -> list[Row]:
    """The peer's steps/s and our reserve env's ratio to it."""
    rate, note = peer_rate(peer_python, cfg.env_steps, cfg.repeats, cfg.seed)
    ratio = ours / rate if (rate and ours is not None) else None
    return [
        Row("peer.PushT-v0", "peer", "PushT-v0 (gym-pusht, pymunk, state obs)", rate, "steps/s", note=note),
        Row(
            "ratio.env_vs_peer",
            "ratio",
            "KiwiDrive-v0 (reserve) / PushT-v0",
            ratio,
            "×",
            "≥ 4",
            _at_least(ratio, 4.0),
            "" if ratio is not None else PEER_MISSING,
        ),
    ]


# ---------------------------------------------------------------- shields
def _states(spec: RobotSpec, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Twists inside the velocity polytope and random commands (a mix of feasible and not)."""
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(count, 3)) * 0.5
    q *= np.minimum(1.0, np.asarray(velocity_reserve(spec, q)))[:, None] * rng.uniform(0.1, 0.9, (count, 1))
    qc = rng.normal(size=(count, 3)) * rng.choice([0.1, 0.5, 1.5], (count, 1))
    return q, qc


def _single_us(
    fn: Callable[[np.ndarray, np.ndarray], object], q: np.ndarray, qc: np.ndarray, calls: int, reps: int
) -> float:
    """Median µs per call of fn(q_k, qc_k), cycling through the states (the loop's own cost taken off)."""
    pairs = [(q[i % len(q)], qc[i % len(q)]) for i in range(calls)]

    def loop(f: Callable[[np.ndarray, np.ndarray], object]) -> float:
        t0 = time.perf_counter()
        for a, b in pairs:
            f(a, b)
        return (time.perf_counter() - t0) / calls

    per = [loop(fn) for _ in range(reps)]
    empty = min(loop(lambda a, b: None) for _ in range(reps))
    return (_median(per) - empty) * 1e6


def shield_rows(cfg: PerfConfig, dt: float = 0.02) -> list[Row]:
    """acceleration_reserve and ReserveShield.filter: 1 robot, then per robot in batches."""
    spec = load_robot(cfg.robot)
    shield = ReserveShield(spec)
    q, qc = _states(spec, 256, cfg.seed)
    reps = cfg.timing_repeats
    rows = []
    us = _single_us(
        lambda a, b: acceleration_reserve(spec, a, (b - a) / dt, shield.margins), q, qc, cfg.shield_calls, reps
    )
    rows.append(Row("shield.acceleration_reserve.1", "shield", "acceleration_reserve, 1 robot", us, "µs/call"))
    us = _single_us(lambda a, b: shield.filter(a, None, b, dt), q, qc, cfg.shield_calls, reps)
    rows.append(
        Row("shield.reserve.1", "shield", "ReserveShield.filter, 1 robot", us, "µs/call", "≤ 10", _at_most(us, 10.0))
    )
    for n in cfg.batches:
        qb, qcb = _states(spec, n, cfg.seed + n)
        xib = (qcb - qb) / dt
        number = max(1, 20_000 // n)
        s = _time_calls(partial(acceleration_reserve, spec, qb, xib, shield.margins), number, reps)
        rows.append(
            Row(
                f"shield.acceleration_reserve.{n}",
                "shield",
                f"acceleration_reserve, batch {n:,}",
                s / n * 1e6,
                "µs/robot",
            )
        )
        s = _time_calls(partial(shield.filter, qb, None, qcb, dt), number, reps)
        target, met = ("≤ 5 ms/batch", _at_most(s * 1e3, 5.0)) if n == 10_000 else ("", None)
        rows.append(
            Row(
                f"shield.reserve.{n}",
                "shield",
                f"ReserveShield.filter, batch {n:,}",
                s / n * 1e6,
                "µs/robot",
                target,
                met,
                f"{s * 1e3:.2f} ms per batch",
            )
        )
    return rows


def qp_rows(cfg: PerfConfig, reserve_us: float | None, dt: float = 0.02) -> list[Row]:
    """QPShield µs per call (1 robot) and its ratio to ReserveShield's."""
    from shields.qp import QPShield

    spec = load_robot(cfg.robot)
    qp = QPShield(spec)
    q, qc = _states(spec, 256, cfg.seed)
    us = _single_us(lambda a, b: qp.filter(a, None, b, dt), q, qc, cfg.qp_calls, max(1, cfg.timing_repeats // 2))
    st = qp.stats
    total = max(1, sum(st.values()))
    note = (
        f"{st['solves'] / total:.0%} OSQP solves, {st['passed'] / total:.0%} passed through, "
        f"{st['fallbacks']} fallbacks"
    )
    ratio = us / reserve_us if reserve_us else None
    return [
        Row("qp.1", "qp", "QPShield.filter (OSQP), 1 robot", us, "µs/call", note=note),
        Row(
            "ratio.qp_vs_reserve",
            "ratio",
            "QPShield / ReserveShield, per call",
            ratio,
            "×",
            "≥ 50",
            _at_least(ratio, 50.0),
        ),
    ]


# ---------------------------------------------------------------- simulator and the step's parts
def sim_rows(cfg: PerfConfig) -> list[Row]:
    """Simulator.step with constant setpoints: µs per control step and per substep."""
    spec = load_robot(cfg.robot)
    sim = Simulator(spec, SimConfig())
    # A steady circle of 0.3 m radius: every term of the substep is exercised and the robot stays clear of the walls.
    setpoints = np.asarray(spec.jacobian @ np.array([0.3, 0.0, 1.0]) / spec.wheel_radius)
    sim.reset()
    for _ in range(50):
        sim.step(setpoints)
    s = _time_calls(lambda: sim.step(setpoints), cfg.sim_steps, cfg.timing_repeats)
    sub = sim.config.substeps
    return [
        Row("sim.control_step", "sim", "Simulator.step, per control step", s * 1e6, "µs", note=f"{sub} substeps"),
        Row("sim.substep", "sim", "Simulator.step, per substep", s * 1e6 / sub, "µs"),
    ]


class _Stopwatch:
    """Wraps a callable and adds up the wall time spent in it."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.total = 0.0

    def __call__(self, *args: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.fn(*args)
        finally:
            self.total += time.perf_counter() - t0


def step_breakdown(cfg: PerfConfig, shield: str = "reserve") -> dict[str, float]:
    """Seconds per env step spent in the shield, the simulator and the rest (random actions)."""
    env = gym.make("KiwiDrive-v0", robot=cfg.robot, shield=shield)
    env.reset(seed=cfg.seed)
    env.action_space.seed(cfg.seed)
    core: Any = env.unwrapped
    shield_sw, sim_sw = _Stopwatch(core.shield.filter), _Stopwatch(core.sim.step)
    core.shield.filter, core.sim.step = shield_sw, sim_sw  # instance attributes shadow the methods
    actions = [env.action_space.sample() for _ in range(cfg.share_steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    total = time.perf_counter() - t0
    env.close()
    n = cfg.share_steps
    return {"step": total / n, "shield": shield_sw.total / n, "sim": sim_sw.total / n}


def share_rows(cfg: PerfConfig) -> list[Row]:
    """Where KiwiDrive-v0's (reserve) step time goes."""
    b = step_breakdown(cfg)
    step = b["step"]
    rest = step - b["shield"] - b["sim"]
    note = f"env step {step * 1e6:.0f} µs"
    return [
        Row(
            "share.shield",
            "share",
            "shield share of the env step",
            100 * b["shield"] / step,
            "%",
            "≤ 15",
            _at_most(100 * b["shield"] / step, 15.0),
            f"{b['shield'] * 1e6:.1f} µs of {note}",
        ),
        Row(
            "share.sim",
            "share",
            "simulator share of the env step",
            100 * b["sim"] / step,
            "%",
            note=f"{b['sim'] * 1e6:.0f} µs",
        ),
        Row(
            "share.rest",
            "share",
            "env rest (obs, reward, info, wrappers)",
            100 * rest / step,
            "%",
            note=f"{rest * 1e6:.0f} µs",
        ),
    ]


def profile_env(cfg: PerfConfig, top: int = 15) -> str:
    """cProfile of KiwiDrive-v0 (reserve) under random actions: the ``top`` functions by own time."""
    env = gym.make("KiwiDrive-v0", robot=cfg.robot, shield="reserve")
    env.reset(seed=cfg.seed)
    env.action_space.seed(cfg.seed)
    actions = [env.action_space.sample() for _ in range(cfg.share_steps)]
    prof = cProfile.Profile()
    prof.enable()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    prof.disable()
    env.close()
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    stats.strip_dirs().sort_stats("tottime").print_stats(top)
    return buf.getvalue()


# ---------------------------------------------------------------- the run
@dataclass
class PerfResult:
    """Everything one run measured."""

    config: PerfConfig
    meta: dict[str, Any] = field(default_factory=dict)
    rows: list[Row] = field(default_factory=list)

    def get(self, key: str) -> Row | None:
        """The row with this key, if measured."""
        return next((r for r in self.rows if r.key == key), None)

    def to_json(self) -> dict[str, Any]:
        """The JSON document (rows keyed by ``Row.key``, in table order)."""
        return {"schema": 1, "config": asdict(self.config), "meta": self.meta, "rows": [asdict(r) for r in self.rows]}


def measure(
    cfg: PerfConfig, peer_python: str | Path | None = None, log: Callable[[str], None] | None = None
) -> PerfResult:
    """Run every measurement of ``cfg`` on one core; ``log`` hears progress."""
    say = log or (lambda _msg: None)
    res = PerfResult(cfg)
    res.meta = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "load_before": list(os.getloadavg()),
    }
    with one_core() as cores:
        res.meta["cores"] = cores
        steps = [
            ("envs", lambda: env_rows(cfg)),
            ("peer", lambda: peer_rows(cfg, peer_python, _value(res, "env.KiwiDrive-v0.reserve"))),
            ("shields", lambda: shield_rows(cfg)),
            ("qp", lambda: qp_rows(cfg, _value(res, "shield.reserve.1"))),
            ("simulator", lambda: sim_rows(cfg)),
            ("step breakdown", lambda: share_rows(cfg)),
        ]
        for name, fn in steps:
            say(f"measuring {name} ...")
            t0 = time.perf_counter()
            res.rows.extend(fn())
            res.meta.setdefault("seconds", {})[name] = round(time.perf_counter() - t0, 2)
    res.meta["load_after"] = list(os.getloadavg())
    return res


def _value(res: PerfResult, key: str) -> float | None:
    row = res.get(key)
    return None if row is None else row.value


def _fmt(value: float | None) -> str:
    if value is None:
        return "n/a"
    if not math.isfinite(value):
        return str(value)
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    if abs(value) >= 100:
        return f"{value:.0f}"
    if abs(value) >= 10:
        return f"{value:.1f}"
    return f"{value:.3g}" if abs(value) < 1 else f"{value:.2f}"


def format_table(res: PerfResult) -> str:
    """The table as Markdown (readable in a terminal, pasteable into docs)."""
    m, c = res.meta, res.config
    cores = m.get("cores", {})
    head = (
        f"kiwi perf: robot {c.robot}, {c.env_steps:,} env steps × {c.repeats} (median), "
        f"pinned to core {cores.get('pinned')} of {cores.get('affinity_before')}, "
        f"load average {m.get('load_before', [0])[0]:.2f} → {m.get('load_after', [0])[0]:.2f}, "
        f"Python {m.get('python')}"
    )
    lines = [
        head,
        "",
        "| section | measurement | value | unit | target | met | note |",
        "|---|---|---:|---|---|---|---|",
    ]
    for r in res.rows:
        met = {True: "met", False: "missed", None: ""}[r.met]
        value = _fmt(r.value) if r.value is not None else (r.note if r.note.startswith(PEER_MISSING) else "n/a")
        note = "" if value == r.note else r.note
        lines.append(f"| {r.section} | {r.what} | {value} | {r.unit} | {r.target} | {met} | {note} |")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``kiwi perf``."""
    make = PerfConfig.quick if args.quick else PerfConfig
    cfg = make(robot=args.robot)
    res = measure(cfg, args.peer_python, log=lambda msg: print(msg, file=sys.stderr, flush=True))
    table = format_table(res)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "perf.json").write_text(json.dumps(res.to_json(), indent=2, allow_nan=True) + "\n")
    print(f"\nwrote {out / 'perf.json'}")
    if args.profile:
        print("\ncProfile of KiwiDrive-v0 (reserve), by own time:\n")
        print(profile_env(cfg, args.profile))
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``kiwi perf``."""
    p = subparsers.add_parser(
        "perf",
        help="measure env steps/s, shield and simulator costs beside a peer env and a QP shield",
        description="One run: env steps/s (every shield, obstacles, CartPole-v1, gym-pusht PushT-v0 in a "
        "peer interpreter), λ/σ and ReserveShield µs per call (1 robot and batches), QPShield, the "
        "simulator per step and substep, and the shield's share of an env step. Prints a table, "
        "writes DIR/perf.json.",
    )
    p.add_argument("--quick", action="store_true", help="2k env steps, one repeat, no 100k batch (under a minute)")
    p.add_argument("--out", default="out/perf", metavar="DIR", help="folder for perf.json (default: out/perf)")
    p.add_argument(
        "--peer-python",
        default=".venv-peer/bin/python",
        metavar="PATH",
        help="interpreter with gym-pusht 0.1.8 for the PushT-v0 peer (default: .venv-peer/bin/python, "
        "made by `make peer-venv`)",
    )
    p.add_argument("--robot", default="kiwi_tall", metavar="NAME", help="robot preset (default: kiwi_tall)")
    p.add_argument(
        "--profile", type=int, default=0, metavar="N", help="also print the env step's top N functions (cProfile)"
    )
    p.set_defaults(func=run)
    return p
