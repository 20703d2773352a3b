"""What a sweep can run: each sweepable scenario's options, its config check and its run.

A sweep parameter or ``base`` key is a keyword override of the scenario: a ``run()`` keyword
(``features``, ``duration``; camera-search's ``k_est``, ``seed``, ...) or a field of the
scenario's dataclass (:class:`~vsdrake.diagrams.tool_system.ToolScenario`,
:class:`~vsdrake.diagrams.visual_system.VisualScenario`,
:class:`~vsdrake.scenarios.inner_loop.InnerLoopStepScenario`). The names are read from the
dataclass fields and the ``run()`` signature when a sweep is loaded, so a new field is
sweepable as soon as it exists.

``scenario: "python:package.module:function"`` sweeps any importable function instead: its
keyword parameters are the options and the dict it returns is the metrics (the module must
be importable on every worker; its source file joins the code version).

:meth:`Target.check` builds the scenario's configuration object without simulating: unknown
names, wrong types and the dataclass's own ``__post_init__`` checks are caught when the sweep
is loaded, before anything runs or is written.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from dataclasses import dataclass
from pathlib import Path

from vsdrake.config import ConfigError, convert_value
from vsdrake.diagrams.tool_system import ToolScenario
from vsdrake.diagrams.visual_system import VisualScenario
from vsdrake.errors import InvalidTypeError
from vsdrake.models.scene import load_scene
from vsdrake.plain import to_plain
from vsdrake.scenarios import mimo, search
from vsdrake.scenarios.inner_loop import InnerLoopStepScenario, load_inner_loop_scenario, run_inner_loop_step
from vsdrake.scenarios.registry import apply_overrides
from vsdrake.sweeps.version import code_version

__all__ = ["Target", "get_target", "sweepable_scenarios"]

#: run() keywords that are not scenario options.
_NOT_OPTIONS = {"name", "out", "meshcat", "plots"}


@functools.lru_cache(maxsize=1)
def _default_scene():
    return load_scene()


def _evaluate_properties(config) -> None:
    """Evaluate every property of ``config`` (e.g. ``plant_tool_params`` validates the length names)."""
    for name, member in inspect.getmembers(type(config)):
        if isinstance(member, property):
            getattr(config, name)


@dataclass(frozen=True)
class Target:
    """One sweepable scenario.

    Attributes
    ----------
    scenario : str
        Registered scenario name.
    kind : str
        ``"tool"``, ``"visual"``, ``"search"`` or ``"inner-loop"``.
    """

    scenario: str
    kind: str

    def code_version(self) -> str:
        """:func:`~vsdrake.sweeps.version.code_version`, plus the module's source for a python target."""
        version = code_version()
        if self.kind == "python":
            import hashlib
            import importlib

            module = importlib.import_module(self.scenario.split(":")[1])
            source = Path(inspect.getsourcefile(module)).read_bytes()
            version += "+" + hashlib.sha256(source).hexdigest()[:8]
        return version

    # -- names and types ----------------------------------------------------------------
    @functools.cached_property
    def _hints(self) -> dict:
        """Option name -> type hint (run() keywords and dataclass fields)."""
        hints = {}
        run = self._run_function()
        if run is not None:
            run_hints = typing.get_type_hints(run)
            for name, p in inspect.signature(run).parameters.items():
                if name in _NOT_OPTIONS or p.kind in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
                    continue
                hints[name] = run_hints.get(name, typing.Any)
        cls = self._config_class()
        if cls is not None:
            cls_hints = typing.get_type_hints(cls)
            for f in dataclasses.fields(cls):
                if f.init and f.name not in self._fixed_fields():
                    hints[f.name] = cls_hints.get(f.name, typing.Any)
        if self.kind in ("tool", "visual"):
            # mimo.run's `duration: float | None` and `features: str`; None is not a sweep value.
            hints["duration"] = float
        return hints

    @property
    def options(self) -> list[str]:
        """Valid override names, sorted."""
        return sorted(self._hints)

    @property
    def seed_option(self) -> str | None:
        """The option that seeds the scenario's random numbers, if it has one."""
        for name in ("seed",):
            if name in self._hints:
                return name
        return None

    def _run_function(self):
        if self.kind == "python":
            return _python_function(self.scenario)
        if self.kind in ("tool", "visual"):
            return mimo.run
        if self.kind == "search":
            return search.run
        return None

    def _config_class(self):
        if self.kind == "tool":
            return ToolScenario
        if self.kind == "visual":
            return VisualScenario
        if self.kind == "inner-loop":
            return InnerLoopStepScenario
        return None

    def _fixed_fields(self) -> set[str]:
        """Dataclass fields the scenario itself sets (mimo.tool_scenario / visual_scenario)."""
        return {"tool": {"q_start_deg"}, "visual": {"q_start_offset_deg"}, "inner-loop": {"name"}}.get(self.kind, set())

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
        """The scenario's configuration object for plain ``kwargs`` (nothing simulated)."""
        kw = self.convert(kwargs)
        if self.kind in ("tool", "visual"):
            features = kw.pop("features", "model")
            if features not in ("model", "rendered"):
                raise ConfigError(f"features must be 'model' or 'rendered'; got {features!r}")
            kw.setdefault("scene", _default_scene())
            make = mimo.tool_scenario if self.kind == "tool" else mimo.visual_scenario
            config = make(self.scenario, duration=kw.pop("duration", None), **kw)
        elif self.kind == "inner-loop":
            config = apply_overrides(load_inner_loop_scenario(), to_plain(kw))
        elif self.kind == "python":
            sig = inspect.signature(self._run_function())
            missing = [
                n
                for n, p in sig.parameters.items()
                if p.default is p.empty and n not in kw and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
            ]
            if missing:
                raise ConfigError(f"{self.scenario} needs value(s) for {missing}")
            return {**{n: p.default for n, p in sig.parameters.items() if n in self._hints}, **kw}
        else:
            sig = inspect.signature(self._run_function())
            defaults = {n: p.default for n, p in sig.parameters.items() if n in self._hints}
            config = {**defaults, **kw}
            if config.get("duration") is not None:
                raise ConfigError(f"{self.scenario} has no duration (it runs until the search terminates)")
            return config
        _evaluate_properties(config)
        return config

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
        """Import the scenario's modules (and build camera-search's cached energy matrix)."""
        self._run_function()
        self._config_class()
        if self.kind == "search":
            search.setup()

    def run(self, kwargs: dict) -> dict:
        """Simulate once with plain ``kwargs``; return the scenario's metrics dict."""
        kw = self.convert(kwargs)
        if self.kind in ("tool", "visual"):
            kw.setdefault("scene", _default_scene())
            return mimo.run(self.scenario, out=None, plots=False, **kw)
        if self.kind == "search":
            return search.run(self.scenario, out=None, **kw)
        if self.kind == "python":
            metrics = self._run_function()(**kw)
            if not isinstance(metrics, dict):
                raise InvalidTypeError(f"{self.scenario} returned {type(metrics).__name__}, not a metrics dict")
            return metrics

        return run_inner_loop_step(self.config(kwargs), out=None, scene=_default_scene())


def sweepable_scenarios() -> dict[str, str]:
    """Scenario name -> kind, for every registered scenario a sweep can run."""
    table = {name: "tool" if name.startswith("tool-") else "visual" for name in mimo.MIMO_SCENARIOS}
    table.update({name: "search" for name in search.SEARCH_SCENARIOS})
    table["inner-loop-step"] = "inner-loop"
    return table


def _python_function(scenario: str):
    import importlib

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
        return Target(scenario, "python")
    table = sweepable_scenarios()
    if scenario not in table:
        raise ConfigError(f"scenario {scenario!r} cannot be swept; sweepable scenarios are {sorted(table)}")
    return Target(scenario, table[scenario])
