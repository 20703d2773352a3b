"""Typed, validated loading of YAML configuration into dataclasses.

Scenes, scenarios and sweeps are YAML files loaded into (nested) dataclasses.
Unknown keys, missing required keys and values of the wrong type are rejected
with a :class:`ConfigError` whose message names the offending key path and
lists the valid names.

Every YAML text vsdrake reads (scene, scenario and sweep files, ``--set`` values, the catalog) goes through
:func:`parse_yaml`: PyYAML's safe loader, bounded (:data:`MAX_YAML_BYTES` of text, :data:`MAX_YAML_NODES`
nodes once its aliases are expanded, no recursive alias: a "billion laughs" is refused before it is built),
with YAML 1.2's floats (``1e-9`` is a number, not YAML 1.1's string). Numbers must be finite, and the
options named in :data:`vsdrake.bounds.OPTION_BOUNDS` must lie within their bounds.

An option *path* names an option (``zeta``), an entry of a mapping option (``plant_tool_robot_scale.L2``,
``scene.camera.position``) or an element of a list option (``d_q_deg[1]``): :func:`parse_option_path` reads it
and :func:`apply_option_paths` sets it onto a run's options. The sweeps' parameter names and ``vsdrake run
--set`` keys are both option paths, resolved here (one parser, one set of messages).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import reprlib
import types
import typing
from pathlib import Path

import yaml

from vsdrake.bounds import bound_message
from vsdrake.errors import VsdrakeError

__all__ = [
    "ConfigError",
    "MAX_YAML_BYTES",
    "MAX_YAML_NODES",
    "OutOfBoundsError",
    "apply_option_paths",
    "check_choice",
    "convert_value",
    "from_dict",
    "load_yaml",
    "parse_option_path",
    "parse_yaml",
    "read_yaml_file",
    "short_repr",
]

#: The largest YAML text read (bytes): the biggest shipped file is 30 kB.
MAX_YAML_BYTES = 1_000_000
#: The most nodes a YAML document may have with its aliases expanded (the catalog has about 3 000).
MAX_YAML_NODES = 100_000


class ConfigError(VsdrakeError, ValueError):
    """A configuration file or dictionary does not match its schema."""


class OutOfBoundsError(ConfigError):
    """A numeric option outside its bound (:data:`vsdrake.bounds.OPTION_BOUNDS`)."""


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 100
_REPR.maxlist = _REPR.maxtuple = 12
_REPR.maxdict, _REPR.maxlevel = 8, 4


def short_repr(value, limit: int = 120) -> str:
    """``repr(value)``, abridged to at most ``limit`` characters (a message never repeats a huge input)."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_choice(name: str, value, valid) -> None:
    """Raise ConfigError unless ``value`` is one of ``valid`` (the message lists them)."""
    if value not in valid:
        raise ConfigError(f"{name} must be one of {list(valid)}; got {short_repr(value)}")


# -- YAML ------------------------------------------------------------------------------------
class _BoundedLoader(yaml.SafeLoader):
    """The safe loader with YAML 1.2 floats and a bound on the expanded document (see the module)."""

    def compose_document(self):
        node = super().compose_document()
        _count_nodes(node, {}, set())
        return node


# YAML 1.2 core schema floats: 1e-9, 2E+3, 1.0e+300 (YAML 1.1, PyYAML's default, needs a dot).
_BoundedLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _count_nodes(node, sizes: dict, active: set) -> int:
    """Nodes of ``node`` with aliases expanded (memoised per node, so a bomb is counted, not built)."""
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in active:
        raise ConfigError("a YAML alias refers to its own anchor (a recursive document); expand it by hand")
    active.add(key)
    n = 1
    if isinstance(node, yaml.SequenceNode):
        for child in node.value:
            n += _count_nodes(child, sizes, active)
    elif isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            n += _count_nodes(k, sizes, active) + _count_nodes(v, sizes, active)
    active.discard(key)
    if n > MAX_YAML_NODES:
        raise ConfigError(
            f"the YAML document expands to more than {MAX_YAML_NODES} nodes (through its aliases?); "
            "vsdrake's configuration files are far smaller"
        )
    sizes[key] = n
    return n


def _yaml_problem(error: yaml.YAMLError) -> str:
    """One line: what the parser found wrong, and where."""
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    mark = getattr(error, "problem_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
    context = getattr(error, "context", None)
    text = f"{context}: {problem}" if context else problem
    return (text if len(text) <= 300 else text[:297] + "...") + where


def parse_yaml(text, where: str = "YAML"):
    """The YAML ``text`` (str or bytes) as plain Python values; ConfigError naming ``where`` if it is not
    bounded, UTF-8, valid YAML."""
    if isinstance(text, bytes):
        if len(text) > MAX_YAML_BYTES:
            raise ConfigError(f"{where}: {len(text)} bytes exceed the limit of {MAX_YAML_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as e:
            raise ConfigError(f"{where}: not UTF-8 text (byte {e.start}: {e.reason}); YAML files are UTF-8") from None
    if not isinstance(text, str):
        raise ConfigError(f"{where}: expected YAML text, got {type(text).__name__}")
    if len(text) > MAX_YAML_BYTES:
        raise ConfigError(f"{where}: {len(text)} characters exceed the limit of {MAX_YAML_BYTES}")
    if "\x00" in text:
        raise ConfigError(f"{where}: binary data (a NUL byte), not YAML text")
    try:
        return yaml.load(text, Loader=_BoundedLoader)  # noqa: S506 - a SafeLoader subclass
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{where}: not valid YAML: {_yaml_problem(e)}") from None
    except RecursionError:
        raise ConfigError(f"{where}: nested too deeply to be a configuration") from None


def read_yaml_file(path, what: str = "YAML file"):
    """Parse the YAML file ``path`` (ConfigError naming it: missing, too large, not UTF-8 or not YAML)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path}: no such file")
    size = path.stat().st_size
    if size > MAX_YAML_BYTES:
        raise ConfigError(f"{what} {path}: {size} bytes exceed the limit of {MAX_YAML_BYTES} bytes")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ConfigError(f"{what} {path}: cannot be read ({e.strerror})") from None
    return parse_yaml(data, f"{what} {path}")


# -- typed conversion ------------------------------------------------------------------------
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
            f"{path}: value {short_repr(value)} matches none of {[_type_name(a) for a in args]}: " + "; ".join(errors)
        )
    if dataclasses.is_dataclass(hint):
        if isinstance(value, hint):  # already built (a Scene passed from Python)
            return value
        return from_dict(hint, value, path)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__} {short_repr(value)}")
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
            raise ConfigError(f"{path}: expected a number, got {type(value).__name__} {short_repr(value)}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: expected a finite number, got {short_repr(value)}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {type(value).__name__} {short_repr(value)}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {short_repr(value)}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {type(value).__name__} {short_repr(value)}")
        return value
    return value


def from_dict(cls, data: dict, path: str = ""):
    """Build dataclass ``cls`` from ``data``, validating keys and types recursively."""
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path or cls.__name__}: expected a mapping for {cls.__name__}, got {type(data).__name__} {short_repr(data)}"
        )
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = path or cls.__name__
        raise ConfigError(f"{where}: unknown key(s) {short_repr(unknown)}; valid keys are {sorted(fields)}")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name in data:
            kwargs[name] = convert_value(data[name], hints[name], sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{sub}: required key is missing")
    try:
        built = cls(**kwargs)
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
    for name, value in kwargs.items():  # after the class's own checks, whose messages are the more specific
        message = bound_message(name, value, f"{path}.{name}" if path else name)
        if message is not None:
            raise OutOfBoundsError(message)
    return built


def load_yaml(cls, path):
    """Load YAML file ``path`` into dataclass ``cls``."""
    path = Path(path)
    data = read_yaml_file(path, "file")
    if data is None:
        data = {}
    try:
        return from_dict(cls, data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from e


# -- option paths: option(.key | [index])* ---------------------------------------------------------------------
_PATH_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*|\[\d+\])*$")
_TOKEN_RE = re.compile(r"\.([A-Za-z_]\w*)|\[(\d+)\]")


def parse_option_path(path, what: str = "parameter name") -> tuple[str, list]:
    """``"scene.camera.position[2]"`` -> ("scene", ["camera", "position", 2]); ``what`` names the path in the error
    (e.g. "parameter name" in a sweep file, "--set key" on the command line)."""
    if not isinstance(path, str) or not _PATH_RE.match(path):
        raise ConfigError(
            f"{what} {short_repr(path)} is not option(.key | [index])*, e.g. zeta, plant_tool_robot_scale.L2, "
            "d_q_deg[1]"
        )
    root = re.match(r"[A-Za-z_]\w*", path).group(0)
    rest = [m.group(1) if m.group(1) is not None else int(m.group(2)) for m in _TOKEN_RE.finditer(path[len(root) :])]
    return root, rest


def _set_nested(container, steps: list, value, where: str):
    node = container
    for i, step in enumerate(steps):
        last = i == len(steps) - 1
        if isinstance(step, int):
            if not isinstance(node, list):
                raise ConfigError(f"{where}: [{step}] indexes a {type(node).__name__}, not a list")
            if not 0 <= step < len(node):
                raise ConfigError(f"{where}: index {step} is out of range for a list of {len(node)}")
        else:
            if node is None:
                raise ConfigError(f"{where}: .{step} reaches into an option that is None")
            if not isinstance(node, dict):
                raise ConfigError(f"{where}: .{step} reaches into a {type(node).__name__}, not a mapping")
        if last:
            node[step] = value
        else:
            if isinstance(step, str) and step not in node:
                node[step] = {}
            node = node[step]


def apply_option_paths(options: dict, values: dict, default, where) -> dict:
    """A deep copy of plain ``options`` with ``values`` ({option path: value}) set in order.

    A path into an option that ``options`` does not give starts from ``default(root, options_so_far)``, the
    option's plain current value (None: an empty mapping); ``where(path)`` labels the errors. What the path
    reaches is the scenario's to check (e.g. ``plant_tool_robot_scale.L9``: the run's configuration lists the
    valid lengths).
    """
    out = copy.deepcopy(options)
    for path, value in values.items():
        root, steps = parse_option_path(path)
        if not steps:
            out[root] = value
            continue
        if root not in out:
            start = default(root, out)
            out[root] = {} if start is None else start
        _set_nested(out, [root, *steps], value, where(path))
    return out
