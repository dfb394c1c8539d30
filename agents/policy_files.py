"""A policy's files, and how they are read without running code from them.

SB3's ``PPO.load`` rebuilds a model from the zip's ``data`` entry, where every
object JSON cannot hold (the policy class, the spaces, the schedules) is a
cloudpickle under a ``":serialized:"`` key: unpickling it runs whatever code
the file's author put there. So the files the project writes and reads carry
no pickle:

* a policy is ``policy.safetensors`` (named tensors and nothing else,
  :func:`save_weights`) plus the ``config.yaml`` beside it, which rebuilds the
  network and records the weights' SHA-256, checked on every load
  (:func:`read_weights`; the loader is :func:`agents.policy_io.load_policy`);
* a training checkpoint keeps SB3's zip layout, but its ``data`` holds only
  counters (plain JSON) and its policy and optimizer state are state dicts
  that SB3 reads with ``torch.load(weights_only=True)``
  (:func:`save_checkpoint`, :func:`load_checkpoint`);
* any other zip is inspected before SB3 sees it (:func:`pickled_entries`) and
  refused when its ``data`` holds a pickle, unless the user says they trust
  it (:func:`check_pickles`).
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from agents.jsonio import write_bytes, write_text
from kiwi_model.config import ConfigError

__all__ = [
    "SB3_ZIP",
    "WEIGHTS_FILE",
    "check_pickles",
    "error_line",
    "load_checkpoint",
    "pickled_entries",
    "read_weights",
    "save_checkpoint",
    "save_weights",
    "sha256_hex",
    "write_policy_config",
]

#: the weights file of a policy folder (``config.yaml`` names it under ``run.weights``).
WEIGHTS_FILE = "policy.safetensors"
#: the SB3 zip ``kiwi train`` writes beside the weights (for SB3's own tools; the project does not read it).
SB3_ZIP = "model.zip"
#: an SB3 ``data`` entry is a few kB; anything past this is not one (and not worth decompressing).
MAX_DATA_BYTES = 16 * 2**20
#: SB3's marker of a cloudpickled object inside ``data``.
SERIALIZED = ":serialized:"
#: counters a checkpoint carries besides the weights and the optimizer state.
COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data``, as 64 lowercase hex digits."""
    return hashlib.sha256(data).hexdigest()


def save_weights(state_dict: Mapping[str, Any], path: Path) -> str:
    """Write a torch ``state_dict`` as safetensors (atomically); returns the file's SHA-256."""
    from safetensors.torch import save

    data = save({k: v.detach().cpu().contiguous() for k, v in state_dict.items()})
    write_bytes(Path(path), data)
    return sha256_hex(data)


def read_weights(path: Path, sha256: str, source: str, field: str) -> dict[str, Any]:
    """The tensors of a safetensors file whose SHA-256 must be ``sha256``.

    Raises:
        ConfigError: naming ``field``, when the file cannot be read, its hash differs
            (changed or damaged weights) or it is not a safetensors file.
    """
    from safetensors.torch import load

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(source, field, f"cannot read {path}: {exc.strerror or exc}") from None
    got = sha256_hex(data)
    if got != sha256.strip().lower():
        raise ConfigError(
            source,
            field,
            f"{path}: SHA-256 {got} differs from the {sha256} its config.yaml records (the weights were changed "
            "or damaged); restore the file, or export it again with kiwi export-policy",
        )
    try:
        return load(data)
    except Exception as exc:  # safetensors raises its own error type and, on a bad header, others
        raise ConfigError(source, field, f"{path}: not a safetensors file ({error_line(exc)})") from None


def error_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message on one line (whitespace collapsed), at most ``limit`` characters."""
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _read_data(path: Path, source: str, field: str) -> dict[str, Any]:
    """The ``data`` entry of an SB3 zip as plain JSON (nothing deserialized); {} when there is none."""
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            info = zf.getinfo("data") if "data" in names else None
            fits = info is not None and names.count("data") == 1 and info.file_size <= MAX_DATA_BYTES
            raw = zf.read("data") if fits else b""
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as exc:
        raise ConfigError(source, field, f"{path}: not a readable zip file ({error_line(exc)})") from None
    if info is None:
        return {}
    if names.count("data") > 1:  # which one a reader takes depends on the reader
        raise ConfigError(source, field, f"{path}: the zip holds two entries named 'data'; refused")
    if not fits:
        raise ConfigError(source, field, f"{path}: its 'data' entry is over {MAX_DATA_BYTES} bytes; refused")
    try:
        data = json.loads(raw)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        raise ConfigError(source, field, f"{path}: its 'data' entry is not JSON ({error_line(exc)})") from None
    if not isinstance(data, dict):
        raise ConfigError(source, field, f"{path}: its 'data' entry is not a JSON object")
    return data


def _holds_pickle(item: Any) -> bool:
    # SB3 unpickles only first-level entries, but a nested marker is refused too (iteratively: no recursion limit)
    stack = [item]
    while stack:
        x = stack.pop()
        if isinstance(x, dict):
            if SERIALIZED in x:
                return True
            stack.extend(x.values())
        elif isinstance(x, list):
            stack.extend(x)
    return False


def pickled_entries(path: Path, source: str, field: str) -> list[str]:
    """The ``data`` entries of an SB3 zip that hold a cloudpickle (``":serialized:"``), sorted; read, not unpickled.

    Raises:
        ConfigError: naming ``field``, when the file is not a zip or its ``data`` is not JSON.
    """
    return sorted(k for k, v in _read_data(Path(path), source, field).items() if _holds_pickle(v))


def check_pickles(
    path: Path,
    source: str,
    field: str,
    trust: bool,
    flag: str | None = "--trust-pickle",
    instead: str | None = None,
) -> None:
    """Refuse an SB3 zip whose ``data`` holds pickles, unless ``trust`` (then a warning on stderr).

    Args:
        path: the zip.
        source: the command, as the error's prefix (``kiwi evaluate``).
        field: the flag or positional that gave the path (``MODEL``).
        trust: the user passed ``flag``: unpickling is their choice.
        flag: the command's flag that trusts the file, named in the refusal; None when it has none.
        instead: what to do instead, for the refusal (default: convert it with ``kiwi export-policy``).

    Raises:
        ConfigError: one line naming the pickled entries and what to do instead.
    """
    entries = pickled_entries(path, source, field)
    if not entries:
        return
    shown = ", ".join(entries)
    if not trust:
        export = f"`kiwi export-policy {path} --trust-pickle`"
        instead = instead or f"convert a zip you trust once with {export}, then give its folder"
        rerun = f", or pass {flag} if you trust whoever made it" if flag else ""
        raise ConfigError(
            source,
            field,
            f"{path} holds pickled Python objects ({shown}) that SB3 would unpickle, and unpickling runs any code "
            f"they carry; refused: {instead}{rerun}",
        )
    warning = f"{source}: warning: unpickling {shown} from {path}, as trusted: this runs any code the file holds"
    print(warning, file=sys.stderr)


def save_checkpoint(model: Any, path: Path) -> None:
    """A PPO model's weights, optimizer state and counters as an SB3-layout zip with no pickle in it (atomically).

    SB3's own ``model.save`` would cloudpickle the policy class, the spaces and the
    schedules; those are rebuilt from the run's config on resume instead.
    """
    from stable_baselines3.common.save_util import save_to_zip_file

    counters = {name: int(getattr(model, name)) for name in COUNTERS}
    buf = io.BytesIO()
    save_to_zip_file(buf, data=counters, params=model.get_parameters())
    write_bytes(Path(path), buf.getvalue())


def load_checkpoint(model: Any, path: Path, source: str, field: str) -> None:
    """Restore a :func:`save_checkpoint` zip into ``model`` (built from the run's config): weights, optimizer, counters.

    The state dicts are read by SB3's ``load_from_zip_file`` with ``load_data=False``
    (``torch.load(weights_only=True)``; the ``data`` entry is never deserialized).

    Raises:
        ConfigError: when the zip holds a pickle (not one of these checkpoints) or is not a zip.
        KeyError, ValueError, RuntimeError: a damaged checkpoint or one of another network.
    """
    from stable_baselines3.common.save_util import load_from_zip_file

    check_pickles(path, source, field, trust=False, flag=None)
    data = _read_data(Path(path), source, field)
    counters = {name: int(data[name]) for name in COUNTERS}
    _, params, _ = load_from_zip_file(path, load_data=False, device="cpu")
    model.set_parameters(params, exact_match=True, device="cpu")
    for name, value in counters.items():
        setattr(model, name, value)


def write_policy_config(path: Path, data: Mapping[str, Any], run: Mapping[str, Any]) -> None:
    """Write a policy's ``config.yaml`` (atomically): the training config ``data``, then its ``run`` block.

    ``run`` holds the robot, shield, env and seed it was trained with and, for a
    policy with safe weights, ``weights`` (the file name) and ``weights_sha256``.
    ``kiwi train --config`` reads the rest and ignores ``run``.
    """
    import yaml

    header = (
        "# Effective training config of this run; rerun with:\n"
        f"#   kiwi train --shield {run['shield']} --robot {run['robot']} --env {run['env']} --seed {run['seed']}"
        f" --timesteps {data['n_timesteps']} --config {path}\n"
        "# (the `run` block is informational; kiwi train reads the rest.)\n"
    )
    body = yaml.safe_dump(dict(data), sort_keys=False) + yaml.safe_dump({"run": dict(run)}, sort_keys=False)
    write_text(Path(path), header + body)
