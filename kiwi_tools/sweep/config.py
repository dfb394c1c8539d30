"""What ``kiwi sweep`` trains: :class:`SweepConfig` (``configs/sweep/*.yaml``) and its trials.

A sweep file has three keys::

    config: ppo                  # the training config every trial starts from (preset or path)
    base:                        # settings shared by every trial
      robot: kiwi_tall
      n_envs: 8
    grid:                        # one trial per combination (the last key varies fastest)
      shield: [reserve, constant-safe, none]
      seed: [0, 1, 2, 3, 4]

A key in ``base`` or ``grid`` is one of ``kiwi train``'s run settings
(:data:`RUN_KEYS`: ``robot``, ``shield``, ``env``, ``seed``, ``timesteps``) or a
field of the training config (``configs/train/ppo.yaml``: ``learning_rate``,
``n_envs``, ...); a field inside one of its mappings is reached with a dot
(``policy_kwargs.net_arch``, ``reward.progress``). Every trial's training config
is built and checked before anything runs.
"""

from __future__ import annotations

import itertools
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from agents.choices import ENV_IDS
from agents.train.config import TrainConfig, load_train_config
from kiwi_model.config import ConfigError, build, load_yaml, resolve_config
from kiwi_model.spec import load_robot
from shields import SHIELD_NAMES

__all__ = ["RUN_KEYS", "SweepConfig", "Trial", "expand", "load_sweep"]

#: ``kiwi train``'s run settings (its flags); every other key is a training-config field.
RUN_KEYS: tuple[str, ...] = ("robot", "shield", "env", "seed", "timesteps")
#: what a run setting is when neither ``base`` nor ``grid`` gives it (``kiwi train``'s defaults).
RUN_DEFAULTS: dict[str, Any] = {"robot": "kiwi_tall", "env": "KiwiDrive-v0", "seed": 0, "timesteps": None}
#: training-config fields that are mappings: ``FIELD.KEY`` sets one key inside them.
NESTED: tuple[str, ...] = ("policy_kwargs", "reward", "env_options", "shield_params")
TOP_KEYS: tuple[str, ...] = ("config", "base", "grid")


@dataclass(frozen=True)
class SweepConfig:
    """A grid of ``kiwi train`` runs (``configs/sweep/*.yaml``).

    Attributes:
        config: the training config every trial starts from (preset name or YAML path).
        base: settings shared by every trial, as ``(key, value)`` pairs.
        grid: ``(key, values)`` pairs, in the file's order; one trial per combination.
        source: the file it was read from (for error messages).
    """

    config: str = "ppo"
    base: tuple[tuple[str, Any], ...] = ()
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    source: str = "sweep"


@dataclass(frozen=True)
class Trial:
    """One training run of a sweep: what ``kiwi train`` is given, as plain data (shipped to a worker).

    Attributes:
        name: the folder name under ``OUT/trials`` (stable: made of the grid values).
        point: the grid's values for this trial, as ``(key, value)`` pairs in the grid's order.
        shield: shield name.
        robot: robot preset or YAML path.
        env: environment id.
        seed: seed of torch, numpy and the envs.
        timesteps: training length [env steps].
        train: the full training config (:meth:`TrainConfig.to_dict`).
    """

    name: str
    point: tuple[tuple[str, Any], ...]
    shield: str
    robot: str
    env: str
    seed: int
    timesteps: int
    train: dict[str, Any]

    def spec(self) -> dict[str, Any]:
        """Everything that decides the trial's outputs, as JSON data (a finished trial records it)."""
        data = {
            "name": self.name,
            "point": dict(self.point),
            "shield": self.shield,
            "robot": self.robot,
            "env": self.env,
            "seed": self.seed,
            "timesteps": self.timesteps,
            "train": self.train,
        }
        return json.loads(json.dumps(data))

    def train_config(self) -> TrainConfig:
        """The trial's :class:`TrainConfig`."""
        return build(TrainConfig, self.train, f"trial {self.name}")


def _known_key(key: str, where: str, source: str) -> None:
    names = [f.name for f in fields(TrainConfig)]
    head, _, tail = key.partition(".")
    if key in RUN_KEYS or (not tail and head in names) or (tail and head in NESTED):
        return
    valid = ", ".join([*RUN_KEYS, *names])
    raise ConfigError(source, f"{where}.{key}", f"unknown field; valid: {valid} (and {', '.join(NESTED)}.KEY)")


def load_sweep(name_or_path: str | Path) -> SweepConfig:
    """A :class:`SweepConfig` from a preset name (``configs/sweep/NAME.yaml``) or a YAML path, strictly.

    Raises:
        ConfigError: an unknown key, a grid entry that is not a non-empty list of distinct values,
            or a key both in ``base`` and ``grid``; naming the field and the file.
    """
    path = resolve_config("sweep", name_or_path)
    source = str(path)
    data = load_yaml(path)
    for key in data:
        if key not in TOP_KEYS:
            raise ConfigError(source, str(key), f"unknown key; valid keys are: {', '.join(TOP_KEYS)}")
    config, base, grid = data.get("config", "ppo"), data.get("base") or {}, data.get("grid") or {}
    if not isinstance(config, str):
        raise ConfigError(source, "config", f"expected a training preset name or YAML path, got {config!r}")
    for where, block in (("base", base), ("grid", grid)):
        if not isinstance(block, Mapping):
            raise ConfigError(source, where, f"expected a mapping, got {block!r}")
        for key in block:
            _known_key(str(key), where, source)
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(source, f"grid.{key}", f"expected a non-empty list of values, got {values!r}")
        canon = [json.dumps(v, sort_keys=True) for v in values]
        if len(set(canon)) != len(canon):
            raise ConfigError(source, f"grid.{key}", f"a value is listed twice: {values!r}")
        if key in base:
            raise ConfigError(source, f"grid.{key}", "is also in base; give it in one of the two")
    return SweepConfig(
        config=config,
        base=tuple(base.items()),
        grid=tuple((k, tuple(v)) for k, v in grid.items()),
        source=source,
    )


def _slug(value: Any) -> str:
    if isinstance(value, bool):
        text = str(value).lower()
    elif isinstance(value, float):
        text = f"{value:g}"
    elif isinstance(value, str):
        text = value
    else:
        text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", text).strip("_") or "_"


def trial_name(point: Mapping[str, Any]) -> str:
    """The folder name of a grid point: robot, shield, the other keys as ``KEY=VALUE``, then ``sSEED``."""
    parts = []
    if "robot" in point:
        parts.append(_slug(Path(str(point["robot"])).stem))
    if "shield" in point:
        parts.append(_slug(point["shield"]))
    parts += [f"{_slug(k)}={_slug(v)}" for k, v in point.items() if k not in ("robot", "shield", "seed")]
    if "seed" in point:
        parts.append(f"s{_slug(point['seed'])}")
    return "-".join(parts) or "trial"


def _set(data: dict[str, Any], key: str, value: Any) -> None:
    head, _, tail = key.partition(".")
    if not tail:
        data[head] = value
        return
    inner = data.get(head)
    data[head] = {**(inner if isinstance(inner, Mapping) else {}), tail: value}


def _check_run(run: Mapping[str, Any], source: str, in_grid: set[str]) -> None:
    def where(key: str) -> str:
        return f"{'grid' if key in in_grid else 'base'}.{key}"

    shield, env, seed, steps = run.get("shield"), run["env"], run["seed"], run["timesteps"]
    if shield is None:
        raise ConfigError(source, "shield", "no shield given; put it in base or grid")
    if shield not in SHIELD_NAMES:
        raise ConfigError(
            source, where("shield"), f"unknown shield {shield!r}; choose one of: {', '.join(SHIELD_NAMES)}"
        )
    if env not in ENV_IDS:
        raise ConfigError(source, where("env"), f"unknown env {env!r}; choose one of: {', '.join(ENV_IDS)}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(source, where("seed"), f"must be an integer >= 0, got {seed!r}")
    if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0):
        raise ConfigError(source, where("timesteps"), f"must be an integer > 0, got {steps!r}")
    if not isinstance(run["robot"], str):
        raise ConfigError(source, where("robot"), f"expected a robot preset or YAML path, got {run['robot']!r}")


def expand(sweep: SweepConfig) -> list[Trial]:
    """Every trial of ``sweep`` in a stable order (the grid's keys as written, the last varying fastest).

    A trial's name is made of the grid values that vary (:func:`trial_name`), so it
    stays the same when the sweep is rerun, resumed or run on other machines.

    Raises:
        ConfigError: a run setting or training field out of range (naming the trial), two grid
            points with one folder name, or an unknown robot.
    """
    start = load_train_config(sweep.config).to_dict()
    keys = [k for k, _ in sweep.grid]
    varying = {k for k, v in sweep.grid if len(v) > 1}  # a key of one value is in no trial's name
    trials: list[Trial] = []
    robots: set[str] = set()
    for values in itertools.product(*(v for _, v in sweep.grid)):
        point = dict(zip(keys, values, strict=True))
        settings = {**dict(sweep.base), **point}
        name = trial_name({k: v for k, v in point.items() if k in varying})
        run = {**RUN_DEFAULTS, **{k: v for k, v in settings.items() if k in RUN_KEYS}}
        _check_run(run, sweep.source, set(point))
        data = json.loads(json.dumps(start))
        for key, value in settings.items():
            if key not in RUN_KEYS:
                _set(data, key, value)
        cfg = build(TrainConfig, data, f"{sweep.source} (trial {name})")
        robots.add(run["robot"])
        steps = run["timesteps"] if run["timesteps"] is not None else cfg.n_timesteps
        trials.append(
            Trial(
                name, tuple(point.items()), run["shield"], run["robot"], run["env"], run["seed"], steps, cfg.to_dict()
            )
        )
    names = [t.name for t in trials]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ConfigError(
            sweep.source, "grid", f"two grid points share the folder name {dup!r}; make the values distinct"
        )
    for robot in sorted(robots):
        load_robot(robot)  # an unknown preset: the message lists them
    return trials
