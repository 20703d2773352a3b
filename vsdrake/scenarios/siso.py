"""Chapter-5 SISO scenarios: sections 5.4 (Figs. 5.16-5.19) and 5.5 (Figs. 5.20-5.21).

Each scenario simulates a family of step responses, one per damping ratio zeta
and controller variant, writes ``metrics.json``, ``timeseries.csv`` and PNG
plots to ``out`` and returns the metrics::

    from vsdrake.scenarios.siso import run
    metrics = run("siso-visual-case1", out=Path("out/case1"), zetas=[0.5, 1.0])

Visual cases (camera orientation O_z^C = phi + q~_V, from phi (+ d) to the
target 0 deg; F = 2.8 mm, alpha = 120 deg; the captions of Figs. 5.16-5.19). Section 3.7's
view bounds (eqs. 3.175-3.179) are derived for the ZED 2's alpha = 86.09 deg, |phi| <= 43.045 deg
(eq. 3.178), which case 2 violates; the cases check |phi| <= alpha/2 with their own alpha
(``--set alpha_deg=86.09`` gives section 3.7's camera; docs/errata.md S13):

========  =======  =========  ===========
case      phi      d_qV       figure
========  =======  =========  ===========
case1     20 deg   0 deg      Fig. 5.16
case2     60 deg   0 deg      Fig. 5.17 (phi = alpha/2)
case3     20 deg   5 deg      Fig. 5.18
case4     20 deg   -30 deg    Fig. 5.19
========  =======  =========  ===========

Tool cases (tool angle q~_T from q_T0 = 0 (+ d) to q_T-bar = 50 deg; the
plotted output X~_I1^V = L_VT - L_t cos q~_T):

* ``siso-tool-case1``: q_V-bar = -5 deg, d = -10 deg, L_VT = 4.2 m, L_t = 0.135 m
  (Fig. 5.20). The tool is in view for every q_T (bearing -6.8 ... -3.2 deg).
* ``siso-tool-case2``: q_V-bar = -65 deg, d = 15 deg (Fig. 5.21). With
  L_VT = 4.2 m the tool would never be in view (docs/errata.md S2). The text's
  view interval q_T in [35.21 deg, 134.79 deg] is reproduced exactly by
  L_t / L_VT = 0.135, i.e. L_VT = 1.0 m with L_t = 0.135 m (the bearing
  atan Q(q_T) - 65 deg reaches -60 deg at 35.21 and 134.79 deg), so this
  scenario uses L_VT = 1.0 m: the tool starts out of view (q~_T = 15 deg),
  enters at q~_T = 35.21 deg and the estimator/bumpless switch hand over.

The target q_T-bar = 50 deg is stated for case 2 only; case 1 uses it too.

Metrics (``metrics.json``): per run ``runs[method][zeta]`` with the 2 %
settling time, overshoot and undershoot (% of the step from the initial to the
target output), steady-state error, ``stable`` (finite, bounded, not
terminated by the divergence monitor), ``converged`` and more; the top-level
``settling_time_s``, ``overshoot_pct`` and ``steady_state_error`` are the worst
over the family and ``stable`` is true only if every run is; ``wall_time_s``
and ``sim_time_s`` are summed over the runs.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.diagrams.siso import SisoToolConfig, SisoVisualConfig
from vsdrake.errors import InvalidArgumentError
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.output import save_figure, write_metrics, write_timeseries
from vsdrake.scenarios.registry import get_scenario, scenarios_of
from vsdrake.scenarios.siso_plots import plot_family, plot_switch
from vsdrake.scenarios.siso_response import SisoResponse, response_metrics, simulate_response

__all__ = [
    "SisoVisualRun",
    "SisoToolRun",
    "family_metrics",
    "scenario_config",
    "siso_configs",
    "run",
]


class _SisoRun(Scenario):
    """A chapter-5 SISO case: a family of step responses (one per zeta and method) of its loop."""

    fixed = ("name", "description", "figure")
    data_keys = ("figure",)

    def fixed_values(self) -> dict:
        return {"name": self.name, "description": self.description, "figure": self.data.get("figure", "")}

    visualises = False

    def run(self, config=None, *, out=None, meshcat=None):
        if meshcat is not None:
            raise ConfigError(f"{self.name} has no Meshcat visualisation (a SISO model); drop --meshcat")
        config = self.configure() if config is None else config
        metrics, responses = family_metrics(config)
        metrics.update(self.provenance(config))
        series = {f"{r.method}/zeta={r.zeta:g}": {"t": r.t, **_columns(r)} for r in responses}
        if out is not None:
            _write(Path(out), config, metrics, responses)
        return self.result(config, metrics, series, out)


class SisoVisualRun(_SisoRun):
    """The ``siso-visual`` kind: section 5.4's camera-on-robot loop (:class:`SisoVisualConfig`)."""

    Config = SisoVisualConfig


class SisoToolRun(_SisoRun):
    """The ``siso-tool`` kind: section 5.5's camera-and-tool loop with feature estimation (:class:`SisoToolConfig`)."""

    Config = SisoToolConfig


def siso_configs() -> dict[str, SisoVisualConfig | SisoToolConfig]:
    """Every registered SISO case's config (its catalog defaults), by name."""
    return {name: s.configure() for name, s in scenarios_of(_SisoRun).items()}


def scenario_config(name: str, **overrides) -> SisoVisualConfig | SisoToolConfig:
    """The config of SISO case ``name`` with field ``overrides`` (validated)."""
    scenario = get_scenario(name)
    if not isinstance(scenario, _SisoRun):
        raise InvalidArgumentError(f"{name} is not a SISO scenario; valid names: {', '.join(siso_configs())}")
    return scenario.configure(overrides)


# ----------------------------------------------------------------------------- run


def family_metrics(cfg) -> tuple[dict, list[SisoResponse]]:
    """Simulate ``cfg``'s family (every method x zeta) and return (metrics, responses).

    ``cfg``'s own checks (its ``__post_init__``) have refused unknown methods and zetas <= 0."""
    methods, zetas = list(cfg.methods), list(cfg.zetas)
    responses = [simulate_response(cfg, m, z) for m in methods for z in zetas]
    runs: dict = {}
    for r in responses:
        runs.setdefault(r.method, {})[f"{r.zeta:g}"] = response_metrics(r)
    flat = [m for per in runs.values() for m in per.values()]
    metrics = {
        "scenario": cfg.name,
        "description": cfg.description,
        "figure": cfg.figure,
        "output": cfg.output_name,
        "config": dataclasses.asdict(cfg),
        "methods": methods,
        "zetas": zetas,
        "settling_time_s": max(m["settling_time_s"] for m in flat),
        "overshoot_pct": max(m["overshoot_pct"] for m in flat if np.isfinite(m["overshoot_pct"]))
        if any(np.isfinite(m["overshoot_pct"]) for m in flat)
        else math.nan,
        "steady_state_error": max(m["steady_state_error"] for m in flat if np.isfinite(m["steady_state_error"]))
        if any(np.isfinite(m["steady_state_error"]) for m in flat)
        else math.nan,
        "stable": all(m["stable"] for m in flat),
        "wall_time_s": sum(r.wall_time_s for r in responses),
        "sim_time_s": sum(r.sim_time_s for r in responses),
        "aggregate": "settling_time_s, overshoot_pct and steady_state_error are the worst over runs; "
        "stable is true only if every run is; times are summed over runs",
        "fastest": {m: min(per.items(), key=lambda kv: kv[1]["settling_time_s"])[0] for m, per in runs.items()},
        "runs": runs,
    }
    if isinstance(cfg, SisoToolConfig):
        metrics["view_interval_deg"] = cfg.view_interval_deg()
    return metrics, responses


def _columns(r: SisoResponse) -> dict:
    cols = {
        "y_deg": r.y,
        "image_feature": r.signals["feedback.image_features"],
        "q_feedback": r.signals["outer_controller.q_feedback"],
    }
    if "switch.active_source" in r.signals:
        cols["X_VI_m"] = r.signals["camera_and_tool.p_VI"][:, 0]
        cols["active_source"] = r.signals["switch.active_source"]
    return cols


def _write(out: Path, cfg, metrics: dict, responses: list[SisoResponse]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_metrics(out, metrics)
    cols = {f"{r.method}/zeta={r.zeta:g}/{k}": v for r in responses for k, v in _columns(r).items()}
    write_timeseries(out, responses[0].t, cols)
    zetas = list(cfg.zetas)
    t_max = min(float(responses[0].t[-1]), 4.0)
    save_figure(out, plot_family(cfg, responses, t_max=t_max), "responses.png")
    if isinstance(cfg, SisoToolConfig):
        save_figure(out, plot_family(cfg, responses, what="X", t_max=t_max), "responses_X.png")
        for r in responses:
            if r.switch_events and r.zeta == (1.0 if 1.0 in zetas else zetas[0]):
                save_figure(out, plot_switch(cfg, r, t_max=min(t_max, 1.0)), f"switch_{r.method}.png")


def run(name: str, *, out=None, zetas=None, method: str | None = None, duration: float | None = None) -> dict:
    """Run SISO case ``name`` (optionally other ``zetas``, one ``method``, a ``duration``); return its metrics."""
    options = {"zetas": zetas, "methods": None if method is None else [method], "duration": duration}
    scenario = get_scenario(name)
    config = scenario_config(name, **{k: v for k, v in options.items() if v is not None})
    return scenario.run(config, out=out).metrics
