"""What a sweep can run: every registered scenario (its options, its config check and its run), or a function.

A sweep parameter or ``base`` key is an option of the scenario: a field of its typed ``Config``
(:meth:`vsdrake.scenarios.base.Scenario.options`; e.g. the tool kind's
:class:`~vsdrake.diagrams.tool_system.ToolScenario` fields, ``features``, ``start_offset_deg``; camera-search's
``k_est``, ``seed``; a SISO case's ``zetas``, ``phi_deg``). The names come from the registry when a sweep is
loaded, so a new field is sweepable as soon as it exists.

``scenario: "python:package.module:function"`` sweeps any importable function instead: its
keyword parameters are the options and the dict it returns is the metrics (the module must
be importable on every worker; its source file joins the code version).

:meth:`Target.check` builds the scenario's configuration (``Scenario.configure``) without simulating:
unknown names, wrong types and the configuration's own checks are caught when the sweep is loaded,
before anything runs or is written.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import inspect
import os
import typing
from dataclasses import dataclass
from pathlib import Path

from vsdrake.config import ConfigError, convert_value
from vsdrake.errors import InvalidTypeError
from vsdrake.plain import to_plain
from vsdrake.scenarios.registry import catalog, get_scenario
from vsdrake.sweeps.version import code_version

__all__ = ["Target", "get_target", "sweepable_scenarios", "reuse_built_diagrams", "REUSE_ENV"]

#: A python target's keywords that are not options.
_NOT_OPTIONS = {"out", "meshcat"}


@dataclass(frozen=True)
class Target:
    """One sweepable scenario: a registered name, or ``python:package.module:function``."""

    scenario: str

    @property
    def is_python(self) -> bool:
        return self.scenario.startswith("python:")

    def code_version(self) -> str:
        """:func:`~vsdrake.sweeps.version.code_version`, plus the module's source for a python target."""
        version = code_version()
        if self.is_python:
            module = importlib.import_module(self.scenario.split(":")[1])
            source = Path(inspect.getsourcefile(module)).read_bytes()
            version += "+" + hashlib.sha256(source).hexdigest()[:8]
        return version

    # -- names and types ----------------------------------------------------------------
    @functools.cached_property
    def _hints(self) -> dict:
        """Option name -> type hint."""
        if not self.is_python:
            return get_scenario(self.scenario).options()
        function = _python_function(self.scenario)
        hints = typing.get_type_hints(function)
        return {
            name: hints.get(name, typing.Any)
            for name, p in inspect.signature(function).parameters.items()
            if name not in _NOT_OPTIONS and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)
        }

    @property
    def options(self) -> list[str]:
        """Valid override names, sorted."""
        return sorted(self._hints)

    @property
    def seed_option(self) -> str | None:
        """The option that seeds the scenario's random numbers, if it has one."""
        return "seed" if "seed" in self._hints else None

    # -- validation ---------------------------------------------------------------------
    def check_names(self, names, where: str) -> None:
        unknown = sorted(set(names) - set(self._hints))
        if unknown:
            raise ConfigError(
                f"{where}: unknown parameter(s) {unknown} for {self.scenario}; valid names are {self.options}"
            )

    def convert(self, kwargs: dict, where: str = "") -> dict:
        """``kwargs`` converted to the option types (``scene`` mappings become a Scene, ...)."""
        self.check_names(kwargs, where or self.scenario)
        prefix = f"{where}: " if where else ""
        out = {}
        for name, value in kwargs.items():
            try:
                out[name] = convert_value(value, self._hints[name], name)
            except ConfigError as e:
                raise ConfigError(f"{prefix}{e}") from None
        return out

    def config(self, kwargs: dict):
        """The scenario's configuration for plain ``kwargs`` (nothing simulated)."""
        kw = self.convert(kwargs)
        if not self.is_python:
            return get_scenario(self.scenario).configure(kw)
        sig = inspect.signature(_python_function(self.scenario))
        missing = [
            n
            for n, p in sig.parameters.items()
            if p.default is p.empty and n not in kw and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
        ]
        if missing:
            raise ConfigError(f"{self.scenario} needs value(s) for {missing}")
        return {**{n: p.default for n, p in sig.parameters.items() if n in self._hints}, **kw}

    def check(self, kwargs: dict, where: str) -> None:
        """Raise ConfigError (naming ``where``) unless ``kwargs`` make a valid configuration."""
        try:
            self.config(kwargs)
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None
        except (ValueError, TypeError, KeyError) as e:
            raise ConfigError(f"{where}: {type(e).__name__}: {e}") from None

    def default(self, name: str, kwargs: dict):
        """Current plain value of option ``name`` given the other overrides (for nested parameters)."""
        config = self.config(kwargs)
        value = config[name] if isinstance(config, dict) else getattr(config, name)
        return to_plain(value)

    # -- running ------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Import the scenario's modules and build what its runs share (camera-search's energy matrix)."""
        if self.is_python:
            _python_function(self.scenario)
        else:
            get_scenario(self.scenario).warm_up()

    def run(self, kwargs: dict) -> dict:
        """Simulate once with plain ``kwargs``; return the scenario's metrics dict.

        A scenario whose ``run`` takes ``reuse`` (the tool and visual kinds) runs with ``reuse=True`` unless
        :func:`reuse_built_diagrams` says no: its diagram is built once per worker process for the tasks that differ
        only in the true plant (:mod:`vsdrake.diagrams.reuse`).
        """
        if not self.is_python:
            scenario = get_scenario(self.scenario)
            config = self.config(kwargs)
            if reuse_built_diagrams() and "reuse" in inspect.signature(scenario.run).parameters:
                return scenario.run(config, out=None, reuse=True).metrics
            return scenario.run(config, out=None).metrics
        metrics = _python_function(self.scenario)(**self.convert(kwargs))
        if not isinstance(metrics, dict):
            raise InvalidTypeError(f"{self.scenario} returned {type(metrics).__name__}, not a metrics dict")
        return metrics


#: Set to 0 on the workers to build every task's diagram afresh (the benchmark's peer; the rows are the same).
REUSE_ENV = "VSDRAKE_SWEEP_REUSE"


def reuse_built_diagrams() -> bool:
    """False when ``VSDRAKE_SWEEP_REUSE=0``: the sweep's tasks then build their diagrams afresh."""
    return os.environ.get(REUSE_ENV, "1").strip() != "0"


def sweepable_scenarios() -> dict[str, str]:
    """Scenario name -> kind, for every registered scenario (all of them are sweepable)."""
    return {name: entry["kind"] for name, entry in catalog().items()}


def _python_function(scenario: str):
    try:
        _, module_name, function_name = scenario.split(":")
        function = getattr(importlib.import_module(module_name), function_name)
    except (ValueError, ImportError, AttributeError) as e:
        raise ConfigError(
            f"scenario {scenario!r}: expected python:package.module:function naming an importable "
            f"function ({type(e).__name__}: {e})"
        ) from None
    if not callable(function):
        raise ConfigError(f"scenario {scenario!r} is not callable")
    return function


def get_target(scenario: str) -> Target:
    if isinstance(scenario, str) and scenario.startswith("python:"):
        _python_function(scenario)
        return Target(scenario)
    table = sweepable_scenarios()
    if scenario not in table:
        raise ConfigError(f"scenario {scenario!r} cannot be swept; sweepable scenarios are {sorted(table)}")
    return Target(scenario)
