"""Configs as (nested) dataclasses, loaded from YAML with ``key=value`` overrides.

``load_config(TrainConfig, "configs/sac_perpendicular.yaml", ["env.lidar_noise=0.0"])`` reads the
file, applies the overrides (dotted keys reach into nested dataclasses, values are parsed as YAML
scalars) and type-checks every field, so a typo in a key or a wrong type fails loudly with the
file and the key in the message.

A file may start from another: ``base: sac.yaml`` (a path relative to the file) loads that file
first (recursively) and deep-merges this file's keys over it: a nested mapping is merged key by
key, any other value replaces the base's. A missing base or a cycle of bases is a
:class:`ConfigError` naming the file.

Every key documents itself with the comment on its line in the dataclass (continued on the
comment-only lines aligned under it); :func:`describe` lists the dotted keys of a config class
with their defaults and those comments (what ``python -m jaxpark.train --help`` prints).
"""

from __future__ import annotations

import dataclasses
import inspect
import io
import os
import tokenize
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
            raise ConfigError(f"{where}: expected a mapping for {annotation.__name__}, got {_short(value)}")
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
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping of {cls.__name__} keys, got {type(data).__name__} {_short(data)}")
    unknown = set(data) - set(types_)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; valid keys: {sorted(types_)}")
    kwargs = {k: _coerce(v, types_[k], f"{where}.{k}") for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError as e:  # a check of the dataclass itself (e.g. a group the algorithm does not read)
        raise ConfigError(f"{where}.{e}") from None


def _short(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def to_dict(cfg) -> dict:
    """A plain nested dict of a config dataclass (for saving next to results); an optional
    section that is not set (``X | None`` holding None) is left out."""
    types_ = _field_types(type(cfg))
    out = {}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = to_dict(value)
        elif value is None and _section(types_[f.name]) is not None:
            continue
        else:
            out[f.name] = _plain(value)
    return out


def _plain(value):
    return [_plain(v) for v in value] if isinstance(value, (list, tuple)) else value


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
        new = _coerce(value, types_[head], where)
    else:
        child = getattr(cfg, head)
        if child is None and _section(types_[head]) is not None:  # an optional section not set yet
            child = _section(types_[head])()
        if not dataclasses.is_dataclass(child):
            raise ConfigError(f"{where}: {head!r} is not a section")
        new = _set_path(child, path[1:], value, where)
    try:
        return dataclasses.replace(cfg, **{head: new})
    except ConfigError as e:  # a check of the dataclass itself
        text = str(e)
        text = text[len(head) + 2:] if text.startswith(f"{head}: ") else text
        raise ConfigError(f"{where}: {text}") from None


def _read_yaml(path: str) -> dict:
    if os.path.isdir(path):
        raise ConfigError(f"{path} is a directory, not a config file")
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f) or {}
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not UTF-8 text, so not a YAML config") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read it ({e.strerror or e})") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid YAML (nested too deeply)") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(e).split())}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the file must hold a mapping of keys to values")
    return data


def deep_merge(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s keys on top: mappings merge key by key, other values replace."""
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_config_file(path: str | os.PathLike, _chain: tuple[str, ...] = ()) -> dict:
    """The mapping a config file resolves to: its ``base:`` chain loaded and deep-merged first."""
    where = os.fspath(path)
    real = os.path.realpath(where)
    if real in _chain:
        raise ConfigError(f"{where}: base cycle ({' -> '.join(map(os.path.basename, (*_chain, real)))})")
    data = _read_yaml(where)
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{where}: base must be a file name, got {base!r}")
    base_path = os.path.join(os.path.dirname(where), base)
    if not os.path.exists(base_path):
        raise ConfigError(f"{where}: base {base!r} not found (looked for {base_path})")
    return deep_merge(read_config_file(base_path, (*_chain, real)), data)


def load_config(cls: type[T], path: str | os.PathLike | None = None, overrides: Iterable[str] = ()) -> T:
    """Loads ``cls`` from a YAML file (or its defaults when ``path`` is None) plus overrides."""
    data: dict = {}
    where = "defaults"
    if path is not None:
        where = os.fspath(path)
        data = read_config_file(path)
    cfg = from_dict(cls, data, where)
    return apply_overrides(cfg, overrides)


# ---------------------------------------------------------------------------------------------
# Self-documenting keys.

def _section(annotation):
    """The dataclass a field's annotation holds (``X`` or ``X | None``), else None."""
    if dataclasses.is_dataclass(annotation):
        return annotation
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(annotation) if dataclasses.is_dataclass(a)]
        return inner[0] if len(inner) == 1 else None
    return None


def field_comments(cls) -> dict[str, str]:
    """``{field: comment}`` of a dataclass, read from its source: the comment at the end of the
    field's line, continued by the comment-only lines just below it that start in the same column."""
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):
        return {}
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, str] = {}
    current, column, last_row = None, None, -1
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.NAME and tok.start[1] == 4 and tok.string in names and tok.start[0] != last_row:
            current, column, last_row = tok.string, None, tok.start[0]
        elif tok.type == tokenize.COMMENT and current is not None:
            text = tok.string.lstrip("#").strip()
            if tok.start[0] == last_row and column is None:            # on the field's line
                out[current], column = text, tok.start[1]
            elif column is not None and tok.start[1] == column and tok.start[0] == last_row + 1:
                out[current] += " " + text                              # its continuation
            else:
                current = None
            last_row = tok.start[0]
        elif tok.type == tokenize.NAME and tok.start[1] == 4:
            current = None
    return out


def describe(cls, prefix: str = "") -> list[tuple[str, Any, str]]:
    """``[(dotted key, default, comment)]`` for every leaf key of config class ``cls``, nested
    sections included (an optional section, ``X | None``, lists ``X``'s keys and defaults)."""
    rows = []
    comments = field_comments(cls)
    types_ = _field_types(cls)
    for f in dataclasses.fields(cls):
        key = prefix + f.name
        section = _section(types_[f.name])
        if section is not None:
            rows.extend(describe(section, key + "."))
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
            default = f.default_factory()  # type: ignore[misc]
        else:
            default = None
        rows.append((key, default, comments.get(f.name, "")))
    return rows


def format_keys(cls, width: int = 36) -> str:
    """:func:`describe` as text, one key a line: ``key = default   comment``."""
    lines = []
    for key, default, comment in describe(cls):
        value = "null" if default is None else json_like(default)
        head = f"  {key} = {value}"
        lines.append(f"{head:<{width}} {comment}".rstrip() if len(head) < width else f"{head}\n{'':<{width}} {comment}".rstrip())
    return "\n".join(lines)


def json_like(value) -> str:
    """A YAML-ish rendering of a default (what ``--set key=...`` would take)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(json_like(v) for v in value) + "]"
    if isinstance(value, str):
        return value
    return repr(value)
