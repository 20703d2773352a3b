"""The scenario protocol: a named run with a typed config, its claims as data, and its :class:`Result`.

Every runnable scenario (``vsdrake list``) is a :class:`Scenario`: a ``name``, a ``description``, a typed
``Config`` dataclass, the dissertation's claim(s) as :class:`Claim` data, and
``run(config, out=None, meshcat=None) -> Result``. Its defaults are a named entry of
``vsdrake/scenarios/catalog.yaml`` (:mod:`vsdrake.scenarios.registry` loads it), and
:meth:`Scenario.configure` is the one place an option is checked: unknown names and wrong types
(:func:`vsdrake.config.from_dict`), then the scenario's own :meth:`Scenario.validate` (which builds the
diagram's parameters without simulating). ``vsdrake run``, ``vsdrake.run``, the sweeps and the headline
all go through it.
"""

from __future__ import annotations

import dataclasses
import operator
import typing
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from vsdrake.config import ConfigError, apply_option_paths, from_dict, parse_option_path
from vsdrake.errors import InvalidArgumentError
from vsdrake.plain import to_plain

__all__ = ["Claim", "Reconstruction", "Result", "Scenario", "judge"]

_OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}

#: Where a claim comes from: the dissertation states it, or it is vsdrake's own goal (e.g. <= 1 mm at the bolt).
CLAIM_SOURCES = ("dissertation", "goal")


@dataclass(frozen=True)
class Claim:
    """A checkable claim: ``metrics[metric] <op> bound``, stated as ``text``.

    ``when``: the options (besides the scenario's defaults) a run must have for the claim to apply, e.g.
    ``{"features": "rendered"}``; a claim without ``when`` applies to the scenario's default run only.
    """

    metric: str
    op: str
    bound: float
    text: str
    when: dict = field(default_factory=dict)
    #: "dissertation": the text states it (``text`` cites where); "goal": vsdrake's own goal, not the text's.
    source: str = "dissertation"

    def __post_init__(self):
        if self.op not in _OPS:
            raise ConfigError(f"claim on {self.metric}: op must be one of {sorted(_OPS)}; got {self.op!r}")
        if self.source not in CLAIM_SOURCES:
            raise ConfigError(
                f"claim on {self.metric}: source must be one of {list(CLAIM_SOURCES)}; got {self.source!r}"
            )

    def holds(self, value) -> bool:
        """The claim holds for ``value`` (None, a failed measurement, never holds)."""
        return value is not None and bool(_OPS[self.op](value, self.bound))


def judge(claims, metrics: dict) -> list[dict]:
    """[{claim, text, value, passed, op, bound, source}] of ``claims`` on ``metrics`` (what ``vsdrake run`` prints)."""
    return [
        {
            "claim": c.metric,
            "text": c.text,
            "value": metrics.get(c.metric),
            "passed": c.holds(metrics.get(c.metric)),
            "op": c.op,
            "bound": c.bound,
            "source": c.source,
        }
        for c in claims
    ]


@dataclass(frozen=True)
class Reconstruction:
    """A choice vsdrake made *to match the text* where the text does not determine it (docs/errata.md ``id``).

    It applies to a run whose configured option values include ``when`` (``{}``: every run of the entry), e.g.
    ``siso-tool-case2``'s L_VT = 1.0 m (S4): a run with ``--set L_VT=1.1`` is not the reconstruction. The run's
    ``metrics.json`` then says ``reconstruction: true`` with each applicable ``reason`` (one line).
    """

    id: str
    reason: str
    when: dict = field(default_factory=dict)

    def __post_init__(self):
        if not (isinstance(self.id, str) and self.id and isinstance(self.reason, str) and self.reason.strip()):
            raise ConfigError(
                f"a reconstruction needs an errata id and a one-line reason; got {self.id!r}, {self.reason!r}"
            )
        if "\n" in self.reason.strip():
            raise ConfigError(f"reconstruction {self.id}: the reason must be one line")

    def applies(self, options: dict) -> bool:
        """True when every ``when`` key has that value in ``options`` (plain values, e.g. a config's)."""
        return all(k in options and to_plain(options[k]) == to_plain(v) for k, v in self.when.items())


@dataclass
class Result:
    """One run: its ``config``, ``metrics`` (``metrics.json``), ``series`` and the directory ``out`` (or None).

    ``series``: {column: array} (``t`` first); a run with sub-runs (``full-sequence``'s stages, the headline's
    rows, a SISO family of responses) has one entry per sub-run instead, e.g. ``series["stage3_tool"]["t"]``.
    ``claims``: the recorded claims judged on this run ({claim, text, value, passed, op, bound}); ``claims_passed``: all
    of them held (None: none is recorded for this run's options).
    """

    name: str
    config: Any = field(repr=False)
    metrics: dict = field(repr=False)
    series: dict = field(default_factory=dict, repr=False)
    out: Path | None = None
    claims: list = field(default_factory=list, repr=False)
    log: str = field(default="", repr=False)
    #: {"t", "q_V", "q_T"} (samples x 6, rad): both robots' joints over the run, for ``--video``; None when the
    #: run moves no robot (camera-search's closed form, a SISO family).
    motion: dict | None = field(default=None, repr=False)

    @property
    def claims_passed(self) -> bool | None:
        return all(c["passed"] for c in self.claims) if self.claims else None

    @property
    def plots(self) -> list[Path]:
        """The PNG plots the run wrote (sorted; none without ``out``)."""
        return sorted(self.out.rglob("*.png")) if self.out is not None else []

    def plot(self, *, width: float = 12.0):
        """A matplotlib figure of the run's plots (one panel per PNG, as written to ``out``)."""
        import matplotlib.image as mpimg
        import matplotlib.pyplot as plt

        paths = self.plots
        if not paths:
            raise InvalidArgumentError(f"{self.name} wrote no plots (out={self.out})")
        images = [mpimg.imread(p) for p in paths]
        heights = [width * im.shape[0] / im.shape[1] for im in images]
        fig, axs = plt.subplots(len(images), 1, figsize=(width, sum(heights)), squeeze=False)
        for ax, im, p in zip(axs[:, 0], images, paths):
            ax.imshow(im)
            ax.set_title(p.relative_to(self.out).as_posix(), fontsize=8)
            ax.axis("off")
        fig.tight_layout()
        return fig


class Scenario(ABC):
    """A runnable scenario. Subclasses set ``Config`` and implement :meth:`run` (and :meth:`validate`).

    Parameters
    ----------
    name, description : str
    defaults : dict
        Option values of this named entry (catalog.yaml), applied over ``Config``'s own defaults.
    claims : sequence of Claim
    dissertation : dict
        The dissertation's statements for this scenario, as text (copied into the run's metrics).
    **data
        The entry's kind-specific keys (``figure``, ``rows``): see :attr:`data_keys`.
    """

    Config: ClassVar[type]
    #: Options only one of which may be set at a time (an override of one drops the defaults' other).
    exclusive: ClassVar[tuple[tuple[str, ...], ...]] = ()
    #: Config fields the entry itself sets (:meth:`fixed_values`), not options.
    fixed: ClassVar[tuple[str, ...]] = ()
    #: Kind-specific catalog keys this kind reads.
    data_keys: ClassVar[tuple[str, ...]] = ()
    #: Its runs fill :attr:`Result.motion` (so ``--video`` can film them).
    films: ClassVar[bool] = False
    #: Its runs can show themselves in Meshcat (``--meshcat``); a SISO model cannot.
    visualises: ClassVar[bool] = True

    def __init__(
        self, name: str, description: str, defaults=None, claims=(), dissertation=None, reconstructions=(), **data
    ):
        self.name = name
        self.description = description
        self.defaults = dict(defaults or {})
        self.claims = tuple(claims)
        self.dissertation = dict(dissertation or {})
        self.reconstructions = tuple(reconstructions)
        unknown = sorted({k for r in self.reconstructions for k in r.when} - set(self.options()))
        if unknown:
            raise ConfigError(f"catalog entry {name}: reconstruction option(s) {unknown} are not options of {name}")
        bad = sorted(set(data) - set(self.data_keys))
        if bad:
            raise ConfigError(f"catalog entry {name}: key(s) {bad} do not apply to {type(self).__name__}")
        self.data = data
        unknown = sorted(set(self.defaults) - set(self.options()))
        if unknown:
            raise ConfigError(f"catalog entry {name}: unknown default(s) {unknown}; valid options: {self.option_names}")

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"

    # -- options ----------------------------------------------------------------------------
    def options(self) -> dict[str, Any]:
        """Option name -> type hint (the ``Config`` fields a run may set)."""
        hints = typing.get_type_hints(self.Config)
        return {f.name: hints[f.name] for f in dataclasses.fields(self.Config) if f.init and f.name not in self.fixed}

    def fixed_values(self) -> dict:
        """Values of the :attr:`fixed` fields (default: ``name`` is the scenario's name)."""
        return {"name": self.name} if "name" in self.fixed else {}

    @property
    def option_names(self) -> list[str]:
        return sorted(self.options())

    def resolve(self, overrides: dict | None = None) -> dict:
        """``overrides`` with their option paths (``plant_camera_robot_scale.L4``, ``d_q_deg[1]``, the sweeps'
        parameter names) set into the options they reach: plain options only, nothing else changed.

        A path's option starts from the override of the whole option if there is one, else from its value in this
        run (:func:`vsdrake.config.apply_option_paths`, the sweeps' resolution); an unknown option is a
        ConfigError listing the valid ones, and what the path reaches is checked by :meth:`configure`.
        """
        overrides = dict(overrides or {})
        paths = {k: v for k, v in overrides.items() if not (isinstance(k, str) and k.isidentifier())}
        if not paths:
            return overrides
        roots = {p: parse_option_path(p, "option path")[0] for p in paths}
        unknown = sorted({r for r in roots.values()} - set(self.options()))
        if unknown:
            given = sorted(p for p, r in roots.items() if r in unknown)
            raise ConfigError(
                f"{self.name}: unknown option(s) {unknown} (in {given}); valid options are {self.option_names}"
            )
        plain = {k: v for k, v in overrides.items() if k not in paths}
        return apply_option_paths(plain, paths, self._current, lambda path: f"{self.name}: {path}")

    def _current(self, name: str, overrides: dict):
        """The plain value option ``name`` has in a run with ``overrides`` (where an option path starts)."""
        return to_plain(getattr(self.configure(overrides), name))

    def merged(self, overrides: dict | None = None) -> dict:
        """The defaults with ``overrides`` applied (an exclusive group's override replaces its default; option
        paths are set into their options first: :meth:`resolve`)."""
        overrides = self.resolve(overrides)
        unknown = sorted(set(overrides) - set(self.options()) - set(self.fixed))
        if unknown:
            raise ConfigError(f"{self.name}: unknown option(s) {unknown}; valid options are {self.option_names}")
        data = dict(self.defaults)
        for group in self.exclusive:
            given = [k for k in group if overrides.get(k) is not None]
            if len(given) > 1:
                raise ConfigError(f"{self.name}: give one of {list(group)}; got {given}")
            if given:
                for k in group:
                    data.pop(k, None)
        fixed = self.fixed_values()
        for key in set(overrides) & set(fixed):  # e.g. a scenario file's own `name:`: fine when it agrees
            if overrides.pop(key) != fixed[key]:
                raise ConfigError(f"{self.name}: {key} is fixed by the catalog entry ({fixed[key]!r}), not an option")
        data.update(overrides)
        data.update(fixed)
        return data

    def configure(self, overrides: dict | None = None):
        """The validated ``Config`` of a run with ``overrides`` (plain option values); nothing is simulated."""
        config = from_dict(self.Config, self.merged(overrides), self.name)
        try:
            self.validate(config)
        except ConfigError:
            raise
        except (ValueError, TypeError, KeyError) as e:  # the diagram parameters' own checks
            raise ConfigError(f"{self.name}: {e}") from e
        return config

    def validate(self, config) -> None:
        """Raise unless ``config`` makes a valid run (the default: the dataclass's own checks suffice)."""

    # -- claims -----------------------------------------------------------------------------
    def given(self, overrides: dict | None) -> dict:
        """The ``overrides`` that differ from this entry's defaults, as plain values."""
        base = to_plain(self.configure())
        return {k: v for k, v in to_plain(self.resolve(overrides)).items() if v is not None and base.get(k) != v}

    def claims_for(self, overrides: dict | None = None) -> list[Claim]:
        """The claims that apply to a run with ``overrides``: those whose ``when`` equals what differs from the defaults."""
        if not self.claims:
            return []
        given = self.given(overrides)
        return [c for c in self.claims if to_plain(c.when) == given]

    def judged(self, metrics: dict) -> dict:
        """The values claims are judged on (default: the metrics; a kind may derive more, e.g. per-point errors)."""
        return metrics

    def judge(self, metrics: dict, overrides: dict | None = None) -> list[dict]:
        """The claims recorded for a run with ``overrides``, judged on its ``metrics``."""
        return judge(self.claims_for(overrides), self.judged(metrics))

    # -- provenance -------------------------------------------------------------------------
    def provenance(self, config) -> dict:
        """``{reconstruction, reconstruction_reason, reconstructions}`` of a run with ``config``: whether a result of
        it was reconstructed to match the text (:class:`Reconstruction`), and why, in one line each."""
        options = to_plain(config) if dataclasses.is_dataclass(config) else dict(config or {})
        found = [r for r in self.reconstructions if r.applies(options)]
        return {
            "reconstruction": bool(found),
            "reconstruction_reason": "; ".join(f"{r.id}: {r.reason}" for r in found) or None,
            "reconstructions": [{"id": r.id, "reason": r.reason} for r in found],
        }

    # -- running ----------------------------------------------------------------------------
    @abstractmethod
    def run(self, config=None, *, out=None, meshcat=None) -> Result:
        """Simulate ``config`` (default: :meth:`configure`'s); write the outputs to ``out`` (None: keep none)."""

    def warm_up(self) -> None:
        """Import and build what every run shares (a sweep's worker calls it once)."""

    def result(self, config, metrics: dict, series: dict, out) -> Result:
        return Result(self.name, config, metrics, series, None if out is None else Path(out))
