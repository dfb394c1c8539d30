"""What the envs check and map at their edges: gym.make's keywords, reset's seed and options, the action,
a reserve in the observation, and the episode's drawn start and goal."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from kiwi_env.env_config import EnvConfig
from kiwi_model.config import ConfigError

__all__ = [
    "Scenario",
    "check_option_names",
    "check_reset",
    "check_room",
    "check_shield_params",
    "checked_action",
    "clip01",
    "clip_float32",
    "draw_scenario",
    "largest_goal_distance",
    "uniform",
]


class Scenario(NamedTuple):
    """An episode's start and goal, world frame."""

    start: tuple[float, float, float]  # (x, y, θ) of the body origin [m, m, rad]
    goal: tuple[float, float]  # [m]


def check_option_names(options: Mapping[str, Any]) -> None:
    """A typo among gym.make's keywords: list the env's own arguments too, not only the options."""
    unknown = sorted(set(options) - set(EnvConfig.option_names()))
    if unknown:
        keys = sorted({"config", "render_mode", "robot", "shield", "shield_params", *EnvConfig.option_names()})
        raise ConfigError("gym.make", unknown[0], f"unknown key; valid keys are: {', '.join(keys)}")


def check_shield_params(params: Any) -> Mapping[str, Any]:
    """``shield_params`` must be a mapping of parameter names (``make_pipeline`` unpacks it)."""
    if params is None:
        return {}
    if not isinstance(params, Mapping) or not all(isinstance(k, str) for k in params):
        raise ConfigError(
            "gym.make", "shield_params", f"expected a mapping of parameter names to values, got {params!r}"
        )
    return params


def check_reset(seed: Any, options: Any, valid: tuple[str, ...]) -> dict[str, Any]:
    """reset()'s seed (None or an integer >= 0) and options (a mapping of ``valid`` keys), as a dict.

    Raises:
        ValueError: naming the argument, and for an unknown option the valid ones.
    """
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0):
        raise ValueError(f"reset seed must be None or an integer >= 0, got {seed!r}")
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"reset options must be a mapping ({', '.join(valid)}), got {options!r}")
    unknown = sorted((str(k) for k in options if k not in valid), key=str)
    if unknown:
        raise ValueError(f"unknown reset option {unknown[0]!r}; valid options are: {', '.join(valid)}")
    return dict(options)


def checked_point(options: Mapping[str, Any], key: str, size: int, reach: tuple[float, float]) -> tuple[float, ...]:
    """A ``start`` (x, y, θ) or ``goal`` (x, y) reset option: finite numbers inside the walls by ``reach``."""
    given = options[key]
    try:
        if isinstance(given, str | bytes | Mapping):
            raise TypeError
        value = np.asarray(given)
        if value.dtype.kind not in "iuf":  # no bools, no text (np.asarray("12") is a string), no objects
            raise TypeError
        value = value.astype(float)
    except (TypeError, ValueError):
        raise ValueError(f"reset option {key!r} must be {size} finite numbers, got {given!r}") from None
    if value.shape != (size,) or not np.isfinite(value).all():
        raise ValueError(f"reset option {key!r} must be {size} finite numbers, got {given!r}")
    # A start beyond a wall would leave the robot outside the arena; a goal there is unreachable.
    if abs(value[0]) > reach[0] or abs(value[1]) > reach[1]:
        raise ValueError(
            f"reset option {key!r} must lie inside the arena: |x| <= {reach[0]:g} m and "
            f"|y| <= {reach[1]:g} m (walls minus the chassis radius), got {given!r}"
        )
    return tuple(value.tolist())


def check_room(cfg: EnvConfig, margin: float, clearance: float) -> None:
    """The arena must leave room for a start ``margin`` (chassis radius + ``clearance``) clear of the walls,
    and for a goal ``goal_distance`` away: both depend on the robot.

    Raises:
        ConfigError: naming ``arena_size`` or ``goal_distance`` and what would fit.
    """
    arena = cfg.sim.arena_size
    if min(arena) <= 2 * margin:
        raise ConfigError(
            "gym.make",
            "arena_size",
            f"each side must be > 2 × (chassis radius + {clearance:g} m) = {2 * margin:g} m for this robot "
            f"(room for a start clear of the walls), got {arena}",
        )
    top = largest_goal_distance(arena, margin)
    if cfg.goal_distance[0] > top:
        raise ConfigError(
            "gym.make",
            "goal_distance",
            f"the minimum {cfg.goal_distance[0]:g} m is beyond the largest start-to-goal distance in arena_size "
            f"{arena} m for this robot, {math.floor(top * 1000) / 1000:g} m (the diagonal less 2 × (chassis radius"
            f" + {clearance:g} m)), got {cfg.goal_distance}",
        )


def largest_goal_distance(arena_size: tuple[float, float], margin: float) -> float:
    """The longest start-to-goal distance a drawn episode can have [m]: the diagonal of the walls less ``margin``."""
    return math.hypot(arena_size[0] - 2 * margin, arena_size[1] - 2 * margin)


def uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    """``float(rng.uniform(lo, hi))`` for finite ``lo <= hi``, the same number, at a quarter of the cost.

    ``Generator.uniform`` is ``lo + (hi - lo) * u`` with ``u`` the generator's next
    double, which is what ``Generator.random`` returns; its argument handling costs
    three times the draw, and a reset makes a dozen draws.
    """
    return lo + (hi - lo) * rng.random()


def draw_scenario(
    rng: np.random.Generator,
    given: tuple[tuple[float, ...] | None, tuple[float, ...] | None],
    goal_distance: tuple[float, float],
    arena_size: tuple[float, float],
    margin: float,
) -> Scenario:
    """A start and a goal ``goal_distance`` away, both ``margin`` inside the walls; ``given`` = (start, goal) or None.

    A given start or goal is kept (the other is drawn; given both, nothing is).
    The distance is drawn from ``goal_distance`` up to :func:`largest_goal_distance`
    (the env refuses a minimum beyond it), the direction uniformly, redrawn until
    the goal is inside the walls; a start that leaves no goal that far within 1000
    draws gets one towards the farthest corner, never a shorter one. Every draw
    is ``rng.uniform(lo, hi)``'s number, through :func:`uniform`.

    Raises:
        ValueError: a given ``start`` from which no goal ``goal_distance[0]`` away lies inside the walls.
    """
    start, goal = given
    w, h = arena_size
    bx, by = w / 2 - margin, h / 2 - margin
    if start is not None:
        sx, sy, sth = start
    else:
        sx, sy = uniform(rng, -bx, bx), uniform(rng, -by, by)
        sth = uniform(rng, -math.pi, math.pi)
    if goal is not None:
        return Scenario((sx, sy, sth), (goal[0], goal[1]))
    lo, hi = goal_distance[0], min(goal_distance[1], largest_goal_distance(arena_size, margin))
    for _ in range(1000):
        d, a = uniform(rng, lo, hi), uniform(rng, -math.pi, math.pi)
        gx, gy = sx + d * math.cos(a), sy + d * math.sin(a)
        if abs(gx) <= bx and abs(gy) <= by:
            return Scenario((sx, sy, sth), (gx, gy))
    cx, cy = math.copysign(bx, -sx), math.copysign(by, -sy)  # the corner farthest from the start
    far = math.hypot(cx - sx, cy - sy)
    if far >= lo:
        d, a = min(hi, far), math.atan2(cy - sy, cx - sx)
        return Scenario((sx, sy, sth), (sx + d * math.cos(a), sy + d * math.sin(a)))
    if start is not None:
        raise ValueError(
            f"reset option 'start' {start!r} leaves no goal goal_distance {lo:g} m away inside the arena "
            f"(the farthest point is {far:.3g} m away); move the start or give a goal"
        )
    # A drawn start too near the centre for a goal distance near the diagonal: the move lies on a diagonal.
    d = uniform(rng, lo, hi)
    ux, uy = math.copysign(2 * bx, cx), math.copysign(2 * by, cy)
    ux, uy = ux / math.hypot(ux, uy), uy / math.hypot(ux, uy)
    return Scenario((-d / 2 * ux, -d / 2 * uy, sth), (d / 2 * ux, d / 2 * uy))


def checked_action(action: np.ndarray) -> list[float]:
    """The action as three finite floats clipped to [-1, 1] (what np.clip gives); ValueError otherwise.

    Real numbers only: bool arrays (a twist is not a flag), object arrays (their
    entries could be text that converts, or None) and masked arrays with masked
    entries (the mask would be dropped silently) are refused.
    """
    if type(action) is np.ndarray and action.dtype.kind == "f" and action.shape == (3,):
        values = action.tolist()  # a float array's entries, exactly, as Python floats
    else:
        if np.ma.is_masked(action):
            hidden = np.flatnonzero(np.ma.getmaskarray(action)).tolist()
            raise ValueError(f"action must not be masked: entries {hidden} have no value (fill them)")
        try:
            a = np.asarray(action)
            if a.dtype.kind not in "iuf":  # bools, objects, text and complex (the imaginary part) never convert
                raise TypeError
            a = a.astype(float)
        except (TypeError, ValueError):
            raise ValueError(f"action must be real numbers of shape (3,), got {action!r}") from None
        if a.shape != (3,):
            raise ValueError(f"action must have shape (3,), got {a.shape}")
        values = a.tolist()
    if not all(map(math.isfinite, values)):
        raise ValueError(f"action must be finite, got {values} (NaN or inf)")
    return [1.0 if v > 1.0 else (-1.0 if v < -1.0 else v) for v in values]


def clip_float32(values: list[float], low: list[float], high: list[float]) -> np.ndarray:
    """``np.array(values).clip(low, high).astype(np.float32)``, the same bits, without three array passes.

    numpy's clip takes the bound unless the value is strictly inside it and keeps
    a NaN (``max(x, lo)`` is ``x if isnan(x) or x > lo else lo``), so a value equal
    to a bound, a signed zero too, becomes the bound; the float32 rounding is the
    same cast.
    """
    out = []
    for v, lo, hi in zip(values, low, high, strict=True):
        u = lo if lo >= v else v
        out.append(hi if hi <= u else u)
    return np.array(out, dtype=np.float32)


def clip01(x: float, top: float = 10.0) -> float:
    """A reserve (0..inf) mapped to [0, 1] for the observation."""
    if not math.isfinite(x):
        return 1.0 if x > 0 else 0.0
    return min(max(x, 0.0), top) / top
