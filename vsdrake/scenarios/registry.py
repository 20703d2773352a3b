"""The one scenario registry: ``catalog.yaml``'s named entries, each a :class:`~vsdrake.scenarios.base.Scenario`.

``vsdrake run`` / ``vsdrake list``, :func:`vsdrake.run`, the sweeps and the headline all look scenarios up
here. An entry's ``kind`` names its Scenario class (:data:`KINDS`); the class's module is imported when the
first scenario of that kind is asked for, so ``vsdrake list`` reads the catalog without loading Drake.

Adding a scenario: a new entry in ``catalog.yaml`` of an existing kind (its defaults, claims, description),
or a new kind: a :class:`~vsdrake.scenarios.base.Scenario` subclass and its line in :data:`KINDS`.
"""

from __future__ import annotations

import functools
import importlib
from importlib import resources

from vsdrake.config import ConfigError, parse_option_path, parse_yaml, short_repr
from vsdrake.scenarios.base import Claim, Reconstruction, Scenario

__all__ = [
    "KINDS",
    "catalog",
    "descriptions",
    "get_scenario",
    "MAX_SET_CHARS",
    "parse_set",
    "scenarios",
    "scenarios_of",
]

#: kind -> "module:Class" of its Scenario.
KINDS = {
    "inner-loop": "vsdrake.scenarios.inner_loop:InnerLoopRun",
    "siso-visual": "vsdrake.scenarios.siso:SisoVisualRun",
    "siso-tool": "vsdrake.scenarios.siso:SisoToolRun",
    "zeta-opt": "vsdrake.scenarios.lyapunov:ZetaOptRun",
    "tool": "vsdrake.scenarios.mimo:ToolRun",
    "visual": "vsdrake.scenarios.mimo:VisualRun",
    "search": "vsdrake.scenarios.search:SearchRun",
    "sequence": "vsdrake.scenarios.sequence:SequenceRun",
    "headline": "vsdrake.scenarios.headline:HeadlineRun",
}

_ENTRY_KEYS = {
    "kind",
    "description",
    "defaults",
    "claims",
    "dissertation",
    "reconstructions",
    "figure",
    "rows",
    "limits_rows",
}


@functools.lru_cache(maxsize=1)
def catalog() -> dict:
    """The parsed ``catalog.yaml``: name -> entry (checked: known kinds and keys)."""
    text = resources.files("vsdrake.scenarios").joinpath("catalog.yaml").read_text()
    entries = parse_yaml(text, "vsdrake/scenarios/catalog.yaml")
    for name, entry in entries.items():
        if entry.get("kind") not in KINDS:
            raise ConfigError(f"catalog entry {name}: kind must be one of {sorted(KINDS)}; got {entry.get('kind')!r}")
        unknown = sorted(set(entry) - _ENTRY_KEYS)
        if unknown:
            raise ConfigError(f"catalog entry {name}: unknown key(s) {unknown}; valid keys are {sorted(_ENTRY_KEYS)}")
    return entries


def descriptions() -> dict[str, str]:
    """Scenario name -> description, from the catalog alone (nothing imported)."""
    return {name: entry["description"] for name, entry in catalog().items()}


def _kind_class(kind: str) -> type[Scenario]:
    module, cls = KINDS[kind].split(":")
    return getattr(importlib.import_module(module), cls)


@functools.lru_cache(maxsize=None)
def get_scenario(name: str) -> Scenario:
    """The registered scenario ``name`` (ConfigError listing the valid names if there is none)."""
    table = catalog()
    if name not in table:
        raise ConfigError(f"unknown scenario {name!r}; available: {sorted(table)}")
    entry = dict(table[name])
    cls = _kind_class(entry.pop("kind"))
    claims = [Claim(**c) for c in entry.pop("claims", [])]
    rebuilt = [Reconstruction(**r) for r in entry.pop("reconstructions", [])]
    return cls(
        name,
        entry.pop("description"),
        entry.pop("defaults", None),
        claims,
        entry.pop("dissertation", None),
        rebuilt,
        **entry,
    )


def scenarios() -> dict[str, Scenario]:
    """Every registered scenario, by name (imports every kind's module)."""
    return {name: get_scenario(name) for name in catalog()}


def scenarios_of(cls: type[Scenario]) -> dict[str, Scenario]:
    """The registered scenarios that are ``cls`` instances (imports only the kinds defined in ``cls``'s module)."""
    kinds = {k for k, where in KINDS.items() if where.split(":")[0] == cls.__module__}
    names = [n for n, e in catalog().items() if e["kind"] in kinds]
    return {n: s for n in names if isinstance(s := get_scenario(n), cls)}


#: The longest ``--set`` value (characters): the longest real one, a 4x4 pose, has about 150.
MAX_SET_CHARS = 10_000


def parse_set(items) -> dict:
    """``["key=value", ...]`` -> {key: value as YAML} (:func:`vsdrake.config.parse_yaml`: bounded, YAML 1.2
    floats). A key is an option or an option path (``plant_camera_robot_scale.L4``, ``d_q_deg[1]``: the sweeps'
    parameter names, :func:`vsdrake.config.parse_option_path`), which :meth:`Scenario.resolve
    <vsdrake.scenarios.base.Scenario.resolve>` sets into its option. A key given twice must have the same value
    both times."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--set takes key=value; got {short_repr(item)}")
        key, text = item.split("=", 1)
        key = key.strip()
        parse_option_path(key, "--set key")  # an option or a path into one, as in the sweeps
        if len(text) > MAX_SET_CHARS:
            raise ConfigError(f"--set {key}: a value of {len(text)} characters exceeds the limit of {MAX_SET_CHARS}")
        value = parse_yaml(text, f"--set {key}")
        if key in out and out[key] != value:
            raise ConfigError(
                f"conflicting options: --set {key}={short_repr(out[key])} and --set {key}={short_repr(value)}; give one"
            )
        out[key] = value
    return out
