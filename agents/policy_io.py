"""Loading a trained policy without unpickling (kiwi evaluate, kiwi benchmark), and converting one (kiwi export-policy).

:func:`load_policy` takes a policy folder, its ``policy.safetensors`` or the
``model.zip`` beside them. When the folder's ``config.yaml`` records the
weights' SHA-256, the network is rebuilt from that config (its
:class:`~agents.train.TrainConfig` gives the network's arguments; the robot,
shield and env it was trained with give the observation and action spaces),
the weights are checked against the hash and loaded, and the zip is never
opened. Any other path is an SB3 zip of unknown origin: refused when its
``data`` holds a pickle (:func:`agents.policy_files.check_pickles`), loaded
with ``PPO.load`` only when the user trusts it. :func:`export_policy` turns a
zip one trusts into the safe files, after checking that the rebuilt network
acts exactly as the zip's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from agents.choices import check_choices, require_cli
from agents.policy_files import (
    WEIGHTS_FILE,
    check_pickles,
    error_line,
    read_weights,
    save_weights,
    write_policy_config,
)
from agents.train.config import PolicyKwargs, TrainConfig, load_train_config
from agents.train.episodes import make_env
from agents.train.features import goal_features_class, sb3_policy_kwargs
from kiwi_env.env_config import observation_options
from kiwi_model.config import ConfigError, parse_yaml

__all__ = ["DEFAULT_RUN", "build_policy", "export_policy", "load_policy", "policy_path", "trained_with"]

#: what a policy with no ``run`` block in its config is taken to have been trained with.
DEFAULT_RUN: dict[str, str] = {"robot": "kiwi_tall", "shield": "reserve", "env": "KiwiDrive-v0"}
#: observations :func:`export_policy` feeds both networks to prove they act the same.
PROBES = 256


def _folder(path: Path) -> Path:
    return path if path.is_dir() else path.parent


def trained_with(model: str | Path) -> dict[str, Any]:
    """The ``run`` block (robot, shield, env, seed, weights), ``shield_params`` and ``observation`` of a config.yaml.

    ``observation`` holds the training env options that shape the observation
    (:data:`kiwi_env.env_config.OBSERVATION_OPTIONS`); {} without a config.yaml.

    ``model`` is the policy's folder or a file in it.
    """
    cfg = _folder(Path(model)) / "config.yaml"
    if not cfg.is_file():
        return {}
    data = parse_yaml(cfg.read_text(), str(cfg)) or {}
    if not isinstance(data, dict):
        return {}
    run = data.get("run")
    meta = dict(run) if isinstance(run, dict) else {}
    meta["shield_params"] = data.get("shield_params") or {}
    env_options = data.get("env_options")
    meta["observation"] = observation_options(env_options) if isinstance(env_options, dict) else {}
    return meta


def policy_path(model: str | Path, source: str, field: str) -> Path:
    """``model`` if it exists, else ``model.zip`` (SB3's habit), else a one-line error naming ``field``."""
    path = Path(model)
    if path.exists():
        return path
    zipped = path.with_name(path.name + ".zip")
    if zipped.is_file():
        return zipped
    raise ConfigError(
        source, field, f"{path} not found; give a policy folder, or its policy.safetensors or model.zip (kiwi train)"
    )


def load_policy(
    model: str | Path,
    source: str = "kiwi evaluate",
    field: str = "MODEL",
    trust_pickle: bool = False,
    flag: str | None = "--trust-pickle",
) -> Any:
    """The SB3 policy (``.predict(obs, deterministic=True)``) of a saved model, without unpickling unless trusted.

    Args:
        model: a policy folder, its ``policy.safetensors``, the ``model.zip`` its
            config names (the safe weights load instead), or any other SB3 zip.
        source: the command, as the error's prefix.
        field: the flag or positional that gave ``model``.
        trust_pickle: load an SB3 zip that holds pickles with ``PPO.load`` (a warning);
            otherwise such a zip is refused.
        flag: the command's flag for ``trust_pickle``, named in the refusal (None: it has none).

    Raises:
        ConfigError: one line naming ``field``: no such file, a pickle refused, weights
            whose SHA-256 differs from the config's, weights that do not fit the network.
    """
    path = policy_path(model, source, field)
    meta = trained_with(path)
    if path.is_dir() or path.suffix == ".safetensors" or path.name == meta.get("sb3_zip"):
        return _load_weights(path, meta, source, field)
    check_pickles(path, source, field, trust_pickle, flag)
    return _sb3_load(path, source, field).policy


def _load_weights(path: Path, meta: Mapping[str, Any], source: str, field: str) -> Any:
    folder = _folder(path)
    config = folder / "config.yaml"
    require_cli(config.is_file(), field, f"{folder}: no config.yaml (it rebuilds the network and hashes it)", source)
    name, sha = meta.get("weights", WEIGHTS_FILE), meta.get("weights_sha256")
    require_cli(
        isinstance(sha, str) and isinstance(name, str) and Path(name).name == name,
        field,
        f"{config}: run.weights and run.weights_sha256 missing or not a file name and a hash; "
        "export the policy again with kiwi export-policy",
        source,
    )
    assert isinstance(name, str) and isinstance(sha, str)  # narrowed by the check above
    require_cli(path.suffix != ".safetensors" or path.name == name, field, f"{config} names the weights {name}", source)
    cfg = load_train_config(config)
    weights = folder / name
    tensors = read_weights(weights, sha, source, field)
    policy = build_policy(cfg, meta, source)
    try:
        policy.load_state_dict(tensors, strict=True)
    except RuntimeError as exc:
        raise ConfigError(
            source, field, f"{weights}: the weights do not fit the network {config} describes ({error_line(exc)})"
        ) from None
    return policy


class _NoOptimizer:
    """The optimizer slot of an evaluation policy: it holds no state and refuses to step."""

    def __init__(self, params: Any, lr: float = 0.0, **kwargs: Any) -> None:
        self.param_groups: list[dict[str, Any]] = []

    def zero_grad(self, set_to_none: bool = True) -> None:
        """Nothing to clear."""

    def step(self, closure: Any = None) -> None:
        """Refused: a policy rebuilt for evaluation is not trained (``kiwi train --resume`` restores its own)."""
        raise RuntimeError("this policy was rebuilt for evaluation and has no optimizer")


def build_policy(cfg: TrainConfig, run: Mapping[str, Any], source: str = "kiwi evaluate") -> Any:
    """A fresh SB3 policy of ``cfg``'s network for the spaces of the env ``run`` names (in eval mode, no optimizer).

    The spaces come from the training env itself (robot, shield, env id and the
    config's ``env_options``), so the observation size follows the robot's wheel count.
    """
    from stable_baselines3 import PPO

    robot, shield, env_id = (str(run.get(key, DEFAULT_RUN[key])) for key in ("robot", "shield", "env"))
    check_choices(shield, env_id, robot, source)
    policy_class = PPO.policy_aliases.get(cfg.policy)
    require_cli(
        policy_class is not None,
        "policy",
        f"unknown SB3 policy {cfg.policy!r}; choose one of: {', '.join(PPO.policy_aliases)}",
        source,
    )
    assert policy_class is not None
    env = make_env(robot, shield, env_id, cfg.reward, cfg.shield_params, **cfg.env_options)
    try:
        spaces = env.observation_space, env.action_space
    finally:
        env.close()
    # The learning-rate schedule only builds the optimizer, which evaluation never steps; a torch
    # optimizer's first construction imports torch's compiler (~2.7 s a process here), so none is built.
    kwargs = {**sb3_policy_kwargs(cfg.policy_kwargs), "optimizer_class": _NoOptimizer, "optimizer_kwargs": {}}
    policy = policy_class(*spaces, lambda _: 0.0, **kwargs)
    policy.set_training_mode(False)
    return policy


def _sb3_load(path: Path, source: str, field: str) -> Any:
    from stable_baselines3 import PPO

    try:
        return PPO.load(path, device="cpu")
    except Exception as exc:  # zipfile, json, torch and SB3 raise many kinds on a file that is not their model
        raise ConfigError(
            source, field, f"{path}: not a model SB3 can load ({type(exc).__name__}: {error_line(exc)})"
        ) from None


def _network_of(kwargs: Mapping[str, Any], path: Path, source: str) -> PolicyKwargs:
    """The :class:`PolicyKwargs` of an SB3 model's ``policy_kwargs`` (SB3's defaults where absent)."""
    import torch
    from stable_baselines3.common.torch_layers import FlattenExtractor

    known = {"net_arch", "activation_fn", "log_std_init", "ortho_init", "features_extractor_class"}
    arch = kwargs.get("net_arch", {"pi": [64, 64], "vf": [64, 64]})
    pi, vf = (arch.get("pi"), arch.get("vf")) if isinstance(arch, dict) else (arch, arch)
    activations: dict[Any, Literal["tanh", "relu"]] = {torch.nn.Tanh: "tanh", torch.nn.ReLU: "relu"}
    features = kwargs.get("features_extractor_class", FlattenExtractor)
    fits = (
        set(kwargs) <= known
        and isinstance(pi, list)
        and pi == vf
        and kwargs.get("activation_fn", torch.nn.Tanh) in activations
        and features in (FlattenExtractor, goal_features_class())
    )
    require_cli(fits, "MODEL", f"{path}: its policy_kwargs {dict(kwargs)} are not a network kiwi train builds", source)
    assert isinstance(pi, list)  # narrowed by the check above
    return PolicyKwargs(
        net_arch=tuple(int(n) for n in pi),
        activation_fn=activations[kwargs.get("activation_fn", torch.nn.Tanh)],
        log_std_init=float(kwargs.get("log_std_init", 0.0)),
        ortho_init=bool(kwargs.get("ortho_init", True)),
        goal_features=features is goal_features_class(),
    )


def _same_actions(theirs: Any, ours: Any) -> bool:
    """Both policies give bit-identical deterministic actions on :data:`PROBES` observations of the space."""
    space = ours.observation_space
    space.seed(0)
    obs = np.stack([space.sample() for _ in range(PROBES)])
    a, _ = theirs.predict(obs, deterministic=True)
    b, _ = ours.predict(obs, deterministic=True)
    return bool(np.array_equal(a, b))


def export_policy(
    model: str | Path,
    trust_pickle: bool = False,
    out: str | Path | None = None,
    robot: str | None = None,
    shield: str | None = None,
    env_id: str | None = None,
    source: str = "kiwi export-policy",
) -> Path:
    """Convert an SB3 zip into ``policy.safetensors`` and a ``config.yaml`` recording its SHA-256; returns the folder.

    The zip is unpickled (``trust_pickle`` must say the user trusts it). Its network
    is rebuilt the way :func:`load_policy` rebuilds it, from the ``config.yaml``
    beside the zip (else ``kiwi train``'s defaults with the zip's network and
    ``robot``/``shield``/``env_id``), and must have the zip's spaces and give the
    zip's actions bit for bit; otherwise nothing is written.

    Args:
        model: the SB3 zip.
        trust_pickle: the user trusts the zip's pickles (required when it holds any).
        out: the folder to write to (default: the zip's; the config then names the zip as ``sb3_zip``).
        robot, shield, env_id: what the policy was trained with, when no config.yaml
            says so (default kiwi_tall, reserve, KiwiDrive-v0).
        source: the command, as the error's prefix.
    """
    path = policy_path(model, source, "MODEL")
    require_cli(path.is_file() and path.suffix == ".zip", "MODEL", f"{path}: give an SB3 zip (model.zip)", source)
    mine = "pass --trust-pickle if you trust whoever made it (a model.zip of your own kiwi train, an rl-zoo3 run)"
    check_pickles(path, source, "MODEL", trust_pickle, flag=None, instead=mine)
    sb3 = _sb3_load(path, source, "MODEL")
    meta = trained_with(path)
    given = {"robot": robot, "shield": shield, "env": env_id}
    for key, value in given.items():
        if value is not None and key in meta and meta[key] != value:
            problem = f"the config.yaml beside {path} says it was trained with {meta[key]!r}"
            raise ConfigError(source, f"--{key}", problem)
    run: dict[str, Any] = {key: given[key] or meta.get(key, DEFAULT_RUN[key]) for key in ("shield", "robot", "env")}
    run["seed"] = meta.get("seed", sb3.seed if sb3.seed is not None else 0)
    network = _network_of(sb3.policy_kwargs, path, source)
    config = path.parent / "config.yaml"
    if config.is_file():
        cfg = load_train_config(config)
        require_cli(
            cfg.policy_kwargs == network,
            "MODEL",
            f"{config} describes the network {cfg.policy_kwargs}, but the zip holds {network}",
            source,
        )
    else:
        cfg = dataclasses.replace(TrainConfig(), policy_kwargs=network, n_timesteps=max(1, int(sb3.num_timesteps)))
    policy = build_policy(cfg, run, source)
    _check_equal(sb3, policy, path, run, source)
    folder = Path(out) if out is not None else path.parent
    folder.mkdir(parents=True, exist_ok=True)
    if folder.resolve() == path.parent.resolve():
        run["sb3_zip"] = path.name
    run["weights"] = WEIGHTS_FILE
    run["weights_sha256"] = save_weights(policy.state_dict(), folder / WEIGHTS_FILE)
    write_policy_config(folder / "config.yaml", cfg.to_dict(), run)  # after the weights it hashes
    return folder


def _check_equal(sb3: Any, policy: Any, path: Path, run: Mapping[str, Any], source: str) -> None:
    """Refuse (one line) unless ``policy`` can hold ``sb3``'s weights and then acts exactly as it does."""
    where = f"{run['robot']} on {run['env']}"
    for name in ("observation_space", "action_space"):
        theirs, ours = getattr(sb3, name), getattr(policy, name)
        require_cli(
            theirs == ours,
            "--robot",
            f"the zip's {name} is {theirs}, {where} gives {ours}: give the --robot and --env it was trained with",
            source,
        )
    try:
        policy.load_state_dict(sb3.policy.state_dict(), strict=True)
    except RuntimeError as exc:
        raise ConfigError(source, "MODEL", f"{path}: its weights do not fit ({error_line(exc)})") from None
    require_cli(
        _same_actions(sb3.policy, policy),
        "MODEL",
        f"{path}: the rebuilt network acts differently from the zip's (another features extractor?); nothing written",
        source,
    )
