"""MIMO tool-manipulation scenarios (section 7.1.1, Table 7.1) in the reference scene.

``run(name, out=..., features="model")`` builds :func:`vsdrake.diagrams.tool_system.build_tool_system`,
simulates it, and writes ``metrics.json``, ``timeseries.csv`` and Fig. 7.1-style plots.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.control.metrics import is_stable, overshoot_pct, settling_time
from vsdrake.diagrams.tool_system import ToolScenario, simulate_tool
from vsdrake.diagrams.visual_system import VisualScenario, simulate_visual
from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import JOINT_LIMITS, forward_kinematics, inverse_kinematics
from vsdrake.maps.mimo import points_in_camera_visual, psi
from vsdrake.maps.observability import tool_observability
from vsdrake.models.irb4600 import IRB4600_MAX_SPEED_DEG_S
from vsdrake.models.scene import DEFAULT_SCENE_PATH, load_scene
from vsdrake.scenarios.output import save_figure, write_metrics, write_timeseries

__all__ = ["MIMO_SCENARIOS", "DISSERTATION_CLAIMS", "tool_scenario", "tool_metrics", "run"]

#: Start of tool-scenario-1 in the reference scene, relative to the target joints (deg).
#: Table 7.1's printed start ([9.09, 10.43, 8.55, 9.70, 8.63, 8.79] deg) belongs to the
#: dissertation's own scene (tool robot base and camera elsewhere; docs/errata.md); this
#: offset keeps its intent: both markers in view for the whole run, a large pose change.
SCENARIO_1_START_OFFSET_DEG = (20.0, -10.0, 10.0, 20.0, 10.0, 20.0)

#: Table 7.1's scenario 2/3 start pose [[0,0,1,1.285],[0,1,0,0],[-1,0,0,1.57]] (tool-robot base frame);
#: its printed joints (q5 = 177.01 deg) are out of range (docs/errata.md K6), so vsdrake starts from the
#: IK of the printed pose, q ~ [0, 0.96, -0.96, 0, 0.01, 0] deg: next to the wrist singularity (q5 ~ 0)
#: and, in the reference scene, with both markers out of view (they enter it on the way).
SCENARIO_2_START_POSE = ((0.0, 0.0, 1.0, 1.285), (0.0, 1.0, 0.0, 0.0), (-1.0, 0.0, 0.0, 1.57), (0.0, 0.0, 0.0, 1.0))

_TABLE_7_1_D_Q = [0.1, 0.5, 0.2, 0.3, -0.1, 0.3]

MIMO_SCENARIOS: dict[str, str] = {
    "tool-scenario-1": (
        "Table 7.1 scenario 1 in the reference scene: tool starts in view (q_T_target + "
        f"{list(SCENARIO_1_START_OFFSET_DEG)} deg), target = the scene's tool target (tool vertical on the "
        "bolt), d_q = [0.1, 0.5, 0.2, 0.3, -0.1, 0.3] deg, zeta = 1.5, omega_n = 10 rad/s, tau_in = 0.01 s; "
        "adaptive SVD/DLS Youla feedback + IK/T_forward feedforward on the MultibodyPlant inner loops."
    ),
    "tool-scenario-2": (
        "Table 7.1 scenario 2 in the reference scene: start at the IK of the printed start pose (q5 ~ 0.01 deg, "
        "markers out of view, estimated features eq. 6.24 until the bumpless switch hands over), no disturbance."
    ),
    "tool-scenario-3": "As tool-scenario-2 with the Table 7.1 disturbance d_q = [0.1, 0.5, 0.2, 0.3, -0.1, 0.3] deg.",
    "visual-scenario-1": (
        "Section 7.2 in the reference scene: camera robot starts at q-bar_V + [10, -5, 5, 10, -10, 10] deg (R1..R3 "
        "in view; Table 7.2's points are not, docs/errata.md), target q-bar_V, 9x6 adaptive loop, no disturbance; "
        "option feedforward=False for the feedback-only variant."
    ),
    "visual-scenario-2": "As visual-scenario-1 with a 1 deg step disturbance on every camera-robot joint (Table 7.2).",
}

VISUAL_START_OFFSET_DEG = (10.0, -5.0, 5.0, 10.0, -10.0, 10.0)

# -- the printed chapter-7 scenarios, as literally as the models allow (docs/errata.md X17) -------------
#: models/scene_printed.yaml: L_VT = 4.2 m, no yaw (eq. 3.145), Table 7.2's points, the reference camera
#: centre aimed at Table 7.1's target.
PRINTED_SCENE = "scene_printed.yaml"
#: Table 7.1, in the tool robot's base frame.
TABLE_7_1_TARGET_POSE = ((0.0, -1.0, 0.0, -1.0), (-1.0, 0.0, 0.0, 0.2), (0.0, 0.0, -1.0, 0.3), (0.0, 0.0, 0.0, 1.0))
TABLE_7_1_SCENARIO_1_START_DEG = (9.09, 10.43, 8.55, 9.70, 8.63, 8.79)
TABLE_7_1_SCENARIO_2_START_DEG = (0.0, 19.16, -22.16, 0.0, 177.01, 0.0)  # q5 outside [-125, 120] deg
TABLE_7_1_FINAL_DEG = (168.69, 26.22, 48.84, 0.0, 16.94, 78.69)
#: Table 7.2: (initial, final) camera-robot joints.
TABLE_7_2 = {
    "visual-scenario-1-printed": ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.48, 2.21, 2.05, -82.68, 9.46, 77.47)),
    "visual-scenario-2-printed": ((42.40, 21.20, 4.58, -2.86, 66.46, -42.40), (45.0, 18.59, 4.35, 0.0, 67.06, -45.0)),
}

#: visual-scenario-1's start turned 10 deg about the R1-R2 line (rounded to 0.1 deg): the start from which
#: R1/R2-only feedback (feedback_points=[0, 1]) shows section 7.2.1's result (docs/errata.md X12).
R1R2_DEMO_START_OFFSET_DEG = (-1.5, -5.2, 1.4, 29.7, -3.7, -2.0)

MIMO_SCENARIOS.update(
    {
        "tool-scenario-1-printed": (
            "Table 7.1 scenario 1 literally: the dissertation's geometry (models/scene_printed.yaml), start joints "
            "[9.09, 10.43, 8.55, 9.70, 8.63, 8.79] deg, target pose [[0,-1,0,-1],[-1,0,0,0.2],[0,0,-1,0.3]], d_q of "
            "Table 7.1; flags what is out of view (the start is 3.4 m from the camera, beyond Z_max)."
        ),
        "tool-scenario-2-printed": (
            "Table 7.1 scenario 2 literally: start at the IK of the printed start pose (the printed joints have "
            "q5 = 177.01 deg, outside joint 5's range: flagged), no disturbance."
        ),
        "tool-scenario-3-printed": "As tool-scenario-2-printed with the Table 7.1 disturbance.",
        "visual-scenario-1-printed": (
            "Table 7.2 scenario 1 literally: Table 7.2's points and joints (q = 0 -> [0.48, 2.21, 2.05, -82.68, 9.46, "
            "77.47] deg); the points are never in view, so the pinhole formulas are evaluated through Z < 0 "
            "(literal_projection) and the controller linearises at the encoder angles; flagged."
        ),
        "visual-scenario-2-printed": (
            "Table 7.2 scenario 2 literally ([42.40, 21.20, 4.58, -2.86, 66.46, -42.40] -> [45, 18.59, 4.35, 0, 67.06, "
            "-45] deg, 1 deg step disturbance on every joint), as visual-scenario-1-printed."
        ),
    }
)

DISSERTATION_CLAIMS = {
    "tool-scenario-1": {
        "settling_time_s": "< 0.3 (section 7.1.1, 'response times under 0.3 seconds')",
        "overshoot_pct": "minimal",
        "final_position_error_mm": "<= 1 (issue 5)",
        "final_orientation_error_deg": "<= 0.1 on the observable axes (issue 5)",
    },
    "tool-scenario-2": {
        "settling_time_s": "< 1 (section 7.1.1)",
        "overshoot_pct": "larger in some axes",
        "switch": "no step (issue 5)",
    },
    "tool-scenario-3": {
        "settling_time_s": "< 1 (section 7.1.1)",
        "overshoot_pct": "larger in some axes",
        "switch": "no step (issue 5)",
    },
    "visual-scenario-1": {
        "settling_time_s": "< 2 with feedforward, < 3 feedback only (section 7.2)",
        "final_feature_error_px": "feedforward+feedback: all nine <= 0.5 px; feedback only: R3 "
        "unmatched (local minimum, section 7.2.1)",
    },
}
DISSERTATION_CLAIMS["visual-scenario-2"] = DISSERTATION_CLAIMS["visual-scenario-1"]
for _n in ("1", "2", "3"):
    DISSERTATION_CLAIMS[f"tool-scenario-{_n}-printed"] = DISSERTATION_CLAIMS[f"tool-scenario-{_n}"]
for _n in ("1", "2"):
    DISSERTATION_CLAIMS[f"visual-scenario-{_n}-printed"] = DISSERTATION_CLAIMS["visual-scenario-1"]


def printed_scene():
    """The dissertation's literal chapter-7 geometry (models/scene_printed.yaml)."""

    return load_scene(Path(DEFAULT_SCENE_PATH).with_name(PRINTED_SCENE))


def tool_scenario(name: str, *, duration: float | None = None, **overrides) -> ToolScenario:
    """The named scenario's ToolScenario; ``overrides`` are its fields, plus

    - ``bolt``: [x, y, z] (m, V-bar) moves the scene's bolt, and with it the tool target (tool
      vertical on the bolt head) and the rendered bolt;
    - ``start_offset_deg`` (tool-scenario-1 only): the start relative to the target joints, instead
      of :data:`SCENARIO_1_START_OFFSET_DEG`.
    """
    if name not in MIMO_SCENARIOS or not name.startswith("tool-"):
        raise InvalidArgumentError(f"unknown MIMO scenario {name!r}; valid names: {sorted(MIMO_SCENARIOS)}")
    valid = (set(ToolScenario.__dataclass_fields__) - {"q_start_deg"}) | {"bolt", "start_offset_deg"}
    bad = sorted(set(overrides) - valid)
    if bad:
        raise ConfigError(f"unknown option(s) {bad} for {name}; valid options: {sorted(valid)}")
    kw = dict(overrides)
    bolt = kw.pop("bolt", None)
    start_offset = kw.pop("start_offset_deg", None)
    if start_offset is not None:
        start_offset = np.asarray(start_offset, float)
        if name != "tool-scenario-1":
            raise InvalidArgumentError(
                f"start_offset_deg applies to tool-scenario-1 only (the others start at Table 7.1's "
                f"pose); got it for {name}"
            )
        if start_offset.shape != (6,) or not np.all(np.isfinite(start_offset)):
            raise InvalidArgumentError(
                f"start_offset_deg must be 6 finite angles (deg); got {overrides['start_offset_deg']!r}"
            )
    if bolt is not None:
        if name.endswith("-printed"):
            raise InvalidArgumentError(
                f"bolt applies to the reference-scene scenarios, not {name} (its target is printed)"
            )
        kw["scene"] = replace(kw.get("scene") or load_scene(), bolt=bolt)  # the Scene validates it
    if name.endswith("-printed"):
        kw.setdefault("scene", printed_scene())
        kw.setdefault("X_TTe_target", np.asarray(TABLE_7_1_TARGET_POSE))
        if name == "tool-scenario-1-printed":
            q_start = list(TABLE_7_1_SCENARIO_1_START_DEG)
            kw.setdefault("d_q_deg", list(_TABLE_7_1_D_Q))
        else:
            q_start = list(np.rad2deg(inverse_kinematics(np.asarray(SCENARIO_2_START_POSE))))
            kw.setdefault("d_q_deg", [0.0] * 6 if name == "tool-scenario-2-printed" else list(_TABLE_7_1_D_Q))
        if duration is not None:
            kw["duration"] = duration
        return ToolScenario(q_start_deg=q_start, **kw)
    scene = kw.pop("scene", None) or load_scene()
    if name == "tool-scenario-1":
        offset = SCENARIO_1_START_OFFSET_DEG if start_offset is None else start_offset
        q_start = np.rad2deg(scene.q_T_target()) + np.asarray(offset)
    else:
        q_start = np.rad2deg(inverse_kinematics(np.asarray(SCENARIO_2_START_POSE)))
        kw.setdefault("d_q_deg", [0.0] * 6 if name == "tool-scenario-2" else list(_TABLE_7_1_D_Q))
    if duration is not None:
        kw["duration"] = duration
    return ToolScenario(q_start_deg=list(q_start), scene=scene, **kw)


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


def _tool_poses(q, X_VT, params=None):
    """ee poses in V-bar of the (true) tool robot, (N, 4, 4)."""
    return X_VT @ (forward_kinematics(q) if params is None else forward_kinematics(q, params))


def _angle(a, b):
    return np.rad2deg(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _held(t, values, window: float = 0.5) -> float:
    """Largest value over the last ``window`` s of the run (the issue's "held over the last 0.5 s")."""
    return float(np.max(values[t >= t[-1] - window]))


def tool_metrics(dut, series, scenario: ToolScenario, wall: float) -> dict:
    t = series["t"]
    q = series["tool_robot.state"][:, :6]
    scene = dut.scene
    X = _tool_poses(q, scene.X_VT, dut.plant_tool_params)
    X_target = scene.X_VT @ dut.X_TTe_target
    p, p_target = X[:, :3, 3], X_target[:3, 3]
    err = np.linalg.norm(p - p_target, axis=1)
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
    a, a_target = X[:, :3, 2], X_target[:3, 2]  # tool axis: the observable orientation (rotation about it is not)
    R_err = np.einsum("ji,njk->nik", X_target[:3, :3], X[:, :3, :3])
    full_angle = np.rad2deg(np.arccos(np.clip((np.trace(R_err, axis1=1, axis2=2) - 1) / 2, -1, 1)))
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
    axis_err = np.array([_angle(a_k, a_target) for a_k in a])
    return {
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
        "final_orientation_error_deg": float(_angle(a[-1], a_target)),
        "final_orientation_error_full_deg": float(full_angle[-1]),
        "orientation_note": "final_orientation_error_deg is the tool-axis (observable) error; the full error adds "
        "the rotation about the tool axis (joint 6, unobservable: feedforward only, so it "
        "keeps the joint disturbance d_q6)",
        "final_feature_error_px": float(feat_err[-1]),
        "features_out_of_view_s": float(np.sum(dt[margin < 0])),
        "min_view_margin_px": float(margin.min()),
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


def plot_tool_run(out, series, dut, scenario, name: str):
    """The tool run's pose response and joint / feature errors (cf. Fig. 7.1), titled ``name``."""
    import matplotlib.pyplot as plt

    scene = dut.scene
    t = series["t"]
    X = _tool_poses(series["tool_robot.state"][:, :6], scene.X_VT, dut.plant_tool_params)
    X_target = scene.X_VT @ dut.X_TTe_target
    fig = plt.figure(figsize=(11, 8))
    for k, axis in enumerate("XYZ"):
        ax = fig.add_subplot(2, 2, k + 1)
        ax.plot(t, X[:, k, 3], "b-", label="end effector")
        ax.axhline(X_target[k, 3], color="r", label="target")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{axis} (m, V-bar)")
        ax.grid(True)
        ax.legend()
    ax = fig.add_subplot(2, 2, 4, projection="3d")
    p = X[:, :3, 3]
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "b-")
    ax.scatter(*p[0], marker="o", color="b")
    ax.scatter(*X_target[:3, 3], marker="*", s=120, color="r")
    step = max(1, len(t) // 15)
    a = X[::step, :3, 2] * 0.1
    ax.quiver(p[::step, 0], p[::step, 1], p[::step, 2], a[:, 0], a[:, 1], a[:, 2], color="k")
    at = X_target[:3, 2] * 0.1
    ax.quiver(*X_target[:3, 3], *at, color="r")
    ax.set_title("tool pose (Fig. 7.1 d)")
    fig.suptitle(f"{name}: end-effector pose response (cf. Fig. 7.1)")
    save_figure(out, fig, "tool_pose.png")

    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(t, np.rad2deg(series["tool_robot.state"][:, :6] - dut.q_T_target))
    axs[0].set_ylabel("q - q_target (deg)")
    axs[0].set_ylim(-2, 2)
    axs[0].grid(True)
    axs[1].plot(t, series["image_features"] - series["desired_features"])
    axs[1].set_ylabel("feature error (px)")
    axs[1].set_xlabel("t (s)")
    axs[1].set_ylim(-20, 20)
    axs[1].grid(True)
    save_figure(out, fig, "joints_and_features.png")


def visual_scenario(name: str, *, duration: float | None = None, **overrides):
    valid = set(VisualScenario.__dataclass_fields__)
    bad = sorted(set(overrides) - valid)
    if bad:
        raise ConfigError(f"unknown option(s) {bad} for {name}; valid options: {sorted(valid)}")
    kw = dict(overrides)
    kw.setdefault("d_q_deg", [1.0] * 6 if name.startswith("visual-scenario-2") else [0.0] * 6)
    if name in TABLE_7_2:
        start, final = TABLE_7_2[name]
        kw.setdefault("scene", printed_scene())
        kw.setdefault("q_start_deg", list(start))
        kw.setdefault("q_target_deg", list(final))
        kw.setdefault("literal_projection", True)
        kw.setdefault("estimate", "encoders")
        kw.setdefault("require_start_in_view", False)
    if "q_start_deg" not in kw:
        kw.setdefault("q_start_offset_deg", list(VISUAL_START_OFFSET_DEG))
    if duration is not None:
        kw["duration"] = duration
    return VisualScenario(**kw)


def plot_visual_run(out, series, name, scenario):
    """Feature trajectories of R1..R3 against their targets (cf. Figs. 7.5-7.8)."""
    import matplotlib.pyplot as plt

    t = series["t"]
    f = series["image_features"].reshape(len(t), 3, 3)
    f_des = series["desired_features"][-1].reshape(3, 3)
    fig, axs = plt.subplots(3, 3, figsize=(12, 8), sharex=True)
    for i in range(3):
        for j, coord in enumerate(("u_l", "u_r", "v")):
            ax = axs[i, j]
            ax.plot(t, f[:, i, j], "b-")
            ax.axhline(f_des[i, j], color="r")
            ax.set_title(f"R{i + 1} {coord} (px)")
            ax.grid(True)
    for ax in axs[-1]:
        ax.set_xlabel("t (s)")
    mode = "feedforward + feedback" if scenario.feedforward else "feedback only"
    fig.suptitle(f"{name} ({mode}): reference-point features (blue) and targets (red)")
    save_figure(out, fig, "features.png")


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
    e_norm = np.linalg.norm(e.reshape(len(t), 9), axis=1)
    per_point = np.abs(e[-1]).max(axis=1)
    q = series["camera_robot.state"][:, :6]
    q_err = np.rad2deg(q[-1] - dut.q_V_target)
    true_vis = dut.true_visual_model  # the true robot and camera (camera-mount error included)
    X = forward_kinematics(q, dut.plant_camera_params) @ true_vis.X_EC  # the true camera
    X_t = forward_kinematics(dut.q_V_target) @ dut.visual_model.X_EC  # where the nominal model puts it
    pos_err = np.linalg.norm(X[:, :3, 3] - X_t[:3, 3], axis=1)
    R_err = np.einsum("ji,njk->nik", X_t[:3, :3], X[:, :3, :3])
    ang = np.rad2deg(np.arccos(np.clip((np.trace(R_err, axis1=1, axis2=2) - 1) / 2, -1, 1)))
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
    return {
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
        "wall_time_s": float(wall),
        "sim_time_s": float(scenario.duration),
        "real_time_factor": float(scenario.duration / wall) if wall > 0 else None,
    }


def _printed_flags(name: str, metrics: dict, dut) -> None:
    """What the literal chapter-7 scenarios get wrong, in metrics['printed'] and metrics['flags']."""

    printed, flags = {}, metrics.setdefault("flags", [])
    if name.startswith("tool-"):
        final = np.asarray(TABLE_7_1_FINAL_DEG)
        q_final = np.rad2deg(dut.q_T_target)
        printed["final_joints_printed_deg"] = final.tolist()
        printed["final_joints_ik_of_printed_pose_deg"] = q_final.tolist()
        printed["final_joints_printed_minus_ik_deg"] = (final - q_final).tolist()
        if name != "tool-scenario-1-printed":
            q_printed = np.deg2rad(TABLE_7_1_SCENARIO_2_START_DEG)
            lo, hi = np.asarray(JOINT_LIMITS).T
            bad = [f"q{j + 1}" for j in range(6) if not lo[j] <= q_printed[j] <= hi[j]]
            printed["start_joints_printed_deg"] = list(TABLE_7_1_SCENARIO_2_START_DEG)
            printed["start_joints_out_of_limits"] = bad
            if bad:
                flags.append("printed_start_joints_out_of_limits")
        if metrics.get("features_out_of_view_s", 0) > 0:
            flags.append("features_out_of_view")
    else:
        printed["final_joints_printed_deg"] = list(TABLE_7_2[name][1])
        if metrics.get("markers_in_view_fraction", 1.0) == 0.0:
            flags.append("markers_never_in_view")
    metrics["printed"] = printed


def run(
    name: str,
    *,
    out=None,
    features: str = "model",
    duration: float | None = None,
    meshcat=None,
    plots: bool = True,
    **kw,
) -> dict:
    """Run a MIMO scenario; write metrics.json, timeseries.csv and plots to ``out`` (if given)."""
    if name.startswith("visual-") and name in MIMO_SCENARIOS:
        scenario = visual_scenario(name, duration=duration, **kw)
        dut, series, wall = simulate_visual(scenario, meshcat=meshcat, features=features)
        metrics = visual_metrics(dut, series, scenario, wall)
        plot = lambda d: plot_visual_run(d, series, name, scenario)  # noqa: E731
    else:
        scenario = tool_scenario(name, duration=duration, **kw)
        dut, series, wall = simulate_tool(scenario, meshcat=meshcat, features=features)
        metrics = tool_metrics(dut, series, scenario, wall)
        plot = lambda d: plot_tool_run(d, series, dut, scenario, name)  # noqa: E731
    metrics.update(scenario=name, features=features, dissertation_claims=DISSERTATION_CLAIMS.get(name, {}))
    if name.endswith("-printed"):
        _printed_flags(name, metrics, dut)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_metrics(out, metrics)
        write_timeseries(out, series["t"], {k: v for k, v in series.items() if k != "t"})
        if plots:
            plot(out)
        if meshcat is not None:
            (out / "recording.html").write_text(meshcat.StaticHtml())
    return metrics


def _dls_measure(scenario, series) -> dict:
    """What eq. (6.34)'s lambda followed: its kind and the measure's minimum (after the first update) and final."""
    m = series["singularity_measure"][:, 0]
    return {"kind": scenario.dls_measure, "min": float(m[min(1, len(m) - 1) :].min()), "final": float(m[-1])}


_LENGTHS = ("a1", "L1", "L2", "L3", "L4", "Lt")


def _sweep_point(args):
    """One robustness run of section 7.1.2: true tool-robot ``length`` x ``scale``, controller nominal."""
    length, scale, duration = args
    m = run("tool-scenario-1", duration=duration, plots=False, plant_tool_robot_scale={length: scale})
    half = run("tool-scenario-1", duration=duration / 2, plots=False, plant_tool_robot_scale={length: scale})
    return {
        "length": length,
        "scale": scale,
        "steady_state_error_x_pct": m["steady_state_error_x_pct"],
        "final_position_error_mm": m["final_position_error_mm"],
        "final_position_error_mm_at_half_duration": half["final_position_error_mm"],
        "converging": bool(m["final_position_error_mm"] <= half["final_position_error_mm"]),
        "final_feature_error_px": m["final_feature_error_px"],
        "stable": m["stable"],
    }


def _visual_sweep_point(args):
    """One robustness run of section 7.2.2: true camera-robot ``length`` x ``scale``, controller nominal.

    Measures the steady-state error of v1 (R1, controllable) and v3 (R3) in % of the target value,
    as Figs. 7.9-7.10 do, at ``duration`` and at ``duration / 2`` (convergence check).
    """
    length, scale, duration = args

    def v_errors(d):
        scenario = visual_scenario("visual-scenario-1", duration=d, plant_camera_robot_scale={length: scale})
        dut, series, wall = simulate_visual(scenario)
        f, f_des = series["image_features"][-1], series["desired_features"][-1]
        # features [u_l, u_r, v] per point: v1 = index 2, v3 = index 8
        err = {f"v{k}_ss_pct": float(abs(f[i] - f_des[i]) / abs(f_des[i]) * 100.0) for k, i in ((1, 2), (3, 8))}
        err["final_feature_error_px"] = float(np.abs(f - f_des).max())
        err["stable"] = bool(is_stable(series["camera_robot.state"][:, :6]) and np.all(np.isfinite(f)))
        return err

    m, half = v_errors(duration), v_errors(duration / 2)
    return {
        "length": length,
        "scale": scale,
        **m,
        "final_feature_error_px_at_half_duration": half["final_feature_error_px"],
        "converging": bool(m["final_feature_error_px"] <= half["final_feature_error_px"] + 1e-3),
    }


def robustness_sweep(
    lengths=("L2", "L4"),
    scales=(0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3),
    *,
    duration: float = 6.0,
    workers: int | None = None,
    out=None,
    system: str = "tool",
) -> dict:
    """Sections 7.1.2 / 7.2.2: steady-state error with the true L2/L4 varied, the controller nominal.

    ``system="tool"``: X error (%) of the tool (Fig. 7.4). ``system="visual"``: v1 and v3 errors (%)
    of R1 and R3 (Figs. 7.9-7.10). A simple local parallel loop (processes); ``vsdrake sweep`` runs
    the same studies on Dask. ``converging`` compares the error at ``duration`` with the error at
    ``duration / 2``: a run whose error still grows is not at steady state.
    """
    from concurrent.futures import ProcessPoolExecutor

    if system not in ("tool", "visual"):
        raise InvalidArgumentError(f"system must be 'tool' or 'visual'; got {system!r}")
    for length in lengths:
        if length not in _LENGTHS:
            raise InvalidArgumentError(f"unknown length {length!r}; valid names: {sorted(_LENGTHS)}")
    jobs = [(length, float(s), duration) for length in lengths for s in scales]
    point = _sweep_point if system == "tool" else _visual_sweep_point
    with ProcessPoolExecutor(max_workers=workers) as pool:
        points = list(pool.map(point, jobs))
    keys = ("steady_state_error_x_pct",) if system == "tool" else ("v1_ss_pct", "v3_ss_pct")
    result = {
        "system": system,
        "points": points,
        "duration_s": duration,
        "dissertation": (
            "tool: 50-110% keeps < 1% (section 7.1.2)"
            if system == "tool"
            else "visual: L2 90-110%, L4 60-130% keep < 1% (section 7.2.2)"
        ),
    }
    for length in lengths:
        ok = [
            p["scale"]
            for p in points
            if p["length"] == length and p["converging"] and p["stable"] and all(p[k] < 1.0 for k in keys)
        ]
        result[f"{length}_scales_below_1pct"] = ok
    if out is not None:
        write_metrics(Path(out), result, name=f"robustness_{system}.json")
    return result
