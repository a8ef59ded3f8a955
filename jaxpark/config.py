"""Configs as (nested) dataclasses, loaded from YAML with ``key=value`` overrides.

``load_config(TrainConfig, "configs/sac_perpendicular.yaml", ["env.lidar_noise=0.0"])`` reads the
file, applies the overrides (dotted keys reach into nested dataclasses, values are parsed as YAML
scalars) and type-checks every field, so a typo in a key or a wrong type fails loudly with the
file and the key in the message.
"""

from __future__ import annotations

import dataclasses
import os
import types
import typing
from typing import Any, Iterable, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A config file or override that names an unknown key or holds a value of the wrong type."""


def _field_types(cls) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def _coerce(value, annotation, where: str):
    origin = typing.get_origin(annotation)
    if dataclasses.is_dataclass(annotation):
        if isinstance(value, annotation):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping for {annotation.__name__}, got {value!r}")
        return from_dict(annotation, value, where)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(annotation)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in (a for a in args if a is not type(None)):
            try:
                return _coerce(value, arg, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{where}: bad value {value!r}")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        (item,) = typing.get_args(annotation)[:1] or (Any,)
        items = [_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if annotation is Any:
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, str):
            # PyYAML (YAML 1.1) reads "3e-4" as a string; accept any literal float() accepts.
            try:
                value = float(value)
            except ValueError:
                raise ConfigError(f"{where}: expected a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def from_dict(cls: type[T], data: dict, where: str = "config") -> T:
    """Builds dataclass ``cls`` from a mapping, refusing unknown keys and wrong types."""
    types_ = _field_types(cls)
    unknown = set(data) - set(types_)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; valid keys: {sorted(types_)}")
    kwargs = {k: _coerce(v, types_[k], f"{where}.{k}") for k, v in data.items()}
    return cls(**kwargs)


def to_dict(cfg) -> dict:
    """A plain nested dict of a config dataclass (for saving next to results)."""
    return dataclasses.asdict(cfg)


def apply_overrides(cfg: T, overrides: Iterable[str], where: str = "--set") -> T:
    """Returns ``cfg`` with ``key=value`` overrides applied (``a.b=1`` reaches nested configs)."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"{where}: expected key=value, got {item!r}")
        key, raw = item.split("=", 1)
        value = yaml.safe_load(raw) if raw.strip() else ""
        cfg = _set_path(cfg, key.strip().split("."), value, f"{where} {key.strip()}")
    return cfg


def _set_path(cfg, path: list[str], value, where: str):
    types_ = _field_types(type(cfg))
    head = path[0]
    if head not in types_:
        raise ConfigError(f"{where}: unknown key {head!r}; valid keys: {sorted(types_)}")
    if len(path) == 1:
        return dataclasses.replace(cfg, **{head: _coerce(value, types_[head], where)})
    child = getattr(cfg, head)
    if not dataclasses.is_dataclass(child):
        raise ConfigError(f"{where}: {head!r} is not a section")
    return dataclasses.replace(cfg, **{head: _set_path(child, path[1:], value, where)})


def load_config(cls: type[T], path: str | os.PathLike | None = None, overrides: Iterable[str] = ()) -> T:
    """Loads ``cls`` from a YAML file (or its defaults when ``path`` is None) plus overrides."""
    data: dict = {}
    where = "defaults"
    if path is not None:
        where = os.fspath(path)
        try:
            with open(path, encoding="utf-8") as f:
                data = yaml.safe_load(f) or {}
        except FileNotFoundError:
            raise ConfigError(f"{where}: no such config file") from None
        except yaml.YAMLError as e:
            raise ConfigError(f"{where}: not valid YAML: {e}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: the file must hold a mapping of keys to values")
    cfg = from_dict(cls, data, where)
    return apply_overrides(cfg, overrides)
