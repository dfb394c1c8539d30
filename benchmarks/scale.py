"""Wall time of the benchmark and a sweep per backend at 1 and 2 workers, Ray's cost per task, a cluster estimate.

    python benchmarks/scale.py                       # the default benchmark and configs/sweep/small.yaml
    python benchmarks/scale.py --quick               # kiwi benchmark --quick instead (minutes less)
    python benchmarks/scale.py --what sweep overhead # some rows only

Each row runs the real command (``kiwi benchmark`` / ``kiwi sweep``) in a fresh
subprocess into its own folder under ``--out`` and times it whole (imports, Ray
start-up, outputs included), with the machine's load average beside it (the
machine may be shared: compare rows of one run). Each backend's results are
checked equal to the first row's (the benchmark's episodes; the sweep's records
but for wall times). A rerun with ``--resume`` of a finished folder runs no task
and times the fixed cost (start-up and outputs). The overhead rows time N
trivial tasks through :func:`kiwi_tools.executor.run_tasks`. The table and the
16-node estimate go to stdout and ``OUT/scale.md`` (figures in ``OUT/scale.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kiwi_tools.executor import run_tasks  # noqa: E402
from kiwi_tools.sweep import NONDETERMINISTIC  # noqa: E402


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def _run(cmd: list[str], log: Path) -> tuple[float, str]:
    """Wall time of ``cmd`` and the load average before it; stops the script if it fails."""
    load = _load()
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        code = subprocess.call(cmd, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT)
    elapsed = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"{' '.join(cmd)} exited {code}; see {log}")
    return elapsed, load


def _episodes(out: Path) -> Any:
    return json.loads((out / "results.json").read_text())["episodes"]


def _records(out: Path) -> Any:
    rows = [json.loads(line) for line in (out / "sweep.jsonl").read_text().splitlines()]
    return {
        r["key"]: {k: v for k, v in r["record"].items() if k not in NONDETERMINISTIC} for r in rows if "record" in r
    }


def time_command(
    what: str, base: list[str], results: Any, out: Path, backends: list[str], workers: list[int]
) -> list[dict[str, Any]]:
    """Rows for one command: each backend x worker count, then the fixed cost (a --resume of a finished folder)."""
    rows, first = [], None
    for backend in backends:
        for w in workers:
            folder = out / f"{what}-{backend}-{w}"
            shutil.rmtree(folder, ignore_errors=True)
            cmd = [*base, "--out", str(folder), "--backend", backend, "--workers", str(w)]
            wall, load = _run(cmd, out / f"{folder.name}.log")
            got = results(folder)
            first = got if first is None else first
            rows.append(
                {"what": what, "backend": backend, "workers": w, "wall_s": wall, "load": load, "same": got == first}
            )
            print(
                f"{what:9s} {backend:5s} {w} workers: {wall:7.1f} s (load {load}), "
                f"results as the first row: {got == first}"
            )
    folder = out / f"{what}-{backends[0]}-{workers[0]}"
    wall, load = _run([*base, "--out", str(folder), "--workers", "1", "--resume"], out / f"{what}-resume.log")
    rows.append({"what": what, "backend": "fixed", "workers": 1, "wall_s": wall, "load": load, "same": True})
    print(f"{what:9s} fixed cost (--resume, nothing to run): {wall:.1f} s (load {load})")
    return rows


def _noop(i: int) -> int:
    return i


def overhead(n: int) -> list[dict[str, Any]]:
    """Seconds per trivial task through the executor: in-process, a 2-process pool, a local 2-CPU Ray."""
    rows = []
    for backend, w in (("local", 1), ("local", 2), ("ray", 2)):
        started = 0.0
        if backend == "ray":
            import ray

            t0 = time.perf_counter()
            ray.init(num_cpus=w, include_dashboard=False, logging_level="WARNING")
            started = time.perf_counter() - t0
        try:
            run_tasks(_noop, list(range(min(n, 20))), workers=w, backend=backend)  # warm the workers up
            load = _load()
            t0 = time.perf_counter()
            run_tasks(_noop, list(range(n)), workers=w, backend=backend)
            per = (time.perf_counter() - t0) / n
        finally:
            if backend == "ray":
                ray.shutdown()
        rows.append({"backend": backend, "workers": w, "tasks": n, "per_task_s": per, "start_s": started, "load": load})
        extra = f", ray.init {started:.1f} s" if backend == "ray" else ""
        print(f"overhead  {backend:5s} {w} workers: {per * 1e3:.2f} ms per task over {n} (load {load}{extra})")
    return rows


def estimate(
    rows: list[dict[str, Any]], over: list[dict[str, Any]], tasks: dict[str, int], nodes: int, cores: int
) -> list[str]:
    """A cluster of ``nodes`` x ``cores``, from the 1-worker local time, the fixed cost and Ray's per-task cost."""
    ray = next((o for o in over if o["backend"] == "ray"), None)
    lines = []
    for what, n in tasks.items():
        mine = {(r["backend"], r["workers"]): r["wall_s"] for r in rows if r["what"] == what}
        if ("local", 1) not in mine or ("fixed", 1) not in mine:
            continue
        fixed, work = mine[("fixed", 1)], mine[("local", 1)] - mine[("fixed", 1)]
        per_task = work / n
        slots = nodes * cores
        waves = math.ceil(n / slots)
        o = ray["per_task_s"] if ray else 0.0
        start = ray["start_s"] if ray else 0.0
        total = fixed + start + waves * per_task + n * o
        lines.append(
            f"- {what}: {n} tasks of {per_task:.2f} s each (local, 1 worker, minus the {fixed:.1f} s fixed cost); "
            f"on {nodes} nodes x {cores} cores = {slots} workers: {waves} wave(s) -> "
            f"{fixed:.1f} + {start:.1f} (Ray start) + {waves} x {per_task:.2f} + {n} x {o * 1e3:.2f} ms "
            f"= {total:.1f} s "
            f"(vs {mine[('local', 1)]:.1f} s on 1 worker here)"
        )
    return lines


def markdown(rows: list[dict[str, Any]], over: list[dict[str, Any]]) -> str:
    """The table docs/scale.md quotes."""
    out = ["| job | backend | workers | wall [s] | results as row 1 | load (1/5/15 min) |", "|---|---|---|---|---|---|"]
    for r in rows:
        same = "-" if r["backend"] == "fixed" else ("yes" if r["same"] else "NO")
        name = "fixed cost (--resume, no task)" if r["backend"] == "fixed" else r["backend"]
        out.append(f"| {r['what']} | {name} | {r['workers']} | {r['wall_s']:.1f} | {same} | {r['load']} |")
    if over:
        out += ["", "| trivial tasks | workers | per task [ms] | start [s] | load |", "|---|---|---|---|---|"]
        for o in over:
            start = f"{o['start_s']:.1f}" if o["backend"] == "ray" else "-"
            out.append(
                f"| {o['backend']} ({o['tasks']}) | {o['workers']} | {o['per_task_s'] * 1e3:.2f} | {start} "
                f"| {o['load']} |"
            )
    return "\n".join(out)


def main() -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--what", nargs="+", default=["benchmark", "sweep", "overhead"], choices=["benchmark", "sweep", "overhead"]
    )
    p.add_argument("--quick", action="store_true", help="kiwi benchmark --quick instead of the default suite")
    p.add_argument("--sweep", default="small", help="the sweep config to time (default configs/sweep/small.yaml)")
    p.add_argument("--backends", nargs="+", default=["local", "ray"])
    p.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    p.add_argument("--tasks", type=int, default=500, help="trivial tasks for the overhead rows")
    p.add_argument("--nodes", type=int, default=16)
    p.add_argument("--cores", type=int, default=os.cpu_count() or 1, help="cores per node (default: this machine's)")
    p.add_argument("--out", default="out/scale")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    kiwi = [sys.executable, "-m", "kiwi_tools.cli"]
    rows: list[dict[str, Any]] = []
    tasks: dict[str, int] = {}
    if "benchmark" in args.what:
        base = [*kiwi, "benchmark", *(["--quick"] if args.quick else [])]
        rows += time_command("benchmark", base, _episodes, out, args.backends, args.workers)
        tasks["benchmark"] = len(_episodes(out / f"benchmark-{args.backends[0]}-{args.workers[0]}"))
    if "sweep" in args.what:
        rows += time_command("sweep", [*kiwi, "sweep", args.sweep], _records, out, args.backends, args.workers)
        tasks["sweep"] = len(_records(out / f"sweep-{args.backends[0]}-{args.workers[0]}"))
    over = overhead(args.tasks) if "overhead" in args.what else []
    lines = estimate(rows, over, tasks, args.nodes, args.cores)
    text = "\n".join([markdown(rows, over), "", f"Estimate for {args.nodes} nodes of {args.cores} cores:", *lines])
    print("\n" + text)
    (out / "scale.md").write_text(text + "\n")
    (out / "scale.json").write_text(json.dumps({"rows": rows, "overhead": over, "estimate": lines}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
