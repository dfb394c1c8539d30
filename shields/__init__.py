"""Shields: every command passes through one before it reaches the wheels.

``make_shield(name, spec, **params)`` builds one by name; the names are
:data:`SHIELD_NAMES`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from kiwi_env.config import ConfigError, build
from kiwi_env.spec import RobotSpec, load_robot
from shields.base import BINDING_NAMES, Shield, ShieldReport, ShieldResult
from shields.constant import ConstantLimitShield, LimitBox, NoShield, datasheet_box, safe_box
from shields.reserve import (
    SHIELD_DEFAULT_MARGINS,
    Margins,
    ReserveShield,
    acceleration_reserve,
    acceleration_reserve_detail,
    velocity_reserve,
)

__all__ = [
    "BINDING_NAMES",
    "SHIELD_NAMES",
    "ConstantLimitShield",
    "LimitBox",
    "Margins",
    "NoShield",
    "ReserveShield",
    "Shield",
    "ShieldReport",
    "ShieldResult",
    "acceleration_reserve",
    "acceleration_reserve_detail",
    "datasheet_box",
    "make_shield",
    "safe_box",
    "velocity_reserve",
]


def _reserve(spec: RobotSpec, **params: Any) -> Shield:
    margins = params.pop("margins", None)
    if margins is None and not params:
        return ReserveShield(spec)  # the shield's default margins
    if margins is None or isinstance(margins, dict):
        base = {
            "k_mu": SHIELD_DEFAULT_MARGINS.k_mu,
            "k_n": SHIELD_DEFAULT_MARGINS.k_n,
            "k_tau": SHIELD_DEFAULT_MARGINS.k_tau,
        }
        margins = build(Margins, {**base, **(margins or {}), **params}, "make_shield('reserve')")
    elif params:
        raise ConfigError(
            "make_shield('reserve')", next(iter(params)), "give margins either as Margins or as k_mu/k_n/k_tau"
        )
    return ReserveShield(spec, margins)


def _constant(preset: str) -> Callable[..., Shield]:
    def factory(spec: RobotSpec, scale_velocities: bool = False, **params: Any) -> Shield:
        if params:
            raise ConfigError(
                f"make_shield('constant-{preset}')", next(iter(params)), "unknown parameter; valid: scale_velocities"
            )
        box = safe_box(spec) if preset == "safe" else datasheet_box(spec)
        return ConstantLimitShield(spec, box, scale_velocities, name=f"constant-{preset}")

    return factory


def _none(spec: RobotSpec, **params: Any) -> Shield:
    if params:
        raise ConfigError("make_shield('none')", next(iter(params)), "takes no parameters")
    return NoShield(spec)


def _qp(spec: RobotSpec, **params: Any) -> Shield:
    from shields.qp import QPShield  # optional solver dependency, imported on demand

    return QPShield(spec, **params)


_FACTORIES: dict[str, Callable[..., Shield]] = {
    "reserve": _reserve,
    "constant-safe": _constant("safe"),
    "constant-datasheet": _constant("datasheet"),
    "none": _none,
    "qp": _qp,
}

#: Valid names for :func:`make_shield`.
SHIELD_NAMES: tuple[str, ...] = tuple(_FACTORIES)


def make_shield(name: str, spec: RobotSpec | str, **params: Any) -> Shield:
    """Build a shield by name for a robot.

    Args:
        name: one of :data:`SHIELD_NAMES`.
        spec: a :class:`RobotSpec`, a preset name or a YAML path.
        **params: shield parameters (``k_mu``, ``k_n``, ``k_tau`` or ``margins`` for
            ``reserve``, each defaulting to :data:`SHIELD_DEFAULT_MARGINS`, i.e.
            k_mu = 0.9; ``scale_velocities`` for the constant ones).

    Raises:
        ConfigError: an unknown name (the message lists the valid ones) or parameter.
    """
    if name not in _FACTORIES:
        raise ConfigError("shield", "", f"unknown shield {name!r}; choose one of: {', '.join(SHIELD_NAMES)}")
    return _FACTORIES[name](load_robot(spec), **params)
