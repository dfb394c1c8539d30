"""What ``kiwi limits`` prints: the plain-text table (from the dict :func:`limits_table` returns), and the
constant boxes as Nav2 ``velocity_smoother`` blocks."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kiwi_model.spec import RobotSpec
from shields.constant import datasheet_box, safe_box
from shields.nav2 import nav2_block


def twist_text(q: np.ndarray) -> str:
    """A twist as ``q = (vx m/s, vy m/s, ω rad/s)``, two decimals (titles, labels, messages)."""
    return f"q = ({q[0]:.2f} m/s, {q[1]:.2f} m/s, {q[2]:.2f} rad/s)"


def _fmt(x: float) -> str:
    return "inf" if math.isinf(x) else f"{x:.4f}"


def _aligned(header: list[str], rows: list[list[str]], right: set[int]) -> list[str]:
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    out = []
    for r in [header, *rows]:
        cells = [c.rjust(w) if k in right else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths, strict=True))]
        out.append("  " + "  ".join(cells).rstrip())
    return out


def _accel_block(rows: dict[str, dict[str, Any]]) -> list[str]:
    header = ["direction", "limit", "unit", "binds", "slip", "tipover", "torque"]
    body = [
        [r["label"], _fmt(r["value"]), r["unit"], r["binds"], _fmt(r["slip"]), _fmt(r["tipover"]), _fmt(r["torque"])]
        for r in rows.values()
    ]
    return _aligned(header, body, right={1, 4, 5, 6})


def format_table(table: dict[str, Any]) -> str:
    """The plain-text table ``kiwi limits`` prints."""
    lines = [f"kiwi limits: {table['robot']}", "", "Top speed (velocity reserve λ; wheels at Ω_max):"]
    body = [
        [r["label"], _fmt(r["value"]), r["unit"], ",".join(f"w{w}" for w in r["wheels"])]
        for r in table["top_speed"].values()
    ]
    lines += _aligned(["direction", "top speed", "unit", "saturated"], body, right={1})
    lines += ["", "Acceleration limits at rest (acceleration reserve σ; the last three: each constraint alone):"]
    lines += _accel_block(table["accel_rest"])
    if table["accel_twist"] is not None:
        vx, vy, w = table["twist"]
        lines += ["", f"Acceleration limits at twist (vx, vy, ω) = ({vx:g} m/s, {vy:g} m/s, {w:g} rad/s):"]
        lines += _accel_block(table["accel_twist"])
    fr = table["front_rear"]
    lines += ["", "Front-/rear-wheel-driven at rest (σ toward vs away from wheel 0):"]
    body = [[r["label"], _fmt(r["value"]), r["unit"], r["binds"]] for r in (fr["toward"], fr["away"])]
    body.append(["ratio toward / away", f"{fr['ratio']:.3f}", "", ""])
    lines += _aligned(["direction", "limit", "unit", "binds"], body, right={1})
    tip = table["tipover"]
    lines += ["", "Tipover limits at rest (a wheel lifts; tipover constraint alone):"]
    body = [["toward wheel 0", _fmt(tip["toward"]), "m/s²"], ["away from wheel 0", _fmt(tip["away"]), "m/s²"]]
    lines += _aligned(["direction", "limit", "unit"], body, right={1})
    lines += ["", "Constant-limit boxes (per axis x, y, θ; SI units):"]
    body = [
        [name, *(" ".join(f"{v:.4f}" for v in box[k]) for k in ("max_velocity", "max_accel", "max_decel"))]
        for name, box in table["boxes"].items()
    ]
    lines += _aligned(["preset", "max_velocity", "max_accel", "max_decel"], body, right=set())
    return "\n".join(lines)


def nav2_blocks(spec: RobotSpec) -> dict[str, str]:
    """The ``constant-safe`` and ``constant-datasheet`` boxes as Nav2 ``velocity_smoother`` blocks, by box name.

    Each block is a YAML document to paste into a Nav2 params file (or to give
    the benchmark as ``--shield nav2:FILE``); it reads back into the same box.
    """
    robot = spec.name or "robot"
    boxes = {"constant-safe": safe_box(spec), "constant-datasheet": datasheet_box(spec)}
    return {
        name: nav2_block(box, f"{robot}: the {name} box of `kiwi limits` (x, y, theta; m/s, rad/s, m/s², rad/s²)")
        for name, box in boxes.items()
    }
