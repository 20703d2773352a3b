"""Chapter-5 SISO scenarios: sections 5.4 (Figs. 5.16-5.19) and 5.5 (Figs. 5.20-5.21).

Each scenario simulates a family of step responses, one per damping ratio zeta
and controller variant, writes ``metrics.json``, ``timeseries.csv`` and PNG
plots to ``out`` and returns the metrics::

    from vsdrake.scenarios.siso import run
    metrics = run("siso-visual-case1", out=Path("out/case1"), zetas=[0.5, 1.0])

Visual cases (camera orientation O_z^C = phi + q~_V, from phi (+ d) to the
target 0 deg; F = 2.8 mm, alpha = 120 deg; the captions of Figs. 5.16-5.19):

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
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.control.metrics import is_stable, step_metrics
from vsdrake.control.youla import ParameterRangeError
from vsdrake.diagrams.siso import METHODS, SisoToolConfig, SisoVisualConfig, build_siso_tool, build_siso_visual
from vsdrake.errors import InvalidArgumentError
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.output import save_figure, write_metrics, write_timeseries
from vsdrake.scenarios.registry import get_scenario, scenarios_of

__all__ = [
    "SisoVisualRun",
    "SisoToolRun",
    "SisoResponse",
    "family_metrics",
    "scenario_config",
    "siso_configs",
    "simulate_response",
    "run",
]


class _SisoRun(Scenario):
    """A chapter-5 SISO case: a family of step responses (one per zeta and method) of its loop."""

    fixed = ("name", "description", "figure")
    data_keys = ("figure",)

    def fixed_values(self) -> dict:
        return {"name": self.name, "description": self.description, "figure": self.data.get("figure", "")}

    def run(self, config=None, *, out=None, meshcat=None):
        if meshcat is not None:
            raise ConfigError(f"{self.name} has no Meshcat visualisation (a SISO model); drop --meshcat")
        config = self.configure() if config is None else config
        metrics, responses = family_metrics(config)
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


# ----------------------------------------------------------------------------- simulation


@dataclass
class SisoResponse:
    """One simulated response on a uniform time grid (NaN after an early termination).

    ``signals`` maps exported port names of the diagram to arrays of shape (len(t),)
    (or (len(t), n)). ``y`` is the figure's output in degrees (O_z^C or q~_T),
    ``y_initial``/``y_final`` its initial value and target.
    """

    config_name: str
    method: str
    zeta: float
    t: np.ndarray
    y: np.ndarray
    y_initial: float
    y_final: float
    signals: dict
    terminated: str | None
    wall_time_s: float
    sim_time_s: float
    switch_events: list = field(default_factory=list)
    fl_disturbance: str = "measured"


_LOGGED = {
    "visual": [
        "camera.bearing",
        "camera.image_features",
        "camera.view_margin",
        "inner_loop.q",
        "disturbed_joint.q",
        "outer_controller.q_feedback",
        "feedback.image_features",
    ],
    "tool": [
        "camera_and_tool.bearing",
        "camera_and_tool.image_features",
        "camera_and_tool.view_margin",
        "camera_and_tool.p_VI",
        "inner_loop.q",
        "disturbed_joint.q",
        "outer_controller.q_feedback",
        "feedback.image_features",
        "switch.active_source",
        "switch.transfer_offset",
        "estimator.estimated_features",
    ],
}

#: The divergence monitor stops a run when the point is (almost) behind the camera,
DIVERGENCE_BEARING_DEG = 89.0
#: or the outer loop commands an absurd joint reference (the legitimate runs stay below 3 rad).
DIVERGENCE_Q_FEEDBACK_RAD = 1e3


def simulate_response(
    config,
    method: str,
    zeta: float,
    *,
    duration: float | None = None,
    log_period: float = 1e-3,
    accuracy: float = 1e-7,
    fl_disturbance: str | None = None,
) -> SisoResponse:
    """Build the diagram for (config, method, zeta), simulate it, and return the logged response.

    The run is stopped early (``terminated`` says why) if the bearing of the
    observed point exceeds 89 deg (the point goes behind the camera: the
    SISO model is meaningless there, and tan diverges), if |q_feedback|
    exceeds 1000 rad, if the tool angle reaches the fold of eq. 3.187
    (|q~_T| = acos(L_t/L_VT), where dv/dq_T = 0), or if the integrator fails.
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, EventStatus
    from pydrake.systems.primitives import LogVectorOutput

    tool = isinstance(config, SisoToolConfig)
    duration = float(config.duration if duration is None else duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ParameterRangeError(f"duration must be > 0 s; got {duration!r}")
    wall0 = time.perf_counter()
    build = build_siso_tool if tool else build_siso_visual
    siso = build(config, method=method, zeta=zeta, fl_disturbance=fl_disturbance)
    builder = DiagramBuilder()
    builder.AddNamedSystem("siso", siso)
    names = [n for n in _LOGGED["tool" if tool else "visual"]]
    names += [n for n in ("feedforward.q_ff", "nonlinear_interface.disturbance_estimate") if siso.HasOutputPort(n)]
    loggers = {n: LogVectorOutput(siso.GetOutputPort(n), builder, log_period) for n in names}
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    ctx.SetAccuracy(accuracy)  # witness isolation (bumpless switch)
    integ = sim.get_mutable_integrator()
    integ.set_target_accuracy(accuracy)
    integ.set_maximum_step_size(log_period)
    siso_ctx = siso.GetMyContextFromRoot(ctx)
    bearing_port = siso.GetOutputPort("camera_and_tool.bearing" if tool else "camera.bearing")
    joint_port = siso.GetOutputPort("disturbed_joint.q")
    qfb_port = siso.GetOutputPort("outer_controller.q_feedback")
    fold = math.acos(config.L_t / config.L_VT) if tool else math.inf
    reason = []

    def monitor(root_context):
        b = float(bearing_port.Eval(siso_ctx)[0])
        if not np.isfinite(b) or abs(b) >= math.radians(DIVERGENCE_BEARING_DEG):
            reason.append(
                f"diverged at t = {root_context.get_time():.4f} s: |bearing| = "
                f"{abs(math.degrees(b)):.2f} deg >= {DIVERGENCE_BEARING_DEG} deg"
            )
            return EventStatus.ReachedTermination(diagram, reason[-1])
        u = float(qfb_port.Eval(siso_ctx)[0])
        if not np.isfinite(u) or abs(u) > DIVERGENCE_Q_FEEDBACK_RAD:
            reason.append(
                f"diverged at t = {root_context.get_time():.4f} s: the outer loop commands "
                f"|q_feedback| = {abs(u):.3g} rad > {DIVERGENCE_Q_FEEDBACK_RAD:g} rad"
            )
            return EventStatus.ReachedTermination(diagram, reason[-1])
        if tool and abs(float(joint_port.Eval(siso_ctx)[0])) >= fold:
            reason.append(
                f"left the monotonic branch at t = {root_context.get_time():.4f} s: |q~_T| reached the "
                f"fold of eq. 3.187 at acos(L_t/L_VT) = {math.degrees(fold):.2f} deg, where dv/dq_T = 0 "
                "(G = 0 in eq. 5.68; two tool angles give one image coordinate, section 5.3.5)"
            )
            return EventStatus.ReachedTermination(diagram, reason[-1])
        return EventStatus.DidNothing()

    sim.set_monitor(monitor)
    sim.Initialize()
    try:
        sim.AdvanceTo(duration)
    except (RuntimeError, ValueError) as e:  # step-size collapse, inverse-map domain: reported, not hidden
        reason.append(f"simulation failed at t = {ctx.get_time():.4f} s: {type(e).__name__}: {str(e).splitlines()[0]}")
    sim_time = float(ctx.get_time())
    wall = time.perf_counter() - wall0

    n = int(round(duration / log_period)) + 1
    t = np.arange(n) * log_period
    signals = {}
    for name, lg in loggers.items():
        log = lg.FindLog(ctx)
        ts, data = log.sample_times(), log.data()
        _, idx = np.unique(ts, return_index=True)  # drop duplicate samples at termination
        ts, data = ts[idx], data[:, idx]
        arr = np.full((n, data.shape[0]), np.nan)
        valid = t <= ts[-1] + 1e-12 if ts.size else np.zeros(n, bool)
        for i in range(data.shape[0]):
            arr[valid, i] = np.interp(t[valid], ts, data[i]) if ts.size > 1 else data[i, 0]
        signals[name] = arr[:, 0] if data.shape[0] == 1 else arr
    if tool:
        y = np.rad2deg(signals["disturbed_joint.q"])
        y_final = config.q_T_target_deg
    else:
        y = np.rad2deg(signals["camera.bearing"])
        y_final = 0.0
    switch = siso.GetSubsystemByName("switch") if tool else None
    events = list(switch.switch_log) if switch is not None else []
    return SisoResponse(
        config.name,
        method,
        float(zeta),
        t,
        y,
        float(y[0]),
        float(y_final),
        signals,
        reason[0] if reason else None,
        wall,
        sim_time,
        events,
        fl_disturbance or config.fl_disturbance,
    )


def response_metrics(r: SisoResponse) -> dict:
    """Step metrics of one response (2 % band around the target, % of the step y_initial -> y_final)."""
    finite = np.isfinite(r.y)
    t, y = r.t[finite], r.y[finite]
    stable = r.terminated is None and is_stable(r.y) and bool(finite.all())
    m = (
        step_metrics(t, y, r.y_final, r.y_initial)
        if len(t) >= 2
        else {"settling_time_s": math.inf, "overshoot_pct": math.nan, "steady_state_error": math.nan, "stable": False}
    )
    step = r.y_final - r.y_initial
    under = float(max(0.0, np.max((r.y_initial - y) * np.sign(step))) / abs(step) * 100) if step else 0.0
    band = 0.02 * abs(step)
    m.update(
        {
            "stable": bool(stable and m["stable"]),
            "converged": bool(stable and abs(y[-1] - r.y_final) <= band),
            "undershoot_pct": under,
            "y_initial_deg": r.y_initial,
            "y_final_target_deg": r.y_final,
            "y_end_deg": float(y[-1]) if len(y) else math.nan,
            "y_min_deg": float(np.min(y)) if len(y) else math.nan,
            "y_max_deg": float(np.max(y)) if len(y) else math.nan,
            "terminated": r.terminated,
            "wall_time_s": r.wall_time_s,
            "sim_time_s": r.sim_time_s,
            "fl_disturbance": r.fl_disturbance if r.method.startswith("fl") else None,
        }
    )
    if not stable:
        m["settling_time_s"] = math.inf
    if "camera.view_margin" in r.signals:
        m["left_view"] = bool(np.nanmin(r.signals["camera.view_margin"]) < 0)
    if "switch.active_source" in r.signals:
        fb = r.signals["feedback.image_features"]
        jumps = np.abs(np.diff(fb[np.isfinite(fb)]))
        m.update(
            {
                "switch_events": [
                    {
                        "t_s": e[0],
                        "from": "measured" if e[1] == 1 else "estimated",
                        "to": "measured" if e[2] == 1 else "estimated",
                        "output_jump": e[3],
                        "source_gap": None,
                    }
                    for e in r.switch_events
                ],
                "started_in_view": bool(r.signals["switch.active_source"][0] == 1.0),
                "max_feedback_step_per_sample": float(jumps.max()) if jumps.size else 0.0,
            }
        )
        for ev in m["switch_events"]:
            k = int(np.searchsorted(r.t, ev["t_s"]))
            if k < len(r.t):
                ev["source_gap"] = float(
                    abs(r.signals["camera_and_tool.image_features"][k] - r.signals["estimator.estimated_features"][k])
                )
    return m


# ----------------------------------------------------------------------------- plots


def _method_title(m: str) -> str:
    return {
        "ml": "(a) model linearisation, feedback only",
        "fl": "(b) feedback linearisation",
        "ml_ff": "(c) model linearisation, feedback + feedforward",
        "fl_ff": "feedback linearisation + feedforward",
    }[m]


def plot_family(config, responses: list[SisoResponse], *, what: str = "y", t_max: float | None = None):
    """One panel per method, one curve per zeta (like Figs. 5.16-5.21). Returns a matplotlib Figure."""
    from matplotlib.figure import Figure

    methods = list(dict.fromkeys(r.method for r in responses))
    fig = Figure(figsize=(8, 2.6 * len(methods)), layout="constrained")
    axes = fig.subplots(len(methods), 1, squeeze=False)[:, 0]
    for ax, m in zip(axes, methods):
        for r in (r for r in responses if r.method == m):
            if what == "X":
                y = r.signals["camera_and_tool.p_VI"][:, 0]
                target = config.L_VT - config.L_t * math.cos(math.radians(config.q_T_target_deg))
            else:
                y, target = r.y, r.y_final
            label = f"ζ = {r.zeta:g}" + (" (diverged)" if r.terminated else "")
            ax.plot(r.t, y, label=label)
        ax.axhline(target, color="k", ls="--", lw=0.8)
        ax.set_title(_method_title(m), fontsize=9)
        ax.set_ylabel("X~_I1^V (m)" if what == "X" else config.output_name)
        if t_max:
            ax.set_xlim(0, t_max)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"{config.name}: {config.description}", fontsize=9)
    return fig


def plot_switch(config, r: SisoResponse, *, t_max: float | None = None):
    """Measured and estimated features, the switch output and the active source (tool case 2)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    meas = r.signals["camera_and_tool.image_features"].copy()
    meas[r.signals["camera_and_tool.view_margin"] < 0] = np.nan  # not measurable out of view
    ax1.plot(r.t, meas, label="measured p^ (in view)")
    ax1.plot(r.t, r.signals["estimator.estimated_features"], "--", label="estimated p~ = H(q_T)")
    ax1.plot(r.t, r.signals["feedback.image_features"], "k", lw=1, label="switch output (fed back)")
    for e in r.switch_events:
        ax1.axvline(e[0], color="r", lw=0.6, ls=":")
    ax1.set_ylabel("v_I1 (mm)")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    ax2.plot(r.t, r.signals["switch.active_source"], label="active source (1 measured, 0 estimated)")
    ax2.plot(r.t, np.rad2deg(r.signals["camera_and_tool.view_margin"]) / 10, label="view margin / 10 (deg)")
    ax2.set_xlabel("t (s)")
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3)
    if t_max:
        ax2.set_xlim(0, t_max)
    fig.suptitle(f"{config.name}, {r.method}, ζ = {r.zeta:g}: bumpless switch", fontsize=9)
    return fig


# ----------------------------------------------------------------------------- run


def family_metrics(cfg) -> tuple[dict, list[SisoResponse]]:
    """Simulate ``cfg``'s family (every method x zeta) and return (metrics, responses)."""
    for m in cfg.methods:
        if m not in METHODS:
            raise InvalidArgumentError(f"unknown SISO method {m!r}; valid methods: {', '.join(METHODS)}")
    methods, zetas = list(cfg.methods), list(cfg.zetas)
    if not zetas or any(not (np.isfinite(z) and z > 0) for z in zetas):
        raise ParameterRangeError(f"every zeta must be > 0; got {zetas}")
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
