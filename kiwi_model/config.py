"""Strict loading of frozen config dataclasses from YAML mappings.

Every config in the project (robot spec, sim settings, env options, training,
benchmark) goes through :func:`build`: unknown keys are refused, missing
required keys are named, every value is type-checked, and the dataclass's own
``__post_init__`` checks ranges by raising :class:`FieldError`. Whatever goes
wrong surfaces as one :class:`ConfigError` that names the file (or other
source), the dotted field and what is allowed.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import yaml

__all__ = [
    "MAX_INT",
    "MAX_YAML_DEPTH",
    "MAX_YAML_VALUES",
    "ConfigError",
    "FieldError",
    "build",
    "config_dir",
    "file_label",
    "load_yaml",
    "parse_yaml",
    "replace",
    "require",
    "resolve_config",
]

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    Attributes:
        source: where the value came from (a file path, or e.g. ``"gym.make"``).
        field: dotted name of the offending field (``"motor.max_speed"``).
        problem: what is wrong and what is allowed.
    """

    def __init__(self, source: str, field: str, problem: str) -> None:
        self.source = source
        self.field = field
        self.problem = problem
        where = f"{source}: " if source else ""
        name = f"{field}: " if field else ""
        super().__init__(f"{where}{name}{problem}")

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickle by the three parts (the default re-calls __init__ with the message only),
        # so an error raised in a benchmark worker process reaches the parent intact.
        return (type(self), (self.source, self.field, self.problem))


class FieldError(ValueError):
    """Raised inside ``__post_init__`` checks; :func:`build` adds the source."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.field, self.problem))


def require(cond: bool, field: str, problem: str) -> None:
    """Raise :class:`FieldError` for ``field`` unless ``cond`` holds."""
    if not cond:
        raise FieldError(field, problem)


#: The most values a YAML document may expand to through its aliases: far above any
#: config, far below nine lines of nested aliases (the "billion laughs", 9**9 values).
MAX_YAML_VALUES = 100_000
#: The deepest nesting of lists and mappings a YAML document may have: configs nest four
#: levels; PyYAML's composer recurses per level and would hit Python's recursion limit.
MAX_YAML_DEPTH = 50
#: The largest integer a config field takes (a signed 64-bit integer, what numpy and torch hold).
MAX_INT = 2**63 - 1


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` made strict: YAML 1.2 scalars, bounded aliases, no key given twice.

    * Scalars resolve by the YAML 1.2 core schema, not PyYAML's YAML 1.1 one: only
      ``true``/``false`` are bools (``yes``, ``no``, ``on``, ``off`` stay text), ``1:30``
      is text (not the sexagesimal 90), ``010`` is ten (not octal), ``1e-3`` is a
      number (YAML 1.1 reads it as text). No timestamps.
    * Aliases (``*name``) are counted as what they expand to: a document past
      :data:`MAX_YAML_VALUES` values, or an alias inside the value it names (a
      recursive structure), is refused while it is composed. Aliases themselves stay
      allowed: ``yaml.safe_dump`` writes one for every object it meets twice.
    * Lists and mappings nest at most :data:`MAX_YAML_DEPTH` levels (deeper, PyYAML
      would recurse past Python's limit and raise RecursionError).
    * A key given twice in one mapping is refused (PyYAML keeps the last one silently).
    """

    yaml_implicit_resolvers: ClassVar[dict[str | None, list[tuple[str, re.Pattern[str]]]]] = {}

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._sizes: dict[int, int] = {}  # id(node) -> how many values it expands to
        self._aliased = False
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        """Compose as PyYAML does, counting every node with what its aliases expand to."""
        self._depth += 1
        try:
            return self._compose_counted(parent, index)
        finally:
            self._depth -= 1

    def _compose_counted(self, parent: Any, index: Any) -> Any:
        if self._depth > MAX_YAML_DEPTH:
            mark = self.peek_event().start_mark
            raise _AliasRefused(f"lists and mappings nest deeper than {MAX_YAML_DEPTH} levels {_at(mark)}")
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            target = self.anchors.get(event.anchor)
            if target is not None and id(target) not in self._sizes:
                raise _AliasRefused(
                    f"alias *{event.anchor} {_at(event.start_mark)} is inside the value it names (a recursive "
                    "structure); write the value out instead"
                )
            self._aliased = True
            return super().compose_node(parent, index)  # PyYAML refuses an undefined alias
        node = super().compose_node(parent, index)
        if isinstance(node, yaml.MappingNode):
            children = [child for pair in node.value for child in pair]
        else:
            children = node.value if isinstance(node, yaml.SequenceNode) else []
        size = 1 + sum(self._sizes[id(child)] for child in children)
        if self._aliased and size > MAX_YAML_VALUES:
            raise _AliasRefused(
                f"aliases expand the value {_at(node.start_mark)} to more than {MAX_YAML_VALUES} values "
                '(nested aliases, the "billion laughs"); write the values out instead'
            )
        self._sizes[id(node)] = size
        return node


class _AliasRefused(yaml.YAMLError):
    """Aliases that expand too far or recurse, or nesting too deep; :func:`parse_yaml` turns it into a ConfigError."""


def _at(mark: Any) -> str:
    return f"at line {mark.line + 1}, column {mark.column + 1}"


# The YAML 1.2 core schema (yaml.org/spec/1.2.2, 10.3.2), plus PyYAML's `<<` merge key.
_CORE_SCHEMA = (
    ("null", r"^(?:~|null|Null|NULL|)$", ["~", "n", "N", ""]),
    ("bool", r"^(?:true|True|TRUE|false|False|FALSE)$", list("tTfF")),
    ("int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$", list("-+0123456789")),
    (
        "float",
        r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$",
        list("-+.0123456789"),
    ),
    ("merge", r"^<<$", ["<"]),
)
for _name, _pattern, _first in _CORE_SCHEMA:
    _StrictLoader.add_implicit_resolver(f"tag:yaml.org,2002:{_name}", re.compile(_pattern), _first)

_FLOAT_TAG = "tag:yaml.org,2002:float"
_INF_OR_NAN = re.compile(r"[-+]?\.(?:inf|nan)", re.IGNORECASE)


def _construct_int(loader: _StrictLoader, node: yaml.ScalarNode) -> int:
    """An integer as YAML 1.2 reads it: decimal (leading zeros too), ``0o`` octal, ``0x`` hex."""
    text = loader.construct_scalar(node)
    sign = -1 if text.startswith("-") else 1
    digits = text[1:] if text.startswith(("-", "+")) else text
    base = {"0o": 8, "0x": 16}.get(digits[:2].lower(), 10)
    try:
        return sign * int(digits[2:] if base != 10 else digits, base)
    except ValueError:  # an explicit `!!int` on text, or more digits than Python converts (4300)
        shown = text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"
        raise yaml.constructor.ConstructorError(None, None, f"not an integer: {shown}", node.start_mark) from None


def _construct_float(loader: _StrictLoader, node: yaml.ScalarNode) -> float:
    """A float as YAML 1.2 writes it (``.inf``, ``-.inf``, ``.nan`` spelled out)."""
    text = loader.construct_scalar(node)
    if _INF_OR_NAN.fullmatch(text):
        return float(text.replace(".", ""))
    try:
        return float(text)
    except ValueError:  # an explicit `!!float` on text
        raise yaml.constructor.ConstructorError(None, None, f"not a number: {text!r}", node.start_mark) from None


def _mapping_without_duplicates(loader: _StrictLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            continue  # `<<: *anchor` keys may be overridden: that is what a merge is for
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in seen
        except TypeError:  # an unhashable key: construct_mapping reports it
            continue
        if duplicate:
            raise yaml.constructor.ConstructorError(None, None, f"key {key!r} is given twice", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=True)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping_without_duplicates)
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _construct_int)
_StrictLoader.add_constructor(_FLOAT_TAG, _construct_float)


def _refuse_overflow(node: yaml.Node, source: str, field: str = "") -> None:
    """Refuse a float literal past the largest float (``1e400``): Python would read it as inf."""
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            name = str(key.value) if isinstance(key, yaml.ScalarNode) else "?"
            _refuse_overflow(value, source, f"{field}.{name}" if field else name)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _refuse_overflow(item, source, f"{field}[{i}]")
    elif node.tag == _FLOAT_TAG and not _INF_OR_NAN.fullmatch(node.value):
        try:
            overflow = math.isinf(float(node.value))
        except ValueError:  # not a number at all: the constructor says so
            return
        if overflow:
            raise ConfigError(
                source, field, f"{node.value} is beyond the largest float (about 1.8e308); give a finite number"
            )


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML text strictly (see :class:`_StrictLoader`); :func:`load_yaml` reads every config so.

    Args:
        text: the YAML document.
        source: where it came from (a file path), named in errors.

    Raises:
        ConfigError: the text does not parse (a control character such as NUL
            included), its aliases expand too far or recurse, it nests too deep,
            a key is given twice or a number overflows a float.
    """
    try:
        loader = _StrictLoader(text)  # PyYAML's reader refuses control characters here
    except yaml.YAMLError as exc:
        raise ConfigError(source, "", f"YAML does not parse: {_yaml_problem(exc)}") from None
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _refuse_overflow(node, source)
        return loader.construct_document(node)
    except _AliasRefused as exc:
        raise ConfigError(source, "", f"YAML {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(source, "", f"YAML does not parse: {_yaml_problem(exc)}") from None
    except RecursionError:  # a structure the depth bound did not see (long chains of merge keys)
        raise ConfigError(source, "", "YAML nests too deep to read; flatten it") from None
    finally:
        loader.dispose()


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold a mapping, strictly (:func:`parse_yaml`).

    Raises:
        ConfigError: the file is missing, does not parse, or is not a mapping.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(str(p), "", "file not found")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(p), "", f"cannot read the file as UTF-8 text: {exc}") from None
    return copy.deepcopy(_parsed_mapping(str(p), text))  # the caller's own: its changes do not reach the kept one


@functools.lru_cache(maxsize=64)
def _parsed_mapping(source: str, text: str) -> dict[str, Any]:
    """:func:`load_yaml`'s parse of a file's text, kept by (path, text).

    Every env loads its robot's YAML anew, and parsing it (~2.5 ms) costs a
    hundred times the copy; the text is read each time, so an edited file
    parses anew.
    """
    data = parse_yaml(text, source)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(source, "", f"expected a mapping at top level, got {type(data).__name__}")
    return data


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """PyYAML's error on one line (its own text spans several, with a caret drawing)."""
    if isinstance(exc, yaml.reader.ReaderError):  # a control character (NUL, ...) or a bad byte
        code = exc.character if isinstance(exc.character, int) else ord(exc.character)
        return f"unacceptable character #x{code:04x} at character {exc.position + 1} ({exc.reason})"
    problem = getattr(exc, "problem", None)
    mark = getattr(exc, "problem_mark", None)
    if problem is None:
        return " ".join(str(exc).split())
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    context = getattr(exc, "context", None)
    return f"{problem}{where}" + (f" ({context})" if context else "")


def _shown(value: Any) -> str:
    """``repr(value)``, cut short when it is long (a 400-digit integer)."""
    text = repr(value) if not isinstance(value, int) or abs(value) < 10**40 else f"{str(value)[:20]}..."
    return text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, source: str, field: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert it (lists to tuples)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, source, field)
            except ConfigError as exc:
                errors.append(exc.problem)
        raise ConfigError(source, field, " or ".join(errors))
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(source, field, f"got {value!r}; choose one of: {', '.join(map(str, allowed))}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(source, field, f"expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], source, f"{field}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(source, field, f"expected a list of {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, source, f"{field}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(source, field, f"expected a mapping, got {value!r}")
        return dict(value)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(source, field, f"expected a mapping, got {value!r}")
        return build(tp, value, source, prefix=f"{field}.")
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, field, f"expected a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(source, field, "expected a finite number, got an integer beyond 1.8e308") from None
        if not math.isfinite(value):
            raise ConfigError(source, field, f"expected a finite number, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, field, f"expected an integer, got {_shown(value)}")
        if abs(value) > MAX_INT:
            raise ConfigError(source, field, f"expected an integer within ±{MAX_INT} (64 bits), got {_shown(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, field, f"expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, field, f"expected a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise ConfigError(source, field, f"unsupported field type {_type_name(tp)}")


def build(cls: type[T], data: Mapping[str, Any], source: str = "", prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``data``, strictly.

    Args:
        cls: a dataclass type whose annotations drive type checking.
        data: the mapping (from YAML or keyword arguments).
        source: file path or origin, used in error messages.
        prefix: dotted prefix of nested fields, used in error messages.

    Raises:
        ConfigError: an unknown or missing key, a wrong type or a value out of range.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(source, prefix.rstrip("."), f"expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            source,
            prefix + str(unknown[0]),
            f"unknown key; valid keys are: {', '.join(sorted(fields))}",
        )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _coerce(data[name], hints[name], source, prefix + name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(source, prefix + name, "required key is missing")
    try:
        return cls(**kwargs)
    except FieldError as exc:
        raise ConfigError(source, prefix + exc.field, exc.problem) from None


def replace(obj: T, source: str = "override", **changes: Any) -> T:
    """Return a copy of a config dataclass with ``changes``, validated like :func:`build`."""
    data = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}  # type: ignore[arg-type]
    data.update(changes)
    return build(type(obj), data, source)


_NOT_IN_FILE_NAMES = re.compile(r"[^A-Za-z0-9._+-]+")


def file_label(text: str, default: str = "unnamed") -> str:
    """``text`` (a robot or shield name: a label, never a path) as one safe part of a file name.

    Runs of characters other than ASCII letters, digits and ``._+-`` become ``_``
    (so ``/``, ``..`` as a path step, NUL and spaces never reach the filesystem),
    leading dots go (no hidden file, no ``..``), and the result is at most 80
    characters; an empty result is ``default``.

    Examples:
        >>> file_label("/etc/cron.d")
        '_etc_cron.d'
        >>> file_label("..")
        'unnamed'
    """
    label = _NOT_IN_FILE_NAMES.sub("_", text).lstrip(".")[:80]
    return label or default


def config_dir() -> Path:
    """The folder holding the shipped YAML configs (``robots/``, ``envs/``, ...).

    A wheel carries them inside the package (``kiwi_model/configs``); a source or
    editable checkout keeps them at the repository root (``configs/``).
    """
    here = Path(__file__).resolve().parent
    for candidate in (here / "configs", here.parent / "configs"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"no configs folder found next to {here}")


def resolve_config(kind: str, name_or_path: str | Path) -> Path:
    """Find a config by preset name (``configs/KIND/NAME.yaml``) or by path.

    Raises:
        ConfigError: neither a file nor a known preset; the message lists presets.
    """
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        if not p.is_file():
            raise ConfigError(str(p), "", "file not found")
        return p
    folder = config_dir() / kind
    candidate = folder / f"{name_or_path}.yaml"
    if candidate.is_file():
        return candidate
    presets = sorted(f.stem for f in folder.glob("*.yaml"))
    choices = f"choose one of: {', '.join(presets)}" if presets else "none are shipped"
    raise ConfigError(str(name_or_path), "", f"unknown {kind} preset; {choices} (or give a .yaml path)")
