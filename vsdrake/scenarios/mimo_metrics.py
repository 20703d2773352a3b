"""Metrics of the MIMO tool and visual runs (section 7.1.1, 7.2): plain functions of a run's series.

``tool_metrics`` / ``visual_metrics`` read the logged series (``simulate_tool`` / ``simulate_visual``)
and the built system's parameters; they are what ``metrics.json`` holds.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vsdrake.control.metrics import is_stable, overshoot_pct, settling_time, time_in_band, trapezoid
from vsdrake.diagrams.tool_system import ToolScenario
from vsdrake.kinematics import forward_kinematics
from vsdrake.maps.mimo import points_in_camera_visual, psi
from vsdrake.maps.observability import tool_observability
from vsdrake.models.irb4600 import IRB4600_MAX_SPEED_DEG_S
from vsdrake.models.limits import IRB4600_LIMITS, limit_fractions, resolve_limits

__all__ = [
    "tool_metrics",
    "visual_metrics",
    "tool_poses",
    "tool_pose_errors",
    "camera_pose_errors",
    "derived_metrics",
    "limit_metrics",
    "LIMIT_KEYS",
    "STEADY_STATE_THRESHOLD_PCT",
    "TOOL_STEADY_STATE_METRICS",
    "VISUAL_STEADY_STATE_METRICS",
    "is_converged",
]

#: The metrics of the limits study (the headline's ideal | irb4600 columns, full-sequence's stage summaries).
LIMIT_KEYS = (
    "limits",
    "time_to_1mm_s",
    "time_to_0_5px_s",
    "final_position_error_mm",
    "final_feature_error_px",
    "peak_speed_fraction",
    "peak_torque_fraction",
    "peak_voltage_fraction",
    "energy_j",
)

#: Sections 7.1.2 and 7.2.2: "A threshold of 1% steady-state error is adopted to define an acceptable output
#: variation" (the tool's X position, Fig. 7.4; the visual loop's v1 and v3, Figs. 7.9-7.10): the robustness
#: sweeps' success criterion (sweeps/robustness-*.yaml) and the tolerance of ``converged``.
STEADY_STATE_THRESHOLD_PCT = 1.0
#: The dissertation's steady-state measures (% of the target value) that ``converged`` holds to the threshold.
TOOL_STEADY_STATE_METRICS = ("steady_state_error_x_pct",)
VISUAL_STEADY_STATE_METRICS = ("v1_ss_pct", "v3_ss_pct")
CONVERGED_NOTE = (
    "converged: stable, every marker in the camera's view at the end (markers_in_view_at_end) and the "
    "dissertation's steady-state error within its 1 % threshold (sections 7.1.2, 7.2.2; the robustness sweeps' "
    "success criterion): {measures}. stable alone only says the run stayed bounded and finite"
)


def is_converged(metrics: dict, measures) -> bool:
    """``converged`` of a run's ``metrics``: ``stable``, ``markers_in_view_at_end`` and every steady-state measure
    (``measures``, % of the target value) at most :data:`STEADY_STATE_THRESHOLD_PCT` (a NaN or None never is).

    A bounded run can end far from its target: with the true L2 or L4 at <= 70 % the visual loop loses a marker and
    stops 1.0-1.1 m off, ``stable`` yet not converged (docs/sweeps.md, "Shipped sweeps").
    """
    values = [metrics.get(k) for k in measures]
    within = all(v is not None and np.isfinite(v) and v <= STEADY_STATE_THRESHOLD_PCT for v in values)
    return bool(metrics["stable"] and metrics["markers_in_view_at_end"] and within)


#: The bands of the limits study (issue: "time to reach the 1 mm / 0.5 px band").
POSITION_BAND_MM = 1.0
FEATURE_BAND_PX = 0.5


def limit_metrics(dut, series, robot: str, scenario, *, position_error_m) -> dict:
    """What the limits study reports for the moving ``robot`` ("tool_robot" or "camera_robot"), with any ``limits``.

    Peak speed, joint torque (N K_m i), current and voltage are fractions of the irb4600 limits whatever the run's
    limits (so an ideal run shows how far beyond a real IRB 4600 it goes); energy is eq. (4.19)'s
    sum int V i dt of the moving robot's six motors (J, regenerated energy counted negative). The feature band
    is measured against the final target (with limits the desired features follow the planned move).
    """
    t = series["t"]
    limits = resolve_limits(scenario.limits)
    rows = slice(6, 12) if robot == "tool_robot" else slice(0, 6)
    q_dot = series[f"{robot}.state"][:, 6:12]
    u = series["actuation"][:, rows]
    peak_voltage = series["peak_voltage"][-1, rows] if "peak_voltage" in series else None  # with limits: L di/dt
    fractions = limit_fractions(q_dot, u, limits or IRB4600_LIMITS, peak_voltage=peak_voltage)
    energy = float(trapezoid(series["electrical_power"][:, rows].sum(axis=1), t)) if len(t) > 1 else 0.0
    feature_error_px = np.abs(series["image_features"] - series["desired_features"][-1]).max(axis=1)
    t_mm = time_in_band(t, np.asarray(position_error_m) * 1e3, POSITION_BAND_MM)
    t_px = time_in_band(t, feature_error_px, FEATURE_BAND_PX)
    out = {
        "limits": "ideal" if limits is None else limits.name,
        "time_to_1mm_s": t_mm,
        "time_to_0_5px_s": t_px,
        "peak_speed_fraction": float(max(fractions["speed"])),
        "peak_torque_fraction": float(max(fractions["torque"])),
        "peak_current_fraction": float(max(fractions["current"])),
        "peak_voltage_fraction": float(max(fractions["voltage"])),
        "energy_j": energy,
        "limit_fractions_per_joint": fractions,
        "limits_note": "peak |q_dot|, |N K_m i|, |i|, |V| of the moving robot as fractions of the irb4600 limits "
        "(docs/limits.md) whatever the run's limits; time_to_1mm_s / time_to_0_5px_s: from when the position "
        "error / the largest feature error stays within the band",
        "feedforward_move": _move_metrics(dut),
    }
    return out


def _longest_run_s(t, mask) -> float:
    """Longest time (s) over which ``mask`` stays true in the sampled series."""
    best = run = 0.0
    dt = np.diff(t, append=t[-1])
    for m, d in zip(mask, dt):
        run = run + d if m else 0.0
        best = max(best, run)
    return float(best)


def _limit_flags(t, state, features_lost, lost_timeout) -> dict:
    """Joint-speed and lost-marker flags shared by both systems' metrics (``flags`` lists what is wrong)."""

    speed = np.rad2deg(np.abs(state[:, 6:12])).max(axis=0)
    limits = np.asarray(IRB4600_MAX_SPEED_DEG_S)
    lost_s = _longest_run_s(t, features_lost > 0.5)
    out = {
        "peak_joint_speed_deg_s": speed.tolist(),
        "joint_speed_limits_deg_s": limits.tolist(),
        "max_joint_speed_ratio": float((speed / limits).max()),
        "exceeds_joint_speed_limits": bool(np.any(speed > limits)),
        "joint_speed_note": "limits from ABB's IRB 4600-45/2.05 specification; the dissertation's inner loop "
        "(and so this model) has no speed or torque limit",
        "longest_markers_lost_s": lost_s,
        "lost_timeout_s": float(lost_timeout),
        "markers_lost_timeout_exceeded": bool(lost_s > lost_timeout),
    }
    out["flags"] = [
        name
        for name, bad in (
            ("exceeds_joint_speed_limits", out["exceeds_joint_speed_limits"]),
            ("markers_lost_timeout_exceeded", out["markers_lost_timeout_exceeded"]),
        )
        if bad
    ]
    return out


def tool_poses(q, X_VT, params=None):
    """ee poses in V-bar of the (true) tool robot, (N, 4, 4)."""
    return X_VT @ (forward_kinematics(q) if params is None else forward_kinematics(q, params))


def _angle(a, b):
    return np.rad2deg(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _held(t, values, window: float = 0.5) -> float:
    """Largest value over the last ``window`` s of the run (the issue's "held over the last 0.5 s")."""
    return float(np.max(values[t >= t[-1] - window]))


def tool_pose_errors(dut, series) -> dict:
    """The true tool robot's ee pose over a tool run against its target (V-bar): ``X`` (N, 4, 4), ``X_target``,
    ``position_m`` (distance), ``axis_deg`` (the tool axis' angle: the observable orientation) and ``full_deg``
    (the whole rotation's angle, which adds the rotation about the tool axis)."""
    scene = dut.scene
    X = tool_poses(series["tool_robot.state"][:, :6], scene.X_VT, dut.plant_tool_params)
    X_target = scene.X_VT @ dut.X_TTe_target
    err = np.linalg.norm(X[:, :3, 3] - X_target[:3, 3], axis=1)
    a, a_target = X[:, :3, 2], X_target[:3, 2]  # tool axis: the observable orientation (rotation about it is not)
    R_err = np.einsum("ji,njk->nik", X_target[:3, :3], X[:, :3, :3])
    full_angle = np.rad2deg(np.arccos(np.clip((np.trace(R_err, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    axis_err = np.array([_angle(a_k, a_target) for a_k in a])
    return {"X": X, "X_target": X_target, "position_m": err, "axis_deg": axis_err, "full_deg": full_angle}


def camera_pose_errors(dut, series) -> dict:
    """The true camera's pose over a visual run (camera-mount error included) against where the nominal model
    puts it at the target joints: ``X`` (N, 4, 4), ``X_target``, ``position_m`` and ``angle_deg``."""
    q = series["camera_robot.state"][:, :6]
    X = forward_kinematics(q, dut.plant_camera_params) @ dut.true_visual_model.X_EC  # the true camera
    X_t = forward_kinematics(dut.q_V_target) @ dut.visual_model.X_EC  # where the nominal model puts it
    pos_err = np.linalg.norm(X[:, :3, 3] - X_t[:3, 3], axis=1)
    R_err = np.einsum("ji,njk->nik", X_t[:3, :3], X[:, :3, :3])
    ang = np.rad2deg(np.arccos(np.clip((np.trace(R_err, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    return {"X": X, "X_target": X_t, "position_m": pos_err, "angle_deg": ang}


def tool_metrics(dut, series, scenario: ToolScenario, wall: float) -> dict:
    t = series["t"]
    q = series["tool_robot.state"][:, :6]
    scene = dut.scene
    pose = tool_pose_errors(dut, series)
    X, X_target, err = pose["X"], pose["X_target"], pose["position_m"]
    p, p_target = X[:, :3, 3], X_target[:3, 3]
    x_ss_pct = float(abs(p[-1, 0] - p_target[0]) / abs(p_target[0]) * 100.0)
    dist0 = float(np.linalg.norm(p[0] - p_target))
    # Position settling: the error norm stays within 2% of the initial distance.
    settle = settling_time(t, err, 0.0, dist0)
    per_axis = {}
    overshoots = []
    for k, axis in enumerate("xyz"):
        step = p_target[k] - p[0, k]
        if abs(step) > 0.01:
            per_axis[axis] = {
                "step_m": float(step),
                "settling_time_s": settling_time(t, p[:, k], p_target[k], p[0, k]),
                "overshoot_pct": overshoot_pct(p[:, k], p_target[k], p[0, k]),
            }
            overshoots.append(per_axis[axis]["overshoot_pct"])
        else:  # a (near-)zero step has no meaningful relative settling/overshoot: report the excursion
            per_axis[axis] = {
                "step_m": float(step),
                "settling_time_s": None,
                "overshoot_pct": None,
                "max_excursion_mm": float(np.abs(p[:, k] - p_target[k]).max() * 1e3),
            }
    full_angle, axis_err = pose["full_deg"], pose["axis_deg"]
    feat_err = np.abs(series["image_features"] - series["desired_features"]).max(axis=1)
    margin = series["view_margin"][:, 0]
    dt = np.diff(t, append=t[-1])
    q_ref = series["tool_robot.q_ref"]
    dq_ref_step = np.rad2deg(np.abs(np.diff(q_ref, axis=0))).max() if len(t) > 1 else 0.0
    q_err_final = np.rad2deg(q[-1] - dut.q_T_target)
    q_fb = series["q_feedback"]
    dq_fb_step = np.rad2deg(np.abs(np.diff(q_fb, axis=0))).max() if len(t) > 1 else 0.0
    switch_log = [
        {
            "t_s": float(s[0]),
            "from": "measured" if s[1] == 1.0 else "estimated",
            "to": "measured" if s[2] == 1.0 else "estimated",
            "output_jump_px": float(s[3]),
        }
        for s in dut.switch.switch_log
    ]
    observability = tool_observability(dut.q_T_target, dut.tool_model, tip=(0.0, 0.0, scene.tool.length))
    m = {
        "scenario": scenario.__class__.__name__,
        "settling_time_s": settle,
        "settling_definition": "position error norm stays within 2% of the initial distance to the target",
        "max_position_error_last_0_5_s_mm": _held(t, err * 1e3),
        "max_orientation_error_last_0_5_s_deg": _held(t, axis_err),
        "features": dut.features,
        "rendering": (
            {
                "rig": [int(dut.rig_camera.width), int(dut.rig_camera.height)],
                "supersample": dut.supersample,
                "refine": dut.detector.params.refine,
            }
            if dut.features == "rendered"
            else None
        ),
        "tool_layout": scene.tool.layout or "custom",
        "tool_target": dut.tool_target,
        "reference_target": (
            {
                "tied": bool(np.isfinite(series["reference_rms_px"][-1, 0])),
                "frames_averaged": int(series["reference_frames"][-1, 0]),
                "pose_rms_px": float(series["reference_rms_px"][-1, 0]),
                "note": "the camera pose from R1..R3 (tied: every marker seen; fewest readings of any "
                "marker; image residual of the pose; tied false: some marker was never "
                "seen, and the model-generated target was used)",
            }
            if dut.tool_target == "references"
            else None
        ),
        "camera_mount_error": scenario.camera_mount_error,
        "tool_rank5": observability.rank == 5,
        "tool_observability": {
            **observability.as_dict(),
            "note": "J_H at the target: rank, condition number, and the first-order tip "
            "position / tool-axis standard deviation for 0.1 px on every feature",
        },
        "overshoot_pct": float(max(overshoots) if overshoots else 0.0),
        "per_axis": per_axis,
        "initial_distance_m": dist0,
        "final_position_error_mm": float(err[-1] * 1e3),
        "steady_state_error_x_pct": x_ss_pct,
        "steady_state_error_x_note": "|X_final - X_target| / |X_target| in V-bar (section 7.1.2's measure)",
        "final_position_error_xyz_mm": ((p[-1] - p_target) * 1e3).tolist(),
        "final_orientation_error_deg": float(axis_err[-1]),
        "final_orientation_error_full_deg": float(full_angle[-1]),
        "orientation_note": "final_orientation_error_deg is the tool-axis (observable) error; the full error adds "
        "the rotation about the tool axis (joint 6, unobservable: feedforward only, so it "
        "keeps the joint disturbance d_q6)",
        "final_feature_error_px": float(feat_err[-1]),
        "features_out_of_view_s": float(np.sum(dt[margin < 0])),
        "min_view_margin_px": float(margin.min()),
        # the true tool markers inside the true camera's image in the last sample (features_out_of_view_s' test)
        "markers_in_view_at_end": bool(margin[-1] >= 0),
        "unobservable_joints": [f"q{j + 1}" for j in dut.unobservable_joints],
        "final_joint_error_deg": q_err_final.tolist(),
        "max_q_ref_step_deg_per_log_sample": float(dq_ref_step),
        "max_q_ref_step_note": "dominated by T_forward of a step: its high-frequency gain is "
        "tau_in^2/(3 tau_forward^2) = 33, so q_ref first overshoots by ~33x the step",
        "max_q_feedback_step_deg_per_log_sample": float(dq_fb_step),
        "switch_log": switch_log,
        "sigma_min_normalised": {
            "min": float(series["sigma_min"][1:, 0].min()),
            "final": float(series["sigma_min"][-1, 0]),
        },
        "dls_damping": {"max": float(series["damping"][:, 0].max()), "final": float(series["damping"][-1, 0])},
        "dls_measure": _dls_measure(scenario, series),
        "estimation_failures": int(dut.controller.estimation_failures),
        "switches": len(dut.switch.switch_log),
        **_limit_flags(t, series["tool_robot.state"], series["features_lost"][:, 0], scenario.lost_timeout),
        "camera_fps": dut.camera_fps,
        # a frame the detector misses is NaN for one sample; stability is about the joints and the end
        "stable": bool(is_stable(q) and is_stable(series["q_feedback"]) and np.isfinite(feat_err[-1])),
        **limit_metrics(dut, series, "tool_robot", scenario, position_error_m=err),
        "wall_time_s": float(wall),
        "sim_time_s": float(scenario.duration),
        "real_time_factor": float(scenario.duration / wall) if wall > 0 else None,
        "parameters": {
            "zeta": scenario.zeta,
            "omega_n": scenario.omega_n,
            "tau_in": scenario.tau_in,
            "controller_period_s": scenario.controller_period,
            "d_q_deg": list(scenario.d_q_deg),
            "q_start_deg": list(scenario.q_start_deg),
            "q_target_deg": np.rad2deg(dut.q_T_target).tolist(),
        },
    }
    return _with_converged(m, TOOL_STEADY_STATE_METRICS)


def _with_converged(m: dict, measures) -> dict:
    """``m`` with ``converged`` and its note right after ``stable``."""
    out = {}
    for k, v in m.items():
        out[k] = v
        if k == "stable":
            out["converged"] = is_converged(m, measures)
            out["converged_note"] = CONVERGED_NOTE.format(measures=" and ".join(f"{x} <= 1" for x in measures))
    return out


def _projected_overshoot_pct(p, p_target) -> float:
    d0 = p[0] - p_target
    n0 = float(np.linalg.norm(d0))
    if n0 == 0:
        return 0.0
    proj = (p - p_target) @ (d0 / n0)
    return float(max(0.0, -proj.min()) / n0 * 100.0)


def visual_metrics(dut, series, scenario, wall) -> dict:
    t = series["t"]
    e = (series["image_features"] - series["desired_features"]).reshape(len(t), 3, 3)
    # settling against the final target (with limits the desired features follow the planned move, so the loop's
    # own error starts near 0; without, the target is constant and this is the same error)
    e_norm = np.linalg.norm(series["image_features"] - series["desired_features"][-1], axis=1)
    per_point = np.abs(e[-1]).max(axis=1)
    q = series["camera_robot.state"][:, :6]
    q_err = np.rad2deg(q[-1] - dut.q_V_target)
    true_vis = dut.true_visual_model  # the true robot and camera (camera-mount error included)
    pose = camera_pose_errors(dut, series)
    X, X_t, pos_err, ang = pose["X"], pose["X_target"], pose["position_m"], pose["angle_deg"]
    valid = series["features_valid"]
    dt = np.diff(t, append=t[-1])
    # what a real camera would see (the literal printed scenarios mark every point "valid")
    true_vis = replace(true_vis, literal_projection=False)
    step = max(1, len(t) // 500)
    seen = np.array([true_vis.camera.visible(points_in_camera_visual(qk, true_vis)) for qk in q[::step]])
    measured = np.flatnonzero(np.isfinite(e_norm))  # the markers may enter the view after the start
    e0 = e_norm[measured[0]] if len(measured) else np.nan
    # What the camera really sees at the true pose (analytic projection), against the target: with rendered
    # features the loop's own error (image_features) is the detector's view of it.
    last = np.flatnonzero(t >= t[-1] - 0.5)
    true_err = np.array(
        [np.abs(psi(q[k], true_vis, allow_behind=True) - series["desired_features"][k]).max() for k in last]
    )
    rendered = getattr(dut, "features", "model") == "rendered"
    m = {
        "final_true_feature_error_px": float(true_err[-1]),
        "max_true_feature_error_last_0_5_s_px": float(true_err.max()),
        "true_feature_error_note": "max over the 9 coordinates of psi(true joints) - target features: the "
        "camera's real error (final_feature_error_px is the loop's measured one)",
        "features": getattr(dut, "features", "model"),
        "rendering": (
            {
                "rig": [int(dut.rig_camera.width), int(dut.rig_camera.height)],
                "supersample": dut.supersample,
                "refine": dut.detector.params.refine,
            }
            if rendered
            else None
        ),
        "settling_time_s": settling_time(t, e_norm, 0.0, e0) if len(measured) else float("inf"),
        "settling_definition": "norm of the 9 feature errors stays within 2% of its first measured value",
        "overshoot_pct": _projected_overshoot_pct(X[:, :3, 3], X_t[:3, 3]),
        "overshoot_definition": "camera position's excursion past the target along the initial offset direction, "
        "% of the initial distance",
        "final_position_error_mm": float(pos_err[-1] * 1e3),
        "final_orientation_error_deg": float(ang[-1]),
        "final_feature_error_px": float(np.abs(e[-1]).max()),
        "final_feature_error_px_per_point": {f"R{i + 1}": float(v) for i, v in enumerate(per_point)},
        # Figs. 7.9-7.10's measure: |v_final - v_target| / |v_target| of R1 (controllable) and R3
        "v1_ss_pct": float(abs(e[-1, 0, 2]) / abs(series["desired_features"][-1, 2]) * 100.0),
        "v3_ss_pct": float(abs(e[-1, 2, 2]) / abs(series["desired_features"][-1, 8]) * 100.0),
        "features_out_of_view_s": float(np.sum(dt[np.any(valid < 0.5, axis=1)])),
        "markers_in_view_fraction": float(np.all(seen, axis=1).mean()),
        # R1..R3 all valid in the last sample (features_out_of_view_s' test: what the loop measured)
        "markers_in_view_at_end": bool(np.all(valid[-1] >= 0.5)),
        "literal_projection": bool(getattr(scenario, "literal_projection", False)),
        "final_joint_error_deg": q_err.tolist(),
        "feedforward": bool(scenario.feedforward),
        **_limit_flags(t, series["camera_robot.state"], series["features_lost"][:, 0], scenario.lost_timeout),
        "camera_fps": dut.camera_fps,
        "steady_state_error_px_note": "final_feature_error_px: max over the 9 coordinates at the end of the run",
        "sigma_min_normalised_final": float(series["sigma_min"][-1, 0]),
        "dls_damping": {"max": float(series["damping"][:, 0].max()), "final": float(series["damping"][-1, 0])},
        "dls_measure": _dls_measure(scenario, series),
        "stable": bool(is_stable(q) and np.isfinite(e_norm[-1])),
        **limit_metrics(dut, series, "camera_robot", scenario, position_error_m=pos_err),
        "wall_time_s": float(wall),
        "sim_time_s": float(scenario.duration),
        "real_time_factor": float(scenario.duration / wall) if wall > 0 else None,
    }
    return _with_converged(m, VISUAL_STEADY_STATE_METRICS)


def _move_metrics(dut):
    """The planned feedforward move (limits only): planner and duration."""
    move = getattr(dut, "feedforward_move", None)
    return None if move is None else {"planner": move.planner, "duration_s": float(move.duration)}


def _dls_measure(scenario, series) -> dict:
    """What eq. (6.34)'s lambda followed: its kind and the measure's minimum (after the first update) and final."""
    m = series["singularity_measure"][:, 0]
    return {"kind": scenario.dls_measure, "min": float(m[min(1, len(m) - 1) :].min()), "final": float(m[-1])}


def derived_metrics(metrics: dict) -> dict:
    """``metrics`` plus the values claims read: the largest switch jump, R3's and R1/R2's final feature errors."""
    m = dict(metrics)
    log = m.get("switch_log")
    if log is not None:  # None (fails the check) when nothing switched or a jump is not a number
        jumps = [s["output_jump_px"] for s in log]
        m["max_switch_jump_px"] = (
            float(max(jumps)) if jumps and all(j is not None and np.isfinite(j) for j in jumps) else None
        )
    per_point = m.get("final_feature_error_px_per_point")
    if per_point:
        m["final_feature_error_px_R3"] = per_point["R3"]
        m["final_feature_error_px_R1R2"] = max(per_point["R1"], per_point["R2"])
    return m
