"""One chapter-5 SISO response: build the case's diagram for a (method, zeta), simulate it, and measure it.

:func:`simulate_response` returns the logged :class:`SisoResponse`; :func:`response_metrics` its 2 %
settling time, overshoot, steady-state error and stability (see :mod:`vsdrake.scenarios.siso`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from vsdrake.control.metrics import is_stable, step_metrics
from vsdrake.control.youla import ParameterRangeError
from vsdrake.diagrams.simulation import make_simulator, simulator_config
from vsdrake.diagrams.siso import SISO_JOINT, SisoToolConfig, build_siso_tool, build_siso_visual
from vsdrake.models.limits import IRB4600_LIMITS, limit_fractions

__all__ = ["SisoResponse", "simulate_response", "response_metrics"]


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
    optional = ("feedforward.q_ff", "nonlinear_interface.disturbance_estimate", "inner_loop.actuation")
    names += [n for n in optional if siso.HasOutputPort(n)]
    if siso.HasOutputPort("inner_loop.actuation"):  # with limits: the joint speed, for the limit fractions
        names += ["inner_loop.q_dot", "inner_loop.peak_voltage"]
    loggers = {n: LogVectorOutput(siso.GetOutputPort(n), builder, log_period) for n in names}
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    ctx.SetAccuracy(accuracy)  # witness isolation (bumpless switch)
    sim = make_simulator(diagram, ctx, simulator_config(accuracy, max_step_size=log_period))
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
    if "inner_loop.actuation" in r.signals:  # limits: peak speed / torque / voltage of the joint (docs/limits.md)
        ok = np.isfinite(r.signals["inner_loop.actuation"])
        peak = r.signals["inner_loop.peak_voltage"][ok]  # the drive's running peak |V|, L di/dt included
        fractions = limit_fractions(
            r.signals["inner_loop.q_dot"][ok][:, None],
            r.signals["inner_loop.actuation"][ok][:, None],
            IRB4600_LIMITS.joints(SISO_JOINT),
            peak_voltage=peak[-1:] if peak.size else None,
        )
        m.update({f"peak_{k}_fraction": float(v[0]) for k, v in fractions.items()})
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
