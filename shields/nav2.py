"""Nav2's ``velocity_smoother`` parameters, read into a :class:`LimitBox` and written back.

A Nav2 params file holds the smoother's limits as Nav2 writes them::

    velocity_smoother:
      ros__parameters:
        max_velocity: [0.5, 0.5, 2.5]      # upper bounds (x, y, theta)
        min_velocity: [-0.5, -0.5, -2.5]   # lower bounds, <= 0
        max_accel: [2.5, 2.5, 3.2]         # > 0
        max_decel: [-2.5, -2.5, -3.2]      # negative, as Nav2 requires
        deadband_velocity: [0.0, 0.0, 0.0]
        scale_velocities: false

:func:`read_nav2` takes such a file (a whole Nav2 params file, its
``velocity_smoother`` node being read and the other nodes left alone; or the
``ros__parameters`` mapping; or the bare parameters) and refuses what Nav2
refuses: a positive ``max_decel``, a negative ``max_accel`` or
``max_velocity``, a positive ``min_velocity`` (so no minimum is above its
maximum), lists that are not 3 long (Nav2's 6-value form is for bases that move in 3-D).
The four limits are required (Nav2's defaults are a differential drive's).

Honoured: ``max_velocity``, ``min_velocity``, ``max_accel``, ``max_decel``,
``deadband_velocity`` and ``scale_velocities``. Read and ignored, since the
simulation decides them: ``smoothing_frequency`` (the shield steps once per
control period), ``feedback`` (the state estimator's ``feedback`` option
decides; its value is still checked), ``velocity_timeout``, ``odom_topic``,
``odom_duration``, ``use_realtime_priority``, ``use_sim_time``,
``enable_stamped_cmd_vel``, ``bond_heartbeat_period``. Any other key is an
error naming it.

:func:`nav2_block` writes a box back as a block to paste into a Nav2 params
file; its numbers are Python's shortest exact form, so it reads back into
the same box, float for float.

The shield name ``nav2:PATH`` (:func:`shields.make_shield`) runs the box of
such a file as a :class:`ConstantLimitShield`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kiwi_model.config import ConfigError, FieldError, parse_yaml
from shields.constant import LimitBox

__all__ = ["NAV2_PREFIX", "Nav2Limits", "nav2_block", "nav2_label", "parse_nav2", "read_nav2"]

#: The shield-name prefix of a Nav2 params file: ``nav2:PATH``.
NAV2_PREFIX = "nav2:"

_LIMITS = ("max_velocity", "min_velocity", "max_accel", "max_decel")
_HONOURED = (*_LIMITS, "deadband_velocity", "scale_velocities")
_IGNORED = (
    "smoothing_frequency",
    "feedback",
    "velocity_timeout",
    "odom_topic",
    "odom_duration",
    "use_realtime_priority",
    "use_sim_time",
    "enable_stamped_cmd_vel",
    "bond_heartbeat_period",
)
_FEEDBACK = ("OPEN_LOOP", "CLOSED_LOOP")
# Nav2's sign rules, each with what to write instead.
_SIGNS = {
    "max_velocity": (lambda v: v >= 0, "Nav2 needs every max_velocity >= 0 (an upper bound)"),
    "min_velocity": (lambda v: v <= 0, "Nav2 needs every min_velocity <= 0 (a lower bound: -0.5 allows 0.5 backwards)"),
    "max_accel": (lambda v: v > 0, "every max_accel must be > 0 (Nav2 refuses a negative one; 0 locks the axis)"),
    "max_decel": (
        lambda v: v < 0,
        "every max_decel must be < 0: Nav2 writes decelerations negative and refuses a positive one (0 never stops)",
    ),
}


@dataclass(frozen=True)
class Nav2Limits:
    """What a ``velocity_smoother`` block sets for the shield.

    Attributes:
        box: the limits (max_decel kept as magnitudes, as :class:`LimitBox` does).
        scale_velocities: Nav2's ``scale_velocities`` (the axes scaled together).
    """

    box: LimitBox
    scale_velocities: bool = False


def _block(data: Any, source: str) -> tuple[Mapping[str, Any], str]:
    """(the smoother's parameters, their dotted prefix) from a params file, its node or the bare block."""
    if not isinstance(data, Mapping):
        raise ConfigError(source, "", f"expected a mapping (a Nav2 params file), got {type(data).__name__}")
    prefix = ""
    if "velocity_smoother" in data:  # a whole params file: the other nodes are not ours to read
        data, prefix = data["velocity_smoother"], "velocity_smoother."
        if not isinstance(data, Mapping) or "ros__parameters" not in data:
            raise ConfigError(source, "velocity_smoother", "expected a mapping with ros__parameters")
    if "ros__parameters" in data:
        extra = [k for k in data if k != "ros__parameters"]
        if extra:
            raise ConfigError(source, f"{prefix}{extra[0]}", "unknown key beside ros__parameters")
        data, prefix = data["ros__parameters"], f"{prefix}ros__parameters."
        if not isinstance(data, Mapping):
            raise ConfigError(source, prefix[:-1], f"expected a mapping of parameters, got {data!r}")
    return data, prefix


def _triple(value: Any, key: str, source: str) -> tuple[float, float, float]:
    """Three finite numbers [x, y, theta], as floats."""
    ok = isinstance(value, list) and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if not ok:
        raise ConfigError(source, key, f"expected a list of 3 numbers [x, y, theta], got {value!r}")
    if len(value) != 3:
        raise ConfigError(source, key, f"needs 3 values [x, y, theta] (a planar base), got {len(value)}")
    return (float(value[0]), float(value[1]), float(value[2]))


def _check_extras(block: Mapping[str, Any], prefix: str, source: str) -> bool:
    """Check the keys besides the limits; returns ``scale_velocities``."""
    for key in block:
        if key not in _HONOURED and key not in _IGNORED:
            known = ", ".join((*_HONOURED, *_IGNORED))
            raise ConfigError(source, f"{prefix}{key}", f"not a velocity_smoother parameter; known: {known}")
    feedback = block.get("feedback", "OPEN_LOOP")
    if feedback not in _FEEDBACK:
        raise ConfigError(source, f"{prefix}feedback", f"got {feedback!r}; Nav2 takes OPEN_LOOP or CLOSED_LOOP")
    scale = block.get("scale_velocities", False)
    if not isinstance(scale, bool):
        raise ConfigError(source, f"{prefix}scale_velocities", f"expected true or false, got {scale!r}")
    return scale


def parse_nav2(data: Any, source: str) -> Nav2Limits:
    """The limits of a parsed Nav2 params document (see the module doc for what it may hold).

    Args:
        data: the parsed YAML (a params file, a ``ros__parameters`` mapping or the bare block).
        source: where it came from, named in errors.

    Raises:
        ConfigError: a missing limit, an unknown key, a list not 3 long or a value Nav2 refuses (names the key).
    """
    block, prefix = _block(data, source)
    scale = _check_extras(block, prefix, source)
    values: dict[str, tuple[float, float, float]] = {}
    for key in _LIMITS:
        if key not in block:
            raise ConfigError(source, f"{prefix}{key}", "missing; give the 3 values [x, y, theta] Nav2 takes")
        values[key] = _triple(block[key], f"{prefix}{key}", source)
        ok, rule = _SIGNS[key]
        if not all(ok(v) for v in values[key]):
            raise ConfigError(source, f"{prefix}{key}", f"{rule}; got {list(values[key])}")
    dead = block.get("deadband_velocity", [0.0, 0.0, 0.0])
    deadband = _triple(dead, f"{prefix}deadband_velocity", source)
    try:
        box = LimitBox(
            values["max_velocity"], values["max_accel"], values["max_decel"], values["min_velocity"], deadband
        )
    except FieldError as exc:
        raise ConfigError(source, f"{prefix}{exc.field}", exc.problem) from None
    return Nav2Limits(box, scale)


def read_nav2(path: str | Path) -> Nav2Limits:
    """The limits of a Nav2 params file (strict YAML 1.2, see :func:`parse_nav2`).

    Raises:
        ConfigError: the file is missing or unreadable, or :func:`parse_nav2` refuses it.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(str(p), "", "file not found (a Nav2 params file with velocity_smoother limits)")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), "", f"cannot read the file as UTF-8 text: {exc}") from None
    return parse_nav2(parse_yaml(text, str(p)), str(p))


def _numbers(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def nav2_block(box: LimitBox, comment: str, scale_velocities: bool = False) -> str:
    """A ``velocity_smoother`` block to paste into a Nav2 params file, in Nav2's signs.

    Args:
        box: the limits.
        comment: the first line's comment (what robot and box these are).
        scale_velocities: Nav2's ``scale_velocities``.

    Returns:
        The YAML text (ends with a newline); :func:`parse_nav2` reads it back into ``box``.
    """
    lines = [
        f"# {comment}",
        "velocity_smoother:",
        "  ros__parameters:",
        f"    max_velocity: {_numbers(box.max_velocity)}",
        f"    min_velocity: {_numbers(box.lower_velocity)}",
        f"    max_accel: {_numbers(box.max_accel)}",
        f"    max_decel: {_numbers(tuple(-v for v in box.max_decel))}",
        f"    deadband_velocity: {_numbers(box.deadband_velocity)}",
        f"    scale_velocities: {'true' if scale_velocities else 'false'}",
    ]
    return "\n".join(lines) + "\n"


def nav2_label(path: str) -> str:
    """The short label of the shield ``nav2:PATH``: ``nav2:<file stem>`` (as the benchmark names robots)."""
    return f"{NAV2_PREFIX}{Path(path).stem}"
