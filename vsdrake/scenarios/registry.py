"""Registry of runnable scenarios for ``vsdrake run`` / ``vsdrake list``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import yaml

from vsdrake.config import ConfigError, from_dict
from vsdrake.scenarios import siso
from vsdrake.scenarios.inner_loop import load_inner_loop_scenario, run_inner_loop_step

__all__ = ["ScenarioEntry", "scenarios", "get_scenario", "apply_overrides"]


@dataclass(frozen=True)
class ScenarioEntry:
    """One runnable scenario.

    ``run(out, *, meshcat, zetas, method, duration, overrides, scenario_file) -> metrics``.
    """

    name: str
    description: str
    run: Callable[..., dict]
    options: tuple[str, ...] = ()  # which of zeta/method/duration it understands


def apply_overrides(config, overrides: dict):
    """Return ``config`` with ``overrides`` (key -> YAML-parsed value) applied and re-validated."""
    if not overrides:
        return config
    data = dataclasses.asdict(config)
    unknown = sorted(set(overrides) - set(data))
    if unknown:
        raise ConfigError(f"unknown scenario key(s) {unknown}; valid keys are {sorted(data)}")
    data.update(overrides)
    return from_dict(type(config), data)


def _inner_loop_entry() -> ScenarioEntry:
    def run(
        out, *, meshcat=None, zetas=None, method=None, duration=None, overrides=None, scenario_file=None, features=None
    ):

        if zetas or method:
            raise ConfigError("inner-loop-step has no outer loop: --zeta and --method do not apply")
        if features is not None:
            raise ConfigError("inner-loop-step has no camera: --features does not apply")
        config = load_inner_loop_scenario(scenario_file)
        overrides = dict(overrides or {})
        if duration is not None:
            overrides["duration"] = duration
        config = apply_overrides(config, overrides)
        return run_inner_loop_step(config, out=out, meshcat=meshcat)

    return ScenarioEntry(
        "inner-loop-step",
        "section 5.1: both IRB 4600s step to q_R = [30, 60, -45, 15, 45, 90] deg under the feedback-linearised "
        "Youla inner loop (tau_in = 0.01 s) on the full MultibodyPlant",
        run,
        ("duration",),
    )


def _siso_entries() -> list[ScenarioEntry]:
    entries = []
    for name, description in siso.SISO_SCENARIOS.items():

        def run(
            out,
            *,
            meshcat=None,
            zetas=None,
            method=None,
            duration=None,
            overrides=None,
            scenario_file=None,
            features=None,
            _n=name,
        ):
            if overrides or scenario_file or features is not None:
                raise ConfigError(
                    f"{_n} takes --zeta, --method and --duration, not --set, --scenario-file or --features"
                )
            return siso.run(_n, out=Path(out), zetas=zetas, method=method, duration=duration)

        entries.append(ScenarioEntry(name, description, run, ("zeta", "method", "duration")))
    return entries


def _module_entries(module_name: str, table_name: str, options: tuple[str, ...]) -> list[ScenarioEntry]:
    """Entries of a scenario module exposing ``<TABLE>: dict[name, description]`` and ``run(name, *, out, **kw)``."""
    import importlib

    try:
        module = importlib.import_module(module_name)
    except ImportError:  # pragma: no cover - optional during development
        return []
    entries = []
    for name, description in getattr(module, table_name).items():

        def run(
            out,
            *,
            meshcat=None,
            zetas=None,
            method=None,
            duration=None,
            overrides=None,
            scenario_file=None,
            features=None,
            _n=name,
            _m=module,
        ):
            if scenario_file or zetas or method:
                raise ConfigError(f"{_n} takes --duration, --features and --set KEY=VALUE (its run() keywords)")
            kw = dict(overrides or {})
            if "duration" in kw:  # --set duration=T is --duration T
                if duration is not None and kw["duration"] != duration:
                    raise ConfigError(f"conflicting options: --duration {duration} and --set duration={kw['duration']}")
                duration = kw.pop("duration")
            if features is not None:
                kw["features"] = features
            import inspect

            params = inspect.signature(_m.run).parameters
            if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
                unknown = sorted(set(kw) - set(params))
                if unknown:
                    valid = sorted(k for k in params if k not in ("name", "out", "duration"))
                    raise ConfigError(f"{_n}: unknown option(s) {unknown}; valid options are {valid}")
            if meshcat is not None:
                if "meshcat" not in params:
                    raise ConfigError(f"{_n} has no Meshcat visualisation; drop --meshcat")
                kw["meshcat"] = meshcat
            return _m.run(_n, out=Path(out), duration=duration, **kw)

        entries.append(ScenarioEntry(name, description, run, options))
    return entries


def scenarios() -> dict[str, ScenarioEntry]:
    """All registered scenarios, by name."""
    entries = [
        _inner_loop_entry(),
        *_siso_entries(),
        *_module_entries("vsdrake.scenarios.mimo", "MIMO_SCENARIOS", ("duration", "features")),
        *_module_entries("vsdrake.scenarios.search", "SEARCH_SCENARIOS", ("duration",)),
        *_module_entries("vsdrake.scenarios.headline", "HEADLINE_SCENARIOS", ("duration",)),
        *_module_entries("vsdrake.scenarios.sequence", "SEQUENCE_SCENARIOS", ("duration", "features")),
    ]
    return {e.name: e for e in entries}


def get_scenario(name: str) -> ScenarioEntry:
    table = scenarios()
    if name not in table:
        raise ConfigError(f"unknown scenario {name!r}; available: {sorted(table)}")
    return table[name]


def parse_set(items) -> dict:
    """``["key=value", ...]`` -> {key: yaml.safe_load(value)}."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--set takes key=value; got {item!r}")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    return out
