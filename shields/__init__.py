"""Shields: every command passes through one before it reaches the wheels.

``make_shield(name, spec, **params)`` builds one by name; the names are
:data:`SHIELD_NAMES`, and ``nav2:PATH``: the constant box of a Nav2 params
file's ``velocity_smoother`` limits (:mod:`shields.nav2`). A name with
``+stop`` (``reserve+stop``, ``nav2:PATH+stop``) puts the stop guard
(:class:`StopGuard`) in front: it slows the command so the robot can stop
before what its range sensor sees; ``+stop-const`` is the same guard with one
deceleration for every direction (Nav2's model). :func:`shield_name_problem`
checks a name (and reads a ``nav2:`` file) without building the shield.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from kiwi_model.config import ConfigError, FieldError, build
from kiwi_model.spec import RobotSpec, load_robot
from shields.base import BINDING_NAMES, Shield, ShieldReport, ShieldResult
from shields.constant import ConstantLimitShield, LimitBox, NoShield, datasheet_box, safe_box
from shields.estimator import FEEDBACK_MODES, EstimatorConfig, StateEstimator
from shields.nav2 import NAV2_PREFIX, Nav2Limits, nav2_block, nav2_label, read_nav2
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
    "NAV2_PREFIX",
    "SHIELD_NAMES",
    "ConstantLimitShield",
    "EstimatedShield",
    "EstimatorConfig",
    "LimitBox",
    "Margins",
    "Nav2Limits",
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
    "is_shield_name",
    "make_pipeline",
    "make_shield",
    "nav2_block",
    "read_nav2",
    "safe_box",
    "shield_label",
    "shield_margins",
    "shield_name_problem",
    "stopping_distance",
    "velocity_reserve",
]


_MARGIN_FIELDS = tuple(f.name for f in dataclasses.fields(Margins))


def _margins(spec: RobotSpec, params: dict[str, Any], source: str) -> Margins | None:
    """The margins ``params`` give (popped from it): ``margins`` (a Margins or a mapping) or its fields.

    Fields not given keep :func:`shield_margins` of the spec; None when nothing is given (the shield's
    default). A mapping is checked as the dataclass is (a one-line error naming the field).
    """
    margins = params.pop("margins", None)
    fields = {k: params.pop(k) for k in _MARGIN_FIELDS if k in params}
    if margins is None and not fields:
        return None
    if margins is None or isinstance(margins, dict):
        base = dataclasses.asdict(shield_margins(spec))
        return build(Margins, {**base, **(margins or {}), **fields}, source)
    if not isinstance(margins, Margins):  # it would fail only at the first step, as an AttributeError
        raise ConfigError(
            source, "margins", f"expected a mapping of {', '.join(_MARGIN_FIELDS)} or a Margins, got {margins!r}"
        )
    if fields:
        given = next(iter(fields))
        raise ConfigError(source, given, f"give margins either as Margins or as {'/'.join(_MARGIN_FIELDS)}")
    return margins


def _reserve(spec: RobotSpec, **params: Any) -> Shield:
    margins = _margins(spec, params, "make_shield('reserve')")
    # Ablation switches of the shield step (all on by default); anything else is unknown.
    steps: dict[str, Any] = {k: params.pop(k) for k in ("end_hold", "recovery", "saturation") if k in params}
    if params:
        valid = ", ".join(("margins", *_MARGIN_FIELDS, "end_hold", "recovery", "saturation"))
        raise ConfigError("make_shield('reserve')", next(iter(params)), f"unknown parameter; valid: {valid}")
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
        if not isinstance(scale_velocities, bool):  # 'no' would be truthy
            raise ConfigError(
                f"make_shield('constant-{preset}')",
                "scale_velocities",
                f"expected true or false, got {scale_velocities!r}",
            )
        box = safe_box(spec) if preset == "safe" else datasheet_box(spec)
        return ConstantLimitShield(spec, box, scale_velocities, name=f"constant-{preset}")

    return factory


def _nav2(path: str, spec: RobotSpec, **params: Any) -> Shield:
    if params:
        raise ConfigError(
            f"make_shield('{NAV2_PREFIX}{path}')", next(iter(params)), "takes no parameters: set them in the file"
        )
    limits = read_nav2(path)
    return ConstantLimitShield(spec, limits.box, limits.scale_velocities, name=nav2_label(path))


def _none(spec: RobotSpec, **params: Any) -> Shield:
    if params:
        raise ConfigError("make_shield('none')", next(iter(params)), "takes no parameters")
    return NoShield(spec)


def _qp(spec: RobotSpec, **params: Any) -> Shield:
    import inspect

    from shields.qp import QPShield  # optional solver dependency, imported on demand

    margins = _margins(spec, params, "make_shield('qp')")  # the reserve shield's forms, its defaults
    valid = [name for name in inspect.signature(QPShield).parameters if name not in ("spec", "margins")]
    unknown = sorted(set(params) - set(valid))
    if unknown:
        valid_all = ", ".join(("margins", *_MARGIN_FIELDS, *valid))
        raise ConfigError("make_shield('qp')", unknown[0], f"unknown parameter; valid: {valid_all}")
    return QPShield(spec, margins, **params)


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

_NAMES_TEXT = f"{', '.join(SHIELD_NAMES)}, {NAV2_PREFIX}PATH (a Nav2 params file)"


def _known_base(name: str) -> bool:
    return name in _FACTORIES or (name.startswith(NAV2_PREFIX) and len(name) > len(NAV2_PREFIX))


def _unknown(name: object) -> ConfigError:
    if isinstance(name, str) and name == NAV2_PREFIX:
        return ConfigError("shield", "", f"{NAV2_PREFIX!r} needs the path of a Nav2 params file: {NAV2_PREFIX}PATH")
    return ConfigError("shield", "", f"unknown shield {name!r}; choose one of: {_NAMES_TEXT}")


def _base_name(name: str) -> str:
    """The name without its stop-guard suffix."""
    for suffix in _GUARD_SUFFIXES:
        if name.endswith(suffix) and _known_base(name[: -len(suffix)]):
            return name[: -len(suffix)]
    return name


def shield_name_problem(name: object) -> str | None:
    """What is wrong with a shield name, or None if :func:`make_shield` takes it.

    A ``nav2:PATH`` name is read (the file must exist and hold valid limits),
    so a config can refuse it before any episode runs.
    """
    if not isinstance(name, str):
        return f"expected a shield name, got {name!r}"
    base = _base_name(name)
    if not _known_base(base):
        return _unknown(name).problem
    if base.startswith(NAV2_PREFIX):
        try:
            read_nav2(base[len(NAV2_PREFIX) :])
        except ConfigError as exc:
            return str(exc)
    return None


def is_shield_name(name: object) -> bool:
    """Whether :func:`make_shield` takes ``name`` (see :func:`shield_name_problem` for why not)."""
    return shield_name_problem(name) is None


def shield_label(name: str) -> str:
    """How results name a shield: the name itself; ``nav2:<file stem>`` for ``nav2:PATH`` (suffix kept)."""
    base = _base_name(name)
    if not base.startswith(NAV2_PREFIX):
        return name
    return nav2_label(base[len(NAV2_PREFIX) :]) + name[len(base) :]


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
        if name.endswith(suffix) and _known_base(name[: -len(suffix)]):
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
        name: one of :data:`SHIELD_NAMES`, or ``nav2:PATH`` (a Nav2 params file's
            ``velocity_smoother`` limits as a :class:`ConstantLimitShield`, see :mod:`shields.nav2`),
            each with an optional ``+stop`` or ``+stop-const``.
        spec: a :class:`RobotSpec`, a preset name or a YAML path.
        **params: shield parameters (``k_mu``, ``k_n``, ``k_tau``, ``roller_damping`` [N s/m] or
            ``margins`` for ``reserve``, each defaulting to :func:`shield_margins` of the spec, and
            its step's switches ``end_hold``, ``recovery``, ``saturation``
            (:class:`ReserveShield`); ``scale_velocities`` for the constant ones).

    Returns:
        The pure shield core: it plans from the twist it is given. Put it behind
        its state estimator with :func:`make_pipeline` to run it on a robot.

    Raises:
        ConfigError: an unknown name (the message lists the valid ones) or parameter.
    """
    params = dict(params)
    base, guard = _split_guard(name, params) if isinstance(name, str) else (name, None)
    if not isinstance(base, str) or not _known_base(base):
        raise _unknown(name)
    for key in _ESTIMATOR_KEYS:
        if key in params:
            raise ConfigError(
                f"make_shield({name!r})",
                key,
                "a state-estimator option: give it to make_pipeline or the env's shield_params",
            )
    if base.startswith(NAV2_PREFIX):
        core = _nav2(base[len(NAV2_PREFIX) :], load_robot(spec), **params)
    else:
        core = _FACTORIES[base](load_robot(spec), **params)
    return core if guard is None else StopGuard(core, **guard)


def make_pipeline(name: str | Shield, spec: RobotSpec | str, **params: Any) -> EstimatedShield | StopGuard:
    """A shield behind its state estimator: what runs on a robot every control period (and in the env).

    Args:
        name: a :func:`make_shield` name, or a shield object to put behind the estimator.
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
        if not _known_base(name):
            raise _unknown(label)
    core = make_shield(name, spec, **params) if isinstance(name, str) else name
    if isinstance(core, EstimatedShield):
        core = core.core
    pipeline = EstimatedShield(core, config, None if max_jerk is None else float(max_jerk))
    return pipeline if guard is None else StopGuard(pipeline, **guard)
