"""The sweep file: typed, validated, expanded into tasks.

A sweep file names a base scenario, fixed overrides (``base``) and the varied parameters,
either at the top level or as several ``studies`` (each a block of parameters; their tasks
are pooled). A parameter is one of

- ``values: [...]`` (or a bare list): a list axis;
- ``grid: {start, stop, num}`` or ``{start, stop, step}`` (inclusive; ``log: true`` for a
  geometric grid): a grid axis;
- ``uniform: [low, high]``, ``loguniform: [low, high]``, ``normal: {mean, std, low, high}``
  (truncated by redrawing), ``choice: [...]``: a random parameter, drawn ``samples`` times.

Axes combine as a Cartesian product (``combine: product``) or element by element
(``combine: zip``). ``times: [...]`` makes a vector option from a swept scalar x (the
scenario gets x * times, the table column holds x), e.g. a d_q magnitude along Table 7.1's
direction. A parameter name is an option (``zeta``), an entry of a mapping option
(``plant_tool_robot_scale.L2``, ``scene.camera.position``) or an element of a list option
(``d_q_deg[1]``, ``scene.camera.position[2]``).

Seeds: random draws and the scenario's own seed (``seed``, when it has one
and the sweep does not set it) come from ``numpy.random.SeedSequence`` over the sweep's
``seed``, the parameter name and the sample index; with ``common_random_numbers: false``
also over the task's axis values. They never depend on the order tasks run or finish in.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vsdrake.config import ConfigError, apply_option_paths, parse_option_path, read_yaml_file
from vsdrake.config import from_dict as _typed
from vsdrake.plain import to_plain
from vsdrake.resources import data_dir
from vsdrake.sweeps.targets import Target, get_target

__all__ = [
    "GridSpec",
    "NormalSpec",
    "ParameterSpec",
    "StudySpec",
    "Criterion",
    "CurveSpec",
    "TableSpec",
    "RangeSpec",
    "ReportSpec",
    "SweepFile",
    "SweepError",
    "Task",
    "load_sweep",
    "sweep_from_dict",
    "expand",
    "task_hash",
    "check_python_target",
    "check_timeout",
    "MAX_TASK_TIMEOUT_S",
    "ALLOW_PYTHON_ENV",
    "SHIPPED_SWEEPS_DIR",
]

SHIPPED_SWEEPS_DIR = data_dir("sweeps")

_KINDS = ("values", "grid", "uniform", "loguniform", "normal", "choice")
_RANDOM_KINDS = ("uniform", "loguniform", "normal", "choice")
#: The most tasks one sweep may expand to (and so the most points of one axis and the largest ``samples``):
#: counted from the axis lengths before any axis or task is built.
_MAX_TASKS = 1_000_000
#: The longest per-task timeout a sweep may set (``task_timeout_s``, ``--task-timeout``), in seconds: one day.
MAX_TASK_TIMEOUT_S = 86_400.0


class SweepError(ConfigError):
    """A sweep cannot be loaded, expanded or run as asked."""


def check_timeout(name: str, seconds, maximum: float) -> float:
    """``seconds`` as a float if it is a number in (0, maximum]; else SweepError naming ``name`` and the bounds."""
    try:
        value = float(seconds)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(seconds, bool) or not (math.isfinite(value) and 0 < value <= maximum):
        raise SweepError(f"{name} must be a number of seconds > 0 and <= {maximum:g}; got {seconds!r}")
    return value


# -- schema ----------------------------------------------------------------------------------
@dataclass
class GridSpec:
    """Inclusive grid from ``start`` to ``stop``: ``num`` points, or a ``step``; ``log`` for geometric."""

    start: float
    stop: float
    num: int | None = None
    step: float | None = None
    log: bool = False

    def __post_init__(self):
        if (self.num is None) == (self.step is None):
            raise ConfigError("give exactly one of num and step")
        if not (math.isfinite(self.start) and math.isfinite(self.stop)):
            raise ConfigError(f"start and stop must be finite; got {self.start}, {self.stop}")
        if self.num is not None and self.num < 1:
            raise ConfigError(f"empty grid: num must be >= 1; got {self.num}")
        if self.step is not None:
            if not (math.isfinite(self.step) and self.step != 0):
                raise ConfigError(f"step must be a finite nonzero number; got {self.step}")
            if self.log:
                raise ConfigError("a log grid takes num, not step")
            if (self.stop - self.start) * self.step < 0:
                raise ConfigError(f"empty grid: no step of {self.step} leads from {self.start} to {self.stop}")
        if self.log and (self.start <= 0 or self.stop <= 0):
            raise ConfigError(f"a log grid needs start and stop > 0; got {self.start}, {self.stop}")
        n = self.count()
        if n > _MAX_TASKS:
            what = f"num = {self.num}" if self.num is not None else f"step {self.step} from {self.start} to {self.stop}"
            raise ConfigError(f"{what} makes a grid of {n} points, more than the limit of {_MAX_TASKS} tasks")

    def count(self) -> int:
        """The number of points, from num or step alone (nothing is allocated)."""
        if self.num is not None:
            return int(self.num)
        span = (self.stop - self.start) / self.step
        if not math.isfinite(span):  # pragma: no cover - finite start, stop and a nonzero step
            return _MAX_TASKS + 1
        return int(math.floor(span + 1e-9)) + 1

    def points(self) -> list[float]:
        n = self.count()
        if self.num is not None:
            f = np.geomspace if self.log else np.linspace
            pts = f(self.start, self.stop, n) if n > 1 else np.array([self.start])
        else:
            pts = self.start + self.step * np.arange(n)
        # 12 decimals: 0.6000000000000001 -> 0.6 (the values land in table columns and task hashes)
        return [float(np.round(p, 12)) for p in pts]


@dataclass
class NormalSpec:
    """Normal distribution, truncated to [low, high] by redrawing."""

    mean: float
    std: float
    low: float | None = None
    high: float | None = None

    def __post_init__(self):
        if not (math.isfinite(self.std) and self.std >= 0):
            raise ConfigError(f"std must be >= 0; got {self.std}")
        if self.low is not None and self.high is not None and self.low >= self.high:
            raise ConfigError(f"low must be < high; got {self.low}, {self.high}")


@dataclass
class ParameterSpec:
    """One varied parameter: exactly one of values, grid, uniform, loguniform, normal, choice."""

    values: list[Any] | None = None
    grid: GridSpec | None = None
    uniform: tuple[float, float] | None = None
    loguniform: tuple[float, float] | None = None
    normal: NormalSpec | None = None
    choice: list[Any] | None = None
    times: list[float] | None = None

    def __post_init__(self):
        given = [k for k in _KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise ConfigError(f"give exactly one of {list(_KINDS)}; got {given or 'none'}")
        if self.values is not None and len(self.values) == 0:
            raise ConfigError("empty grid: values is an empty list")
        if self.choice is not None and len(self.choice) == 0:
            raise ConfigError("choice is an empty list")
        for kind in ("uniform", "loguniform"):
            lim = getattr(self, kind)
            if lim is not None:
                if not (lim[0] < lim[1]):
                    raise ConfigError(f"{kind} needs low < high; got {list(lim)}")
                if kind == "loguniform" and lim[0] <= 0:
                    raise ConfigError(f"loguniform needs low > 0; got {list(lim)}")
        if self.times is not None and len(self.times) == 0:
            raise ConfigError("times is an empty list")

    @property
    def kind(self) -> str:
        return next(k for k in _KINDS if getattr(self, k) is not None)

    @property
    def is_random(self) -> bool:
        return self.kind in _RANDOM_KINDS

    def count(self) -> int:
        """Length of this parameter's axis (1 for a random parameter: it is drawn per sample)."""
        if self.values is not None:
            return len(self.values)
        return self.grid.count() if self.grid is not None else 1

    def axis_values(self) -> list:
        return list(self.values) if self.values is not None else self.grid.points()

    def draw(self, rng: np.random.Generator):
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        if self.loguniform is not None:
            lo, hi = np.log(self.loguniform)
            return float(np.exp(rng.uniform(lo, hi)))
        if self.choice is not None:
            return copy.deepcopy(self.choice[int(rng.integers(len(self.choice)))])
        n = self.normal
        for _ in range(10_000):
            x = float(rng.normal(n.mean, n.std))
            if (n.low is None or x >= n.low) and (n.high is None or x <= n.high):
                return x
        raise ConfigError(f"normal(mean={n.mean}, std={n.std}) almost never falls in [{n.low}, {n.high}]")


@dataclass
class StudySpec:
    """A block of parameters; unset fields take the sweep's top-level value."""

    name: str
    parameters: dict[str, ParameterSpec] = field(default_factory=dict)
    base: dict[str, Any] = field(default_factory=dict)
    scenario: str | None = None
    combine: str | None = None
    samples: int | None = None
    metrics: list[str] | None = None
    description: str = ""


@dataclass
class Criterion:
    """A run succeeds on ``metric`` when it is <= max, >= min and == equals (those given)."""

    metric: str
    max: float | None = None
    min: float | None = None
    equals: Any = None

    def __post_init__(self):
        if self.max is None and self.min is None and self.equals is None:
            raise ConfigError(f"criterion on {self.metric!r}: give max, min or equals")


@dataclass
class CurveSpec:
    """Metric ``y`` against parameter ``x`` (one curve per value of ``group``), per study."""

    x: str
    y: str
    group: str | None = None
    study: str | None = None
    logy: bool = False
    title: str = ""
    hline: float | None = None


@dataclass
class TableSpec:
    """A rows x columns table of ``value``: "success_rate", or a metric (its mean), per study."""

    rows: str
    columns: str | None = None
    value: str = "success_rate"
    study: str | None = None
    title: str = ""


@dataclass
class RangeSpec:
    """The range of ``parameter`` around ``nominal`` over which every run succeeds (e.g. the 1% range)."""

    parameter: str
    nominal: float | None = None
    study: str | None = None
    title: str = ""


@dataclass
class ReportSpec:
    """What ``vsdrake report`` shows beyond the status summary and per-parameter statistics."""

    success: list[Criterion] = field(default_factory=list)
    curves: list[CurveSpec] = field(default_factory=list)
    tables: list[TableSpec] = field(default_factory=list)
    ranges: list[RangeSpec] = field(default_factory=list)
    columns: list[str] = field(default_factory=list)  # extra metrics tabulated per parameter value


@dataclass
class SweepFile:
    """Typed contents of a sweep YAML file (``sweeps/*.yaml``, docs/sweeps.md)."""

    scenario: str
    name: str = ""
    description: str = ""
    seed: int = 0
    common_random_numbers: bool = True
    base: dict[str, Any] = field(default_factory=dict)
    parameters: dict[str, ParameterSpec] | None = None
    studies: list[StudySpec] | None = None
    combine: str = "product"
    samples: int = 1
    metrics: list[str] | None = None
    retries: int = 2
    task_timeout_s: float | None = None
    report: ReportSpec = field(default_factory=ReportSpec)

    def __post_init__(self):
        if self.parameters is not None and self.studies is not None:
            raise ConfigError("give parameters or studies, not both")
        if self.studies is not None:
            if not self.studies:
                raise ConfigError("studies is an empty list")
            names = [s.name for s in self.studies]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ConfigError(f"duplicate study name(s) {dup}")
        if self.retries < 0:
            raise ConfigError(f"retries must be >= 0; got {self.retries}")
        if self.task_timeout_s is not None:
            check_timeout("task_timeout_s", self.task_timeout_s, MAX_TASK_TIMEOUT_S)
        if not 1 <= self.samples <= _MAX_TASKS:
            raise ConfigError(f"samples must be between 1 and {_MAX_TASKS} (the task limit); got {self.samples}")
        for study in self.studies or []:
            if study.samples is not None and not 1 <= study.samples <= _MAX_TASKS:
                raise ConfigError(
                    f"study {study.name!r}: samples must be between 1 and {_MAX_TASKS} (the task limit); "
                    f"got {study.samples}"
                )
        if self.metrics is not None and not self.metrics:
            raise ConfigError("metrics is an empty list (omit it to keep every scalar metric)")

    def all_studies(self) -> list[StudySpec]:
        if self.studies is not None:
            return self.studies
        return [StudySpec(name="main", parameters=dict(self.parameters or {}))]


# -- tasks -----------------------------------------------------------------------------------
@dataclass
class Task:
    """One run: the scenario, its complete keyword overrides and what to keep.

    ``params`` are the swept values as tabulated (x for a ``times`` parameter); ``kwargs``
    are the plain overrides the scenario's run() gets; ``key`` hashes scenario, kwargs,
    metrics and code version.
    """

    key: str
    scenario: str
    kwargs: dict
    params: dict
    metrics: list[str] | None
    sample: int
    seed: int | None
    studies: list[str]

    def payload(self, code_version: str) -> dict:
        return {
            "key": self.key,
            "scenario": self.scenario,
            "kwargs": self.kwargs,
            "params": self.params,
            "metrics": self.metrics,
            "sample": self.sample,
            "seed": self.seed,
            "code_version": code_version,
        }


def canonical_json(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _stable_int(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def task_hash(scenario: str, kwargs: dict, metrics, code_version: str) -> str:
    """24 hex digits of SHA-256 over the task's scenario, plain kwargs, kept metrics and code version."""
    text = canonical_json({"scenario": scenario, "kwargs": kwargs, "metrics": metrics, "code": code_version})
    return hashlib.sha256(text.encode()).hexdigest()[:24]


#: A parameter name is an option path (:func:`vsdrake.config.parse_option_path`, shared with ``vsdrake run --set``).
parse_path = parse_option_path


def _apply(target: Target, kwargs: dict, params: dict, specs: dict, where: str) -> dict:
    """Plain kwargs with the swept ``params`` applied onto ``kwargs`` (:func:`vsdrake.config.apply_option_paths`)."""
    values = {}
    for path, x in params.items():
        spec = specs.get(path)
        value = x
        if spec is not None and spec.times is not None:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ConfigError(f"{where}: {path} has times, so its values must be numbers; got {x!r}")
            value = [float(np.round(x * t, 12)) for t in spec.times]
        values[path] = value
    return apply_option_paths(kwargs, values, target.default, lambda path: f"{where}: {path}")


def _draw_seed(entropy: list[int]) -> int:
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] & 0x7FFFFFFF)


def _study_count(sweep: SweepFile, study: StudySpec, where: str) -> int:
    """How many tasks ``study`` expands to (before deduplication), from the axis lengths alone."""
    combine = study.combine or sweep.combine
    samples = sweep.samples if study.samples is None else study.samples
    if combine not in ("product", "zip"):
        raise SweepError(f"{where}: combine must be 'product' or 'zip'; got {combine!r}")
    if not 1 <= samples <= _MAX_TASKS:
        raise SweepError(f"{where}: samples must be between 1 and {_MAX_TASKS} (the task limit); got {samples}")
    lengths = {p: s.count() for p, s in study.parameters.items() if not s.is_random}
    if combine == "zip" and lengths:
        if len(set(lengths.values())) > 1:
            raise SweepError(f"{where}: combine: zip needs equally long axes; got {lengths}")
        points = next(iter(lengths.values()))
    else:
        points = math.prod(lengths.values())  # Python ints: a 10^6 x 10^6 x 10^6 grid is a number, not an array
    return points * samples


def expand(sweep: SweepFile, code_version: str | None = None, studies: list[str] | None = None) -> list[Task]:
    """All tasks of ``sweep`` (deduplicated by key), validated without simulating.

    ``code_version`` (default: each target's :meth:`~vsdrake.sweeps.targets.Target.code_version`)
    goes into every task key.

    Raises
    ------
    SweepError
        Unknown scenario, parameter or study name, an empty grid, mismatched zip lengths,
        a configuration the scenario rejects, samples > 1 of a deterministic run, or more than
        ``_MAX_TASKS`` tasks (counted from the axis lengths before anything is built).
    """
    chosen = sweep.all_studies()
    if studies:
        names = [s.name for s in chosen]
        unknown = sorted(set(studies) - set(names))
        if unknown:
            raise SweepError(f"unknown study name(s) {unknown}; the sweep has {names}")
        chosen = [s for s in chosen if s.name in studies]
    # count first: a grid too large to hold is refused before any axis or task is built
    counts = {}
    for study in chosen:
        where = f"study {study.name!r}" if sweep.studies is not None else "parameters"
        counts[where] = _study_count(sweep, study, where)
    total = sum(counts.values())
    if total > _MAX_TASKS:
        detail = ", ".join(f"{w}: {n}" for w, n in counts.items())
        raise SweepError(
            f"the sweep expands to {total} tasks ({detail}), more than the limit of {_MAX_TASKS}; "
            "use fewer grid points, samples or studies (or split the sweep)"
        )
    tasks: dict[str, Task] = {}
    for study in chosen:
        where = f"study {study.name!r}" if sweep.studies is not None else "parameters"
        scenario = study.scenario or sweep.scenario
        target = get_target(scenario)
        version = code_version or target.code_version()
        combine = study.combine or sweep.combine
        samples = sweep.samples if study.samples is None else study.samples
        metrics = study.metrics if study.metrics is not None else sweep.metrics
        base = {**sweep.base, **study.base}
        try:
            target.check_names(base, f"{where}: base")
            target.check_names([parse_path(p)[0] for p in study.parameters], where)
        except ConfigError as e:
            raise SweepError(str(e)) from None
        specs = study.parameters
        axes = [(p, s.axis_values()) for p, s in specs.items() if not s.is_random]
        randoms = [(p, s) for p, s in specs.items() if s.is_random]
        user_seeded = target.seed_option is not None and (
            target.seed_option in base or any(parse_path(p)[0] == target.seed_option for p in specs)
        )
        inject_seed = target.seed_option is not None and not user_seeded
        if samples > 1 and not randoms and not inject_seed:
            raise SweepError(
                f"{where}: samples = {samples} would repeat one deterministic run per point: "
                f"{scenario} has no seed option of its own here and the study has no random parameter"
            )
        if combine == "zip" and axes:
            points = zip(*[v for _, v in axes])  # equally long: _study_count checked
        else:
            points = itertools.product(*[v for _, v in axes])
        for point in points:
            axis_params = {p: to_plain(v) for (p, _), v in zip(axes, point)}
            point_entropy = [] if sweep.common_random_numbers else [_stable_int(canonical_json(axis_params))]
            for k in range(samples):
                params = dict(axis_params)
                for p, spec in randoms:
                    rng = np.random.default_rng(np.random.SeedSequence([sweep.seed, _stable_int(p), *point_entropy, k]))
                    params[p] = to_plain(spec.draw(rng))
                if not sweep.common_random_numbers and randoms:
                    entropy = [sweep.seed, _stable_int(canonical_json(params)), k]
                else:
                    entropy = [sweep.seed, *point_entropy, k]
                seed = _draw_seed(entropy) if inject_seed else None
                label = f"{where}, point {canonical_json(params)}"
                try:
                    kwargs = _apply(target, to_plain(base), params, specs, label)
                    if seed is not None:
                        kwargs[target.seed_option] = seed
                    target.check(kwargs, label)
                    kwargs = to_plain(target.convert(kwargs))
                except ConfigError as e:
                    raise SweepError(str(e)) from None
                if seed is None and target.seed_option is not None:
                    seed = kwargs.get(target.seed_option)
                for p in params:  # tabulate an option as the scenario gets it (1 -> 1.0 for a float option)
                    if p in kwargs and specs[p].times is None:
                        params[p] = kwargs[p]
                key = task_hash(scenario, kwargs, metrics, version)
                if key in tasks:
                    if study.name not in tasks[key].studies:
                        tasks[key].studies.append(study.name)
                    continue
                tasks[key] = Task(
                    key=key,
                    scenario=scenario,
                    kwargs=kwargs,
                    params=params,
                    metrics=metrics,
                    sample=k,
                    seed=seed,
                    studies=[study.name],
                )
    return list(tasks.values())


# -- loading ---------------------------------------------------------------------------------
#: Comma-separated module names whose functions a sweep file may name as ``python:module:function``.
ALLOW_PYTHON_ENV = "VSDRAKE_ALLOW_PYTHON"

_MODULE_RE = re.compile(r"^[A-Za-z_]\w*(\.[A-Za-z_]\w*)*$")
_FUNCTION_RE = re.compile(r"^[A-Za-z_]\w*$")


def check_python_target(scenario, allow_python: bool = False) -> None:
    """Refuse ``python:module:function`` unless allowed, before the module is imported.

    A python target runs whatever that function does with the sweep file's parameters (and importing the module
    already runs its code): a sweep file naming one is code. It is allowed by ``allow_python`` (``vsdrake sweep
    --allow-python``) or by listing the module in :data:`ALLOW_PYTHON_ENV`. Registered scenarios need neither.
    """
    if not (isinstance(scenario, str) and scenario.startswith("python:")):
        return
    parts = scenario.split(":")
    if len(parts) != 3 or not _MODULE_RE.match(parts[1]) or not _FUNCTION_RE.match(parts[2]):
        raise SweepError(
            f"scenario {scenario!r}: expected python:package.module:function (a dotted module name and a function name)"
        )
    module = parts[1]
    if allow_python:
        return
    allowed = {m.strip() for m in os.environ.get(ALLOW_PYTHON_ENV, "").split(",") if m.strip()}
    if module in allowed:
        return
    raise SweepError(
        f"scenario {scenario!r} is code execution: a python: target imports module {module!r} and calls "
        f"{parts[2]!r} with the sweep file's parameters, so it runs whatever that code does; it is refused unless "
        f"allowed: pass --allow-python (allow_python=True from Python) or list the module in {ALLOW_PYTHON_ENV} "
        f"(comma-separated module names, e.g. {ALLOW_PYTHON_ENV}={module}); registered scenarios need neither"
    )


def normalise_name(data: dict) -> dict:
    """Shorthand: a parameter given as a bare list is ``{values: [...]}``."""
    data = copy.deepcopy(data)

    def fix(params):
        if isinstance(params, dict):
            return {k: ({"values": v} if isinstance(v, list) else v) for k, v in params.items()}
        return params

    if "parameters" in data:
        data["parameters"] = fix(data["parameters"])
    if isinstance(data.get("studies"), list):
        for s in data["studies"]:
            if isinstance(s, dict) and "parameters" in s:
                s["parameters"] = fix(s["parameters"])
    return data


def sweep_from_dict(data: dict, name: str = "sweep", *, allow_python: bool = False) -> SweepFile:
    """Validate a sweep mapping (as read from YAML) into a :class:`SweepFile`.

    A ``python:module:function`` scenario is refused (before its module is imported) unless ``allow_python``
    or :data:`ALLOW_PYTHON_ENV` allows it (:func:`check_python_target`).
    """
    if not isinstance(data, dict):
        raise SweepError(f"a sweep file is a mapping; got {type(data).__name__}")
    try:
        sweep = _typed(SweepFile, normalise_name(data))
    except ConfigError as e:
        raise SweepError(str(e)) from None
    if not sweep.name:
        sweep.name = name
    if not re.match(r"^[\w.-]+$", sweep.name):
        raise SweepError(f"name {sweep.name!r} may only use letters, digits, '_', '.' and '-'")
    for scenario in [sweep.scenario, *(s.scenario for s in sweep.studies or [])]:
        check_python_target(scenario, allow_python)
    try:
        get_target(sweep.scenario)
        for s in sweep.studies or []:
            if s.scenario is not None:
                get_target(s.scenario)
    except ConfigError as e:
        raise SweepError(str(e)) from None
    return sweep


def load_sweep(path, *, allow_python: bool = False) -> SweepFile:
    """Load and validate sweep file ``path`` (the sweep's name defaults to the file's stem).

    ``allow_python``: accept ``python:module:function`` scenarios (code execution; :func:`check_python_target`).
    """
    path = Path(path)
    try:
        data = read_yaml_file(path, "sweep file")
    except ConfigError as e:
        raise SweepError(str(e)) from None
    try:
        return sweep_from_dict(data if data is not None else {}, name=path.stem, allow_python=allow_python)
    except ConfigError as e:
        raise SweepError(f"{path}: {e}") from None
