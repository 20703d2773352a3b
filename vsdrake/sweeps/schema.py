"""Typed loading with key paths kept in nested errors (:func:`typed`, :func:`typed_value`).

:func:`vsdrake.config.from_dict` reports an error inside an optional nested dataclass
(``grid: GridSpec | None``) as "matches none of ['GridSpec']"; these helpers strip the
``None`` first, so the message names the key path and the nested reason.
"""

from __future__ import annotations

import dataclasses
import types
import typing

from vsdrake.config import ConfigError, _convert

__all__ = ["typed", "typed_value"]


def _strip_optional(hint):
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return hint, False


def typed_value(value, hint, path: str):
    hint, optional = _strip_optional(hint)
    if value is None and optional:
        return None
    if dataclasses.is_dataclass(hint):
        return typed(hint, value, path)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is dict and args and dataclasses.is_dataclass(args[1]):
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__} {value!r}")
        return {str(k): typed_value(v, args[1], f"{path}.{k}") for k, v in value.items()}
    if origin is list and args and dataclasses.is_dataclass(args[0]):
        if not isinstance(value, list):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__} {value!r}")
        return [typed_value(v, args[0], f"{path}[{i}]") for i, v in enumerate(value)]
    return _convert(value, hint, path)


def typed(cls, data, path: str = ""):
    """Like :func:`vsdrake.config.from_dict`, but errors from nested specs keep their key path."""
    where = path or cls.__name__
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping for {cls.__name__}, got {type(data).__name__} {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys are {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name in data:
            kwargs[name] = typed_value(data[name], hints[name], sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{sub}: required key is missing")
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{where}: {e}") from None
