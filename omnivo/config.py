"""Typed dataclass configs: mapping ↔ dataclass, YAML files (shared by vo, nets and train).

Every component has its own dataclass config with documented defaults; a preset or a YAML file is
a nested mapping of overrides.  Unknown keys and wrong types raise
:class:`~omnivo.errors.ConfigError` naming the key path (``model.vit.dim``).  :func:`from_dict` is
the one checker of every config (vo, mapping, stereo backends, nets, train); numbers and booleans may
also be numpy scalars.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``, ``X | None``,
``tuple[T, ...]`` / ``list[T]`` of those, ``dict`` / ``dict[str, Any]`` (kept as is, for sections
that another config validates) and nested dataclasses.
"""

from __future__ import annotations

import dataclasses
import numbers
import types
import typing
from pathlib import Path
from typing import Any, Mapping, Sequence, TypeVar

import numpy as np

from omnivo.errors import ConfigError, InputError

T = TypeVar("T")


def _coerce(value: Any, typ: Any, where: str) -> Any:
    origin = typing.get_origin(typ)
    args = typing.get_args(typ)
    if dataclasses.is_dataclass(typ):
        return from_dict(typ, value, where)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(value, inner[0], where)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where}: expected one of {list(args)}, got {value!r}")
        return value
    if typ is dict or origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        item = args[0] if args else Any
        items = [_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        if origin is tuple and len(args) > 1 and args[1] is not Ellipsis and len(items) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(items)}")
        return tuple(items) if origin is tuple else items
    if typ is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return bool(value)
    if typ in (int, float):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if typ is int and float(value) != int(value):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return typ(value)
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def from_dict(cls: type[T], data: Mapping[str, Any] | None, where: str = "config") -> T:
    """Build the dataclass ``cls`` from a (nested) mapping; missing keys keep their defaults.

    Raises ConfigError for an unknown key or a value of the wrong type.
    """
    if data is None:
        return cls()
    if dataclasses.is_dataclass(data):
        data = to_dict(data)
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key '{unknown[0]}' (known: {', '.join(names)})")
    return cls(**{k: _coerce(v, hints[k], f"{where}.{k}") for k, v in data.items()})


def to_dict(cfg: Any) -> dict[str, Any]:
    """Dataclass → plain nested dict of lists/numbers/strings (YAML/JSON/checkpoint friendly)."""

    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v

    return plain(dataclasses.asdict(cfg))


def merge(base: Mapping[str, Any], over: Mapping[str, Any] | None) -> dict[str, Any]:
    """Recursive merge of nested mappings; ``over`` wins, nested mappings merge key by key."""
    out = dict(base)
    for k, v in (over or {}).items():
        out[k] = merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; unreadable file, invalid YAML or a non-mapping → ConfigError."""
    import yaml

    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ConfigError(f"{p}: cannot read config ({e.strerror or e})") from None
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: invalid YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping at the top level")
    return data


def parse_settings(items: Sequence[str]) -> dict[str, Any]:
    """Command-line ``--set`` items ``["key=value", …]`` → {key: YAML-parsed value} (``true`` is a
    bool, ``4`` an int, ``[1, 2]`` a list); InputError for an item without '='."""
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--set {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise InputError(f"--set {item!r}: the value is not valid YAML ({str(e).splitlines()[0]})") from None
    return out


def dotted_overrides(settings: Mapping[str, Any]) -> dict[str, Any]:
    """``{"train.steps": 50, "notes": "x"}`` → nested ``{"train": {"steps": 50}, "notes": "x"}``."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        node = out
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {key}: '{part}' is set as a value and as a section")
        node[leaf] = value
    return out


def settings_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``--set`` items with dotted keys (``["loops.enabled=true"]``) → the nested overrides
    (``{"loops": {"enabled": True}}``) that a config file's mapping is merged with."""
    return dotted_overrides(parse_settings(items))
