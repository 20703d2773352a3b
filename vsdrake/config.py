"""Typed, validated loading of YAML configuration into dataclasses.

Scenes, scenarios and sweeps are YAML files loaded into (nested) dataclasses.
Unknown keys, missing required keys and values of the wrong type are rejected
with a :class:`ConfigError` whose message names the offending key path and
lists the valid names.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path

import yaml

from vsdrake.errors import VsdrakeError

__all__ = ["ConfigError", "check_choice", "convert_value", "from_dict", "load_yaml"]


class ConfigError(VsdrakeError, ValueError):
    """A configuration file or dictionary does not match its schema."""


def check_choice(name: str, value, valid) -> None:
    """Raise ConfigError unless ``value`` is one of ``valid`` (the message lists them)."""
    if value not in valid:
        raise ConfigError(f"{name} must be one of {list(valid)}; got {value!r}")


def _type_name(t) -> str:
    return getattr(t, "__name__", str(t))


def convert_value(value, hint, path: str):
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is typing.Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        alternatives = [a for a in args if a is not type(None)]
        if len(alternatives) == 1:  # X | None: X's own error says what is wrong, with its key path
            return convert_value(value, alternatives[0], path)
        errors = []
        for a in alternatives:
            try:
                return convert_value(value, a, path)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(
            f"{path}: value {value!r} matches none of {[_type_name(a) for a in args]}: " + "; ".join(errors)
        )
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):  # already built (a Scene passed from Python)
            return value
        return from_dict(hint, value, path)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__} {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
            return tuple(convert_value(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else typing.Any
        seq = [convert_value(v, item, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(seq) if origin is tuple else seq
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        kt, vt = args if args else (typing.Any, typing.Any)
        return {convert_value(k, kt, path): convert_value(v, vt, f"{path}.{k}") for k, v in value.items()}
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {type(value).__name__} {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {type(value).__name__} {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {type(value).__name__} {value!r}")
        return value
    return value


def from_dict(cls, data: dict, path: str = ""):
    """Build dataclass ``cls`` from ``data``, validating keys and types recursively."""
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path or cls.__name__}: expected a mapping for {cls.__name__}, got {type(data).__name__} {data!r}"
        )
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = path or cls.__name__
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys are {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name in data:
            kwargs[name] = convert_value(data[name], hints[name], sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{sub}: required key is missing")
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:  # this class's own checks (nested ones already passed): add the path
        where = path or cls.__name__
        message = str(e) if str(e).startswith(f"{where}: ") else f"{where}: {e}"
        if isinstance(e, VsdrakeError):  # a specific error (ParameterRangeError, ...) keeps its type
            try:
                error = type(e)(message)
            except TypeError:  # pragma: no cover - a constructor with more arguments
                raise e from None
            raise error from None
        raise ConfigError(message) from None


def load_yaml(cls, path):
    """Load YAML file ``path`` into dataclass ``cls``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    with open(path) as f:
        try:
            data = yaml.safe_load(f)
        except yaml.YAMLError as e:
            raise ConfigError(f"{path}: not valid YAML: {e}") from e
    if data is None:
        data = {}
    try:
        return from_dict(cls, data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e
