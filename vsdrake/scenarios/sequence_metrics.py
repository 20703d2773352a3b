"""Each ``full-sequence`` stage's metrics and checks (its numbers next to the dissertation's claims), and
stage 2's plot.
"""

from __future__ import annotations

import numpy as np

from vsdrake.control.metrics import is_stable, settling_time
from vsdrake.kinematics import forward_kinematics
from vsdrake.scenarios.mimo_metrics import (
    TOOL_STEADY_STATE_METRICS,
    VISUAL_STEADY_STATE_METRICS,
    is_converged,
    tool_metrics,
    visual_metrics,
)
from vsdrake.scenarios.mimo_plots import plot_visual_run
from vsdrake.scenarios.output import save_figure
from vsdrake.scenarios.plots import joint_error_figure
from vsdrake.scenarios.registry import get_scenario

__all__ = ["plot_stage2", "stage1_metrics", "stage2_metrics", "stage3_metrics"]


def stage1_metrics(loc, *, mode, driver, seed, resolution, field) -> dict:
    r, problem = loc.result, loc.problem
    bound = float(problem.config.E_bound)
    m = {
        "stage": "search",
        "mode": mode,
        "driver": driver,
        "seed": seed,
        "field": field,
        "grid_resolution_m": resolution,
        "nodes": problem.space.counts,
        "start_node": int(problem.start),
        "found_node": loc.node,
        "found_position_m": loc.p_VC.tolist(),
        "found_X_VC": loc.X_VC.tolist(),
        "found_q_V_rad": loc.q_V.tolist(),
        "found_q_V_deg": np.rad2deg(loc.q_V).tolist(),
        "pictures_needed": loc.pictures_needed,
        "sigma_at_found_node": loc.sigma,
        "sigma_target": float(problem.sigma_target),
        "reached_global_minimum": loc.reached_global_minimum,
        "global_min_pictures_needed": loc.global_min_pictures_needed,
        "iterations": int(r.iterations),
        "moves": len(r.path) - 1,
        "energy_used_ws": float(r.energy_used),
        "energy_bound_ws": bound,
        "path": [int(i) for i in r.path],
        "pictures_along_path": [int(n) for n in r.pictures],
        "camera_orientation": "optical axis down, baseline along +X_V (section 4.3.3); R2 is out of view there",
    }
    if loc.diagram_run is not None:
        a = loc.diagram_run.arrivals
        m["diagram"] = {
            "sim_time_s": loc.diagram_run.sim_time,
            "sim_wall_s": loc.diagram_run.wall_time,
            "final_joint_error_rad": float(a[-1, 2]),
            "max_settle_joint_error_rad": float(a[:, 2].max()),
        }
    m["checks"] = {
        "within_energy_bound": _check(
            float(r.energy_used), f"<= E_bound = {bound} W s (section 4.4)", float(r.energy_used) <= bound + 1e-9
        ),
    }
    return m


# -- stage 2 ---------------------------------------------------------------------------------------
def _first_time(t, mask):
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def stage2_metrics(dut, series, scenario, wall, *, loc, q_target, X_VC, look_at, n_used, cap, features) -> dict:
    m = visual_metrics(dut, series, scenario, wall)
    t, q = series["t"], series["camera_robot.state"][:, :6]
    valid = series["features_valid"] > 0.5
    seen = np.all(valid, axis=1)
    t_seen = _first_time(t, seen)
    e = series["image_features"] - series["desired_features"]
    after = t >= (t_seen if t_seen is not None else np.inf)
    # The library's settling and stability use the feature error from t = 0, which is undefined
    # while R2 is out of view (NaN with rendered features): joint space here instead.
    dq = np.linalg.norm(q - q_target, axis=1)
    X = forward_kinematics(q, dut.plant_camera_params) @ dut.visual_model.X_EC
    m["stable_including_unseen_start"] = m["stable"]
    m["stable"] = bool(is_stable(q) and t_seen is not None and np.all(np.isfinite(e[after])))
    m["converged"] = is_converged(m, VISUAL_STEADY_STATE_METRICS)  # with the stage's own stable
    m["settling_time_feature_definition_s"] = m["settling_time_s"]
    m["settling_time_s"] = settling_time(t, dq, 0.0, dq[0])
    m["settling_definition"] = (
        "norm of the joint error q_V - q_V_target stays within 2% of its initial value (the "
        "feature error is undefined at the start: R2 is out of view)"
    )
    m["first_all_markers_seen_s"] = t_seen
    if t_seen is not None:  # the first measurement, where the feedforward has already moved the camera
        k = int(np.flatnonzero(seen)[0])
        m["first_seen_feature_error_px"] = float(np.abs(e[k]).max())
        m["first_seen_joint_error_deg_max"] = float(np.rad2deg(np.abs(q[k] - q_target)).max())
    half = t >= t[-1] / 2  # the steady part: how far the loop wanders once it has arrived
    m["feature_error_px_max_second_half"] = float(np.nanmax(np.abs(e[half]))) if np.any(seen[half]) else None
    m["joint_error_deg_max_second_half"] = float(np.rad2deg(np.abs(q[half] - q_target)).max())
    m["markers_valid_final"] = valid[-1].tolist()
    m["max_camera_position_excursion_mm"] = float(np.linalg.norm(X[:, :3, 3] - loc.p_VC, axis=1).max() * 1e3)
    m["initial_joint_error_deg"] = np.rad2deg(q[0] - q_target).tolist()
    m.update(stage="camera adjustment", features=features, scenario="full-sequence stage 2")
    m["handover"] = {
        "q_V_start_rad": dut.q_V_start.tolist(),
        "q_V_start_minus_found_rad_max": float(np.abs(dut.q_V_start - loc.q_V).max()),
        "found_position_m": loc.p_VC.tolist(),
        "look_at_m": np.asarray(look_at, float).tolist(),
        "X_VC_target": X_VC.tolist(),
        "q_V_target_rad": q_target.tolist(),
        "q_V_target_deg": np.rad2deg(q_target).tolist(),
        "target_position_minus_found_m_max": float(
            np.abs((forward_kinematics(dut.q_V_target) @ dut.visual_model.X_EC)[:3, 3] - loc.p_VC).max()
        ),
        "q_V_final_rad": q[-1].tolist(),
        "q_V_final_deg": np.rad2deg(q[-1]).tolist(),
        "q_T_held_deg": np.rad2deg(dut.q_T).tolist(),
    }
    m["averaging"] = {
        **({"average_mode": dut.average_mode} if features == "rendered" else {}),
        "applies": features == "rendered",
        "pictures_needed_stage1": loc.pictures_needed,
        "max_average_frames": cap,
        "average_frames_used": n_used if features == "rendered" else 1,
        "capped": bool(loc.pictures_needed > cap),
        "image_noise_sigma": loc.sigma if features == "rendered" else None,
        "averaged_noise_sigma_expected": loc.sigma / np.sqrt(n_used) if features == "rendered" else None,
        "camera_fps": dut.camera_fps,
        # the period of a new (averaged) measurement: every frame with the running average
        "averaged_image_period_s": (
            (n_used if dut.average_mode == "block" else 1) / dut.camera_fps if features == "rendered" else None
        ),
        "note": (
            "model features are noise-free (no averaging)"
            if features == "model"
            else "each lens: noise of the found node's sigma on every frame; 'running': a recursive mean of up "
            "to N frames at every frame, restarted when the camera moves; 'block': one average of N frames"
        ),
    }
    final_err = m["final_feature_error_px"]
    m["checks"] = {
        "markers_seen_at_end": _check(
            bool(np.all(valid[-1])), "R1..R3 detected in the final frame", bool(np.all(valid[-1]))
        ),
        "stable": _check(m["stable"], "bounded joints, finite features once seen", m["stable"]),
        "final_feature_error_px": _check(
            final_err, "all nine matched (section 7.2; vsdrake's bound: <= 0.5 px)", final_err <= 0.5
        ),
    }
    return m


def plot_stage2(out, series, dut, scenario, q_target):
    """Stage 2's plots: the camera-adjustment run's set (:func:`~vsdrake.scenarios.mimo_plots.plot_visual_run`)
    and ``joints.png``, the joints from the found pose to the re-aimed target."""
    plot_visual_run(out, series, dut, scenario, "full-sequence stage 2")
    fig = joint_error_figure(
        series["t"],
        series["camera_robot.state"][:, :6],
        q_target,
        robot="camera robot",
        title="stage 2: camera-robot joints from the found pose to the re-aimed target",
    )
    save_figure(out, fig, "joints.png")


# -- stage 3 ---------------------------------------------------------------------------------------
def stage3_metrics(dut, series, scenario, wall, *, q_V, features) -> dict:
    m = tool_metrics(dut, series, scenario, wall)
    t = series["t"]
    f = series["image_features"]
    finite = np.all(np.isfinite(f), axis=1)
    t_first = _first_time(t, finite)
    after = t >= (t_first if t_first is not None else np.inf)
    # The library's ``stable`` also needs finite features before the first frame has been detected.
    m["stable_including_first_frame"] = m["stable"]
    m["stable"] = bool(
        is_stable(series["tool_robot.state"][:, :6])
        and is_stable(series["q_feedback"])
        and t_first is not None
        and np.all(np.isfinite(f[after]))
    )
    m["converged"] = is_converged(m, TOOL_STEADY_STATE_METRICS)  # with the stage's own stable
    m["first_finite_features_s"] = t_first
    m.update(stage="tool manipulation", features=features, scenario="full-sequence stage 3 (tool-scenario-1)")
    m["handover"] = {
        "q_V_rad": np.asarray(q_V).tolist(),
        "q_V_deg": np.rad2deg(q_V).tolist(),
        "q_V_held_by_tool_system_rad": dut.q_V.tolist(),
    }
    m["checks"] = {"stable": _check(m["stable"], "bounded, finite features once detected", m["stable"])}
    for c in get_scenario("tool-scenario-1").claims_for({}):  # stage 3 is tool-scenario-1: its claims
        m["checks"][c.metric] = _check(m[c.metric], c.text, c.holds(m[c.metric]))
    return m


def _check(value, claim, ok) -> dict:
    return {"value": value, "claim": claim, "passed": bool(ok)}


# -- the runner ------------------------------------------------------------------------------------
