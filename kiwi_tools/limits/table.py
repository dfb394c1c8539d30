"""The numbers of ``kiwi limits``: top speeds, acceleration limits with what binds, tipover, boxes.

Each row is read off the shield (:func:`shields.acceleration_reserve_detail`
and its constraint rows), so the table follows the model the shield runs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kiwi_model import mechanics
from kiwi_model.spec import RobotSpec
from shields import reserve as _reserve
from shields.base import BINDING_NAMES
from shields.constant import LimitBox, datasheet_box, safe_box
from shields.reserve import acceleration_reserve_detail, constraint_values, velocity_reserve

from .boundaries import planar_direction, table_directions, wheel_angle

_FAMILIES: tuple[str, ...] = ("slip", "tipover", "torque")
_TIE = 1e-9  # relative: constraints this close to the minimum bind together (symmetry)


def _row_labels(spec: RobotSpec) -> tuple[np.ndarray, np.ndarray]:
    """(kind name, wheel) of each row of :func:`shields.reserve.constraint_values`, each (5n,).

    Read from the shield (it owns the row layout), so the labels follow it.
    """
    kinds, wheels = _reserve.constraint_labels(spec)
    return np.array(kinds), np.asarray(wheels)


def _row_scales(spec: RobotSpec, q: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """For each constraint row, the scale on ξ at which it becomes tight (+inf if never), (..., 5n)."""
    return _reserve.tight_scales(*constraint_values(spec, q, xi))


def _binds_text(kinds: list[str], wheels: list[list[int]]) -> str:
    parts = [f"{k} {','.join(f'w{i}' for i in w)}" if w else k for k, w in zip(kinds, wheels, strict=True)]
    return " & ".join(parts)


def _accel_row(spec: RobotSpec, q: np.ndarray, xi: np.ndarray, label: str, unit: str) -> dict[str, Any]:
    """σ(q, ξ) with what binds (ties included) and the limit of each constraint family alone."""
    sigma, code, wheel, infeasible = (np.asarray(x).item() for x in acceleration_reserve_detail(spec, q, xi))
    r = _row_scales(spec, q, xi)
    kinds, wheels = _row_labels(spec)
    row: dict[str, Any] = {"label": label, "vector": tuple(float(v) for v in xi), "value": float(sigma), "unit": unit}
    row.update({fam: float(np.min(r[kinds == fam])) for fam in _FAMILIES})
    row["infeasible"] = bool(infeasible)
    row["binding"] = BINDING_NAMES[int(code)]
    if infeasible or not math.isfinite(sigma):
        row["wheels"] = [int(wheel)] if wheel >= 0 else []
        row["binds"] = ("state infeasible: " if infeasible else "") + _binds_text([row["binding"]], [row["wheels"]])
        return row
    tight = r <= sigma * (1.0 + _TIE) + 1e-12
    order = [row["binding"]] + [k for k in _FAMILIES if k != row["binding"] and np.any(tight & (kinds == k))]
    tied = [sorted({int(w) for w in wheels[tight & (kinds == k)]}) for k in order]
    row["wheels"] = tied[0]
    row["binds"] = _binds_text(order, tied)
    return row


def _accel_rows(spec: RobotSpec, q: np.ndarray) -> dict[str, dict[str, Any]]:
    rows = {key: _accel_row(spec, q, u, label, "m/s²") for key, (label, u) in table_directions(spec).items()}
    for key, sign in (("+alpha", 1.0), ("-alpha", -1.0)):
        rows[key] = _accel_row(spec, q, np.array([0.0, 0.0, sign]), f"{key[0]}α (yaw)", "rad/s²")
    return rows


def _speed_row(spec: RobotSpec, u: np.ndarray, label: str, unit: str) -> dict[str, Any]:
    lam = float(velocity_reserve(spec, u))
    w = np.abs(mechanics.wheel_speeds(spec, lam * u))
    at_max = [int(i) for i in np.flatnonzero(w >= spec.motor.max_speed * (1.0 - _TIE))]
    return {"label": label, "vector": tuple(float(v) for v in u), "value": lam, "unit": unit, "wheels": at_max}


def _box_dict(box: LimitBox) -> dict[str, tuple[float, float, float]]:
    return {"max_velocity": box.max_velocity, "max_accel": box.max_accel, "max_decel": box.max_decel}


def limits_table(spec: RobotSpec, twist: np.ndarray | None = None) -> dict[str, Any]:
    """Every number ``kiwi limits`` prints, for reuse and testing.

    Args:
        spec: the robot.
        twist: optional twist (v_x, v_y, ω) [m/s, m/s, rad/s] for a second set
            of acceleration limits.

    Returns:
        A dict with ``top_speed`` and ``accel_rest`` (and ``accel_twist`` when a
        twist is given), each mapping a direction key (``+x``, ``-x``, ``+y``,
        ``-y``, ``between``, and ``rotation`` resp. ``+alpha``/``-alpha``) to a
        row with ``label``, ``vector``, ``value``, ``unit`` and ``wheels`` (the
        acceleration rows add ``binding``, ``binds`` and the limit of each
        constraint family alone: ``slip``, ``tipover``, ``torque``);
        ``front_rear`` (rows ``toward`` / ``away`` from wheel 0 at rest and
        their ``ratio``); ``tipover`` (``toward`` / ``away``, tipover rows alone);
        ``boxes`` (``constant-safe``, ``constant-datasheet``).
    """
    rest = np.zeros(3)
    speeds = {key: _speed_row(spec, u, label, "m/s") for key, (label, u) in table_directions(spec).items()}
    speeds["rotation"] = _speed_row(spec, np.array([0.0, 0.0, 1.0]), "pure rotation ω", "rad/s")
    toward = planar_direction(wheel_angle(spec, 0))
    front_rear = {
        "toward": _accel_row(spec, rest, toward, "toward wheel 0", "m/s²"),
        "away": _accel_row(spec, rest, -toward, "away from wheel 0", "m/s²"),
    }
    front_rear["ratio"] = front_rear["toward"]["value"] / front_rear["away"]["value"]
    table: dict[str, Any] = {
        "robot": spec.name or "robot",
        "twist": None if twist is None else tuple(float(v) for v in twist),
        "top_speed": speeds,
        "accel_rest": _accel_rows(spec, rest),
        "accel_twist": None if twist is None else _accel_rows(spec, np.asarray(twist, dtype=float)),
        "front_rear": front_rear,
        "tipover": {"toward": front_rear["toward"]["tipover"], "away": front_rear["away"]["tipover"]},
        "boxes": {"constant-safe": _box_dict(safe_box(spec)), "constant-datasheet": _box_dict(datasheet_box(spec))},
    }
    return table
