"""Shields: every command passes through one before it reaches the wheels.

``make_shield(name, spec, **params)`` builds one by name; the names are
:data:`SHIELD_NAMES`. A name with ``+stop`` (``reserve+stop``) puts the stop
guard (:class:`StopGuard`) in front: it slows the command so the robot can
stop before what its range sensor sees; ``+stop-const`` is the same guard
with one deceleration for every direction (Nav2's model).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from kiwi_model.config import ConfigError, FieldError, build
from kiwi_model.spec import RobotSpec, load_robot
from shields.base import BINDING_NAMES, Shield, ShieldReport, ShieldResult
from shields.constant import ConstantLimitShield, LimitBox, NoShield, datasheet_box, safe_box
from shields.estimator import FEEDBACK_MODES, EstimatorConfig, StateEstimator
from shields.pipeline import EstimatedShield
from shields.reserve import (
    Margins,
    ReserveShield,
    acceleration_reserve,
    acceleration_reserve_detail,
    coasting_accel,
    shield_margins,
    velocity_reserve,
)
from shields.stop_guard import GUARD_MODELS, StopGuard
from shields.stopping import StopEstimate, stopping_distance

__all__ = [
    "BINDING_NAMES",
    "FEEDBACK_MODES",
    "GUARD_MODELS",
    "SHIELD_NAMES",
    "ConstantLimitShield",
    "EstimatedShield",
    "EstimatorConfig",
    "LimitBox",
    "Margins",
    "NoShield",
    "ReserveShield",
    "Shield",
    "ShieldReport",
    "ShieldResult",
    "StateEstimator",
    "StopEstimate",
    "StopGuard",
    "acceleration_reserve",
    "acceleration_reserve_detail",
    "coasting_accel",
    "datasheet_box",
    "make_pipeline",
    "make_shield",
    "safe_box",
    "shield_margins",
    "stopping_distance",
    "velocity_reserve",
]


def _reserve(spec: RobotSpec, **params: Any) -> Shield:
    margins = params.pop("margins", None)
    # Ablation switches of the shield step (both on by default); the rest are margins.
    steps: dict[str, Any] = {k: params.pop(k) for k in ("end_hold", "recovery") if k in params}
    if margins is None and not params:
        return _reserve_shield(spec, None, steps)  # the shield's default margins
    if margins is None or isinstance(margins, dict):
        default = shield_margins(spec)
        base = {"k_mu": default.k_mu, "k_n": default.k_n, "k_tau": default.k_tau}
        margins = build(Margins, {**base, **(margins or {}), **params}, "make_shield('reserve')")
    elif params:
        raise ConfigError(
            "make_shield('reserve')", next(iter(params)), "give margins either as Margins or as k_mu/k_n/k_tau"
        )
    return _reserve_shield(spec, margins, steps)


def _reserve_shield(spec: RobotSpec, margins: Margins | None, steps: dict[str, Any]) -> Shield:
    try:
        return ReserveShield(spec, margins, **steps)
    except FieldError as exc:  # ReserveShield's own checks, with the source added
        raise ConfigError("make_shield('reserve')", exc.field, exc.problem) from None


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

_GUARD_SUFFIXES = {"+stop": "reserve", "+stop-const": "constant"}

#: Valid names for :func:`make_shield`: the shields, and the reserve shield behind the stop guard
#: (any shield takes ``+stop`` or ``+stop-const``).
SHIELD_NAMES: tuple[str, ...] = (*_FACTORIES, "reserve+stop", "reserve+stop-const")

#: The stop guard's parameters and :class:`StopGuard`'s arguments.
_GUARD_KEYS = {
    "stop_clearance": "clearance",
    "stop_rays": "n_rays",
    "stop_radius": "radius",
    "stop_decel": "max_decel",
    "stop_reaction": "reaction_time",
}


def _split_guard(name: str, params: dict[str, Any]) -> tuple[str, dict[str, Any] | None]:
    """(base shield name, StopGuard keyword arguments or None), taking the guard's keys out of ``params``."""
    model: Any = params.pop("stop_guard", None)
    for suffix, guard_model in _GUARD_SUFFIXES.items():
        if name.endswith(suffix) and name[: -len(suffix)] in _FACTORIES:
            name, model = name[: -len(suffix)], guard_model if model in (None, True) else model
    if model is True:
        model = "reserve"
    given = [key for key in _GUARD_KEYS if key in params]
    guard = {_GUARD_KEYS[key]: params.pop(key) for key in given}
    if model in (None, False):
        if given:
            raise ConfigError(f"shield {name!r}", given[0], "a stop-guard option: use a +stop shield or stop_guard")
        return name, None
    if not isinstance(model, str):
        raise ConfigError(f"shield {name!r}", "stop_guard", f"expected true, false, reserve or constant, got {model!r}")
    return name, {"model": model, **guard}


_ESTIMATOR_KEYS = ("feedback", "command_delay", "encoder_noise", "tracking_noise", "deadband", "max_jerk")


def make_shield(name: str, spec: RobotSpec | str, **params: Any) -> Shield:
    """Build a shield by name for a robot.

    Args:
        name: one of :data:`SHIELD_NAMES`.
        spec: a :class:`RobotSpec`, a preset name or a YAML path.
        **params: shield parameters (``k_mu``, ``k_n``, ``k_tau`` or ``margins`` for
            ``reserve``, each defaulting to :func:`shield_margins` of the spec;
            ``scale_velocities`` for the constant ones).

    Returns:
        The pure shield core: it plans from the twist it is given. Put it behind
        its state estimator with :func:`make_pipeline` to run it on a robot.

    Raises:
        ConfigError: an unknown name (the message lists the valid ones) or parameter.
    """
    params = dict(params)
    base, guard = _split_guard(name, params) if isinstance(name, str) else (name, None)
    if base not in _FACTORIES:
        raise ConfigError("shield", "", f"unknown shield {name!r}; choose one of: {', '.join(SHIELD_NAMES)}")
    for key in _ESTIMATOR_KEYS:
        if key in params:
            raise ConfigError(
                f"make_shield({name!r})",
                key,
                "a state-estimator option: give it to make_pipeline or the env's shield_params",
            )
    core = _FACTORIES[base](load_robot(spec), **params)
    return core if guard is None else StopGuard(core, **guard)


def make_pipeline(name: str | Shield, spec: RobotSpec | str, **params: Any) -> EstimatedShield | StopGuard:
    """A shield behind its state estimator: what runs on a robot every control period (and in the env).

    Args:
        name: one of :data:`SHIELD_NAMES`, or a shield object to put behind the estimator.
        spec: a :class:`RobotSpec`, a preset name or a YAML path.
        **params: the shield's own parameters (see :func:`make_shield`) and the
            estimator's (:class:`EstimatorConfig`): ``feedback`` (default
            ``open_loop``), ``command_delay``, ``encoder_noise``, ``tracking_noise``, ``deadband``;
            and ``max_jerk`` [m/s^3]: the commanded acceleration changes by at most
            ``max_jerk`` T per period and axis (α: at the mean wheel distance).
            The stop guard's (a ``+stop`` name, or ``stop_guard`` true, ``reserve``
            or ``constant``): ``stop_clearance`` [m], ``stop_rays``, ``stop_radius``
            [m], ``stop_decel`` [m/s^2, constant model], ``stop_reaction`` [s].

    Returns:
        The :class:`EstimatedShield`; with a stop guard, the :class:`StopGuard`
        in front of it (it needs ``sense(ranges)`` every period).

    Raises:
        ConfigError: an unknown shield, parameter, feedback mode, or a bad value (names the field).
    """
    est = {k: params.pop(k) for k in _ESTIMATOR_KEYS if k in params and k != "max_jerk"}
    max_jerk = params.pop("max_jerk", None)
    label = name if isinstance(name, str) else getattr(name, "name", "shield")
    config = build(EstimatorConfig, est, f"shield {label!r}")
    if max_jerk is not None and (isinstance(max_jerk, bool) or not isinstance(max_jerk, int | float)):
        raise ConfigError(f"shield {label!r}", "max_jerk", f"expected a number [m/s^3] or none, got {max_jerk!r}")
    if isinstance(name, StopGuard):  # a guard object: its shield goes behind the estimator, the guard stays in front
        if not isinstance(name.inner, EstimatedShield):
            name.inner = make_pipeline(name.inner, spec, **params)
        return name
    guard = None
    if isinstance(name, str):
        name, guard = _split_guard(name, params)
        if name not in _FACTORIES:
            raise ConfigError("shield", "", f"unknown shield {label!r}; choose one of: {', '.join(SHIELD_NAMES)}")
    core = make_shield(name, spec, **params) if isinstance(name, str) else name
    if isinstance(core, EstimatedShield):
        core = core.core
    pipeline = EstimatedShield(core, config, None if max_jerk is None else float(max_jerk))
    return pipeline if guard is None else StopGuard(pipeline, **guard)
