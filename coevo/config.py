"""Typed configuration: dataclasses loaded from YAML and validated before any work starts.

A config field is declared with :func:`option`, which carries its documentation and its allowed range.
:func:`from_dict` rejects unknown keys, wrong types and out-of-range values with an error naming the
dotted key and what is allowed, so a typo fails at once instead of an hour into a run.
"""

from __future__ import annotations

import dataclasses
import re
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from coevo.errors import InputError
from coevo.location import Location

_YAML11_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")

T = TypeVar("T")


class ConfigError(InputError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def option(
    default: Any,
    help: str,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    choices: Iterable[Any] | None = None,
) -> Any:
    """Declare a config field with its documentation and allowed range."""
    meta = {"help": help, "ge": ge, "gt": gt, "le": le, "lt": lt, "choices": tuple(choices) if choices else None}
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults: use a tuple")
    return dataclasses.field(default=default, metadata=meta)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        return f"a list of {_type_name(typing.get_args(tp)[0])}"
    if origin is dict:
        return f"a mapping of names to {_type_name(typing.get_args(tp)[1])}"
    if tp is type(None):
        return "null"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    return {bool: "true/false", int: "an integer", float: "a number", str: "a string"}.get(tp, str(tp))


def _coerce(tp: Any, value: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp``; return it in the declared type."""
    origin = typing.get_origin(tp)
    wrong = ConfigError(f"config key '{key}': expected {_type_name(tp)}, got {value!r}")
    if origin in (types.UnionType, typing.Union):
        for arm in typing.get_args(tp):
            try:
                return _coerce(arm, value, key)
            except ConfigError:
                continue
        raise wrong
    if tp is type(None):
        if value is None:
            return None
        raise wrong
    if origin is Literal:
        if value in typing.get_args(tp) and not isinstance(value, bool):
            return value
        raise wrong
    if origin is dict:
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise wrong
        arm = typing.get_args(tp)[1]
        return {k: _coerce(arm, v, f"{key}.{k}") for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise wrong
        (item,) = typing.get_args(tp)[:1]
        return tuple(_coerce(item, v, f"{key}[{i}]") for i, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise wrong
        return from_dict(tp, value, prefix=key)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise wrong
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise wrong
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str) and _YAML11_FLOAT.fullmatch(value.strip()):
            return float(value)  # YAML 1.1 reads 1e-4 (no dot) as a string
        raise wrong
    if tp is str:
        if isinstance(value, str):
            return value
        raise wrong
    raise TypeError(f"unsupported config annotation {tp!r} for '{key}'")


def _check_range(meta: Mapping[str, Any], value: Any, key: str) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if v is None:
            continue
        if meta.get("choices") is not None and v not in meta["choices"]:
            allowed = ", ".join(repr(c) for c in meta["choices"])
            raise ConfigError(f"config key '{key}': {v!r} is not allowed; choose from {allowed}")
        for bound, ok, text in (
            ("ge", lambda a, b: a >= b, ">="),
            ("gt", lambda a, b: a > b, ">"),
            ("le", lambda a, b: a <= b, "<="),
            ("lt", lambda a, b: a < b, "<"),
        ):
            limit = meta.get(bound)
            if limit is not None and not ok(v, limit):
                raise ConfigError(f"config key '{key}': must be {text} {limit}, got {v!r}")


def from_dict(cls: type[T], data: Mapping[str, Any] | None, prefix: str = "") -> T:
    """Build the dataclass ``cls`` from a mapping, validating every key (missing keys keep defaults)."""
    data = {} if data is None else data
    if not isinstance(data, Mapping):
        raise ConfigError(f"config section '{prefix or '<root>'}': expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{prefix}." if prefix else ""
        raise ConfigError(f"unknown config key '{where}{unknown[0]}'; allowed keys here: {', '.join(sorted(fields))}")
    kwargs = {}
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        coerced = _coerce(hints[name], value, key)
        _check_range(fields[name].metadata, coerced, key)
        kwargs[name] = coerced
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if callable(validate):
        validate(prefix)
    return obj


def to_dict(obj: Any) -> dict[str, Any]:
    """The plain (YAML-ready) form of a config dataclass."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v

    return plain(obj)


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config tree as ``{"train.ppo.gamma": 0.99, ...}``."""
    out: dict[str, Any] = {}
    for k, v in tree.items():
        key = f"{prefix}.{k}" if prefix else k
        out.update(flatten(v, key) if isinstance(v, Mapping) else {key: v})
    return out


def _set_dotted(tree: dict[str, Any], dotted: str, value: Any) -> None:
    node = tree
    parts = dotted.split(".")
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"override '{dotted}': '{part}' is not a section")
        node = child
    node[parts[-1]] = value


def _merge(base: dict[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """``top`` over ``base``, section by section (a config file states only what it changes)."""
    out = dict(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), dict) else v
    return out


def read_tree(path: str | Path | Location) -> dict[str, Any]:
    """A config file's mapping (empty for an empty file), or a :class:`ConfigError` naming what is wrong."""
    path = Location.of(path)
    if not path.is_file():
        raise ConfigError(f"config file not found: {path}")
    try:
        loaded = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"config file {path} is not valid YAML: {err}") from None
    if loaded is not None and not isinstance(loaded, dict):
        raise ConfigError(f"config file {path}: expected a mapping at the top level")
    return loaded or {}


def load_config(
    cls: type[T],
    path: str | Path | Location | Sequence[str | Path | Location] | None = None,
    overrides: Iterable[str] = (),
    migrate: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
    values: Mapping[str, Any] | None = None,
) -> T:
    """Load ``cls`` from a YAML file (or its defaults) and apply ``key=value`` overrides.

    Override values are parsed as YAML, so ``basis.samples=2000`` sets an integer and
    ``design.params=[sigma]`` a list. ``migrate`` turns a file an earlier version wrote into today's keys first.
    ``path`` may be several files, each laid over the ones before (a study's base config, then a method's);
    ``values`` are overrides already parsed (``{"train.seed": 1}``), applied after ``overrides``.
    """
    paths = [] if path is None else [path] if isinstance(path, (str, Path, Location)) else list(path)
    tree: dict[str, Any] = {}
    for p in paths:
        layer = read_tree(p)
        tree = _merge(tree, migrate(layer) if migrate is not None else layer)
    parsed: list[tuple[str, Any]] = []
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override '{item}': expected key=value")
        key, raw = item.split("=", 1)
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError:
            value = raw
        parsed.append((key, value))
    for key, value in [*parsed, *(values or {}).items()]:
        _set_dotted(tree, str(key).strip(), value)
    return from_dict(cls, tree)


def write_config(obj: Any, path: str | Path | Location) -> Location:
    """Write the effective config next to an output (a path or URI) so the run can be reproduced from its folder."""
    return Location.of(path).write_text(yaml.safe_dump(to_dict(obj), sort_keys=False))


def section(cls: type[T]) -> T:
    """A nested config section with all defaults (a dataclass field default factory)."""
    return dataclasses.field(default_factory=cls)
