"""The stages of ``full-sequence`` (Figs. 2.2-2.3): stage 1's search, stage 2's camera-adjustment target and
hand-over, each stage's metrics and checks, and the replay of a stage into the combined recording.
"""

from __future__ import annotations

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.control.metrics import is_stable, settling_time
from vsdrake.diagrams.scene import set_scene_positions
from vsdrake.diagrams.search import build_camera_search, make_problem, simulate_camera_search
from vsdrake.errors import VsdrakeError
from vsdrake.kinematics import UnreachablePoseError, forward_kinematics, inverse_kinematics
from vsdrake.maps.mimo import VisualModel, points_in_camera_visual
from vsdrake.models.scene import load_scene
from vsdrake.models.scene import look_at as look_at_pose
from vsdrake.scenarios.mimo import plot_visual_run, tool_metrics, visual_metrics
from vsdrake.scenarios.output import save_figure
from vsdrake.scenarios.search import CameraLocation, locate_camera
from vsdrake.search.algorithm import FieldEnvironment
from vsdrake.search.space import camera_poses

#: Frames per second of the combined recording (Meshcat's and MeshcatVisualizer's default).
RECORDING_FPS = 64.0

__all__ = [
    "RECORDING_FPS",
    "HandOverError",
    "averaging_frames",
    "camera_adjustment_target",
    "locate_stage1",
    "plot_stage2",
    "replay",
    "stage1_metrics",
    "stage2_metrics",
    "stage3_metrics",
]


class HandOverError(VsdrakeError, ValueError):
    """A stage's result cannot be handed to the next stage (unreachable, or markers not in view)."""


def _check_choice(name, value, valid):
    if value not in valid:
        raise ConfigError(f"{name} must be one of {list(valid)}; got {value!r}")


def camera_adjustment_target(p_VC, q_V_found, scene=None, *, look_at=None):
    """Stage 2's target: the camera at the found centre ``p_VC``, re-aimed like q-bar_V.

    Parameters
    ----------
    p_VC : (3,)
        Camera centre found by stage 1 (m, V-bar).
    q_V_found : (6,)
        Camera-robot joints at the found node (rad): the IK branch and the wrap of joints 4 and 6
        nearest these are taken (the shortest move).
    scene : Scene, optional
        Default ``models/scene.yaml``.
    look_at : (3,), optional
        Point the optical axis passes through (m, V-bar); default the scene's ``camera.look_at``,
        the point that defines q-bar_V.

    Returns
    -------
    X_VC : (4, 4)
        Camera pose (:func:`~vsdrake.models.scene.look_at`: baseline horizontal).
    q_V_target : (6,)
        Camera-robot joints (rad) with ``FK(q) X_EC = X_VC``.

    Raises
    ------
    HandOverError
        The pose is outside the camera robot's workspace or joint limits, or R1..R3 are not all in
        view there (phi, and so stage 2's feedback, needs all three).
    """

    scene = load_scene() if scene is None else scene
    p_VC = np.asarray(p_VC, float)
    target = np.asarray(scene.camera.look_at if look_at is None else look_at, float)
    if p_VC.shape != (3,) or target.shape != (3,) or not (np.all(np.isfinite(p_VC)) and np.all(np.isfinite(target))):
        raise HandOverError(f"p_VC and look_at must be three finite numbers each; got {p_VC!r} and {target!r}")
    try:
        X_VC = look_at_pose(p_VC, target)
    except ValueError as exc:
        raise HandOverError(f"cannot aim the camera at {target.tolist()} from {p_VC.tolist()}: {exc}") from exc
    try:
        q = inverse_kinematics(X_VC @ np.linalg.inv(scene.X_EC), q_prev=np.asarray(q_V_found, float))
    except UnreachablePoseError as exc:
        raise HandOverError(
            f"the camera robot cannot put the camera at {np.round(p_VC, 4).tolist()} m aimed at "
            f"{np.round(target, 4).tolist()} m: {exc}"
        ) from exc
    model = VisualModel.from_scene(scene)
    visible = model.camera.visible(points_in_camera_visual(q, model))
    if not np.all(visible):
        raise HandOverError(
            f"reference markers R1..R3 are not all in view from the found camera position "
            f"{np.round(p_VC, 4).tolist()} m aimed at {np.round(target, 4).tolist()} m (visible: "
            f"{np.asarray(visible).tolist()}); stage 2 has no feature target there"
        )
    return X_VC, q


def averaging_frames(pictures_needed: int, max_average_frames: int) -> int:
    """Frames per averaged image in stage 2: stage 1's N, capped at ``max_average_frames``."""
    for name, v in (("pictures_needed", pictures_needed), ("max_average_frames", max_average_frames)):
        if isinstance(v, bool) or int(v) != v or v < 1:
            raise ConfigError(f"{name} must be an integer >= 1; got {v!r}")
    return int(min(int(pictures_needed), int(max_average_frames)))


# -- stage 1 ---------------------------------------------------------------------------------------
def locate_stage1(scene, meshcat, *, mode, driver, seed, resolution, field, q_tool, max_time):
    """Stage 1 as :func:`~vsdrake.scenarios.search.locate_camera`, but with the tool robot at ``q_tool``.

    ``locate_camera`` has no tool-robot keyword (its diagram holds the tool on its target); the
    diagram branch below is its own, with ``q_tool`` passed to ``build_camera_search``.
    """

    problem = make_problem(resolution=resolution, field=field, seed=seed, scene=scene).with_config(tie_break="random")
    if driver == "library":
        return locate_camera(scene, mode=mode, driver="library", seed=seed, problem=problem)

    diagram = build_camera_search(problem, meshcat, mode=mode, noise_seed=int(seed), q_tool=q_tool)
    diagram_run = simulate_camera_search(diagram, max_time=max_time)  # recorded if run() started a recording
    result, P = diagram_run.result, problem.nodes
    node = int(result.final_node)
    field_env = FieldEnvironment(P, problem.field, problem.sigma_target)
    g_N = int(field_env.N.min())
    return CameraLocation(
        node=node,
        p_VC=P[node].copy(),
        X_VC=camera_poses(P[node], problem.space.R_VC)[0],
        X_VE=problem.space.X_VE[node].copy(),
        q_V=problem.q[node].copy(),
        pictures_needed=int(result.final_pictures),
        sigma=float(field_env.sigma[node]),
        reached_global_minimum=bool(field_env.N[node] == g_N),
        global_min_pictures_needed=g_N,
        result=result,
        problem=problem,
        diagram_run=diagram_run,
        environment=None,
    )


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
        "final_feature_error_px": _check(final_err, "all nine <= 0.5 px (section 7.2)", final_err <= 0.5),
    }
    return m


def plot_stage2(out, series, scenario, q_target):
    import matplotlib.pyplot as plt

    plot_visual_run(out, series, "full-sequence stage 2", scenario)
    t = series["t"]
    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(t, np.rad2deg(series["camera_robot.state"][:, :6] - q_target))
    axs[0].set_ylabel("q_V - q_V_target (deg)")
    axs[0].legend([f"q{j + 1}" for j in range(6)], ncol=6, fontsize="small")
    axs[0].grid(True)
    axs[1].plot(t, np.rad2deg(series["camera_robot.state"][:, :6] - q_target))
    axs[1].set_ylim(-0.5, 0.5)
    axs[1].set_ylabel("zoom (deg)")
    axs[1].set_xlabel("t (s)")
    axs[1].grid(True)
    fig.suptitle("stage 2: camera-robot joints from the found pose to the re-aimed target")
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
    m["first_finite_features_s"] = t_first
    m.update(stage="tool manipulation", features=features, scenario="full-sequence stage 3 (tool-scenario-1)")
    m["handover"] = {
        "q_V_rad": np.asarray(q_V).tolist(),
        "q_V_deg": np.rad2deg(q_V).tolist(),
        "q_V_held_by_tool_system_rad": dut.q_V.tolist(),
    }
    checks = {
        "settling_time_s": ("< 0.3 s (section 7.1.1)", lambda v: v < 0.3),
        "final_position_error_mm": ("<= 1 mm (issue 5)", lambda v: v <= 1.0),
        "final_orientation_error_deg": ("<= 0.1 deg, tool axis (issue 5)", lambda v: v <= 0.1),
    }
    m["checks"] = {"stable": _check(m["stable"], "bounded, finite features once detected", m["stable"])}
    m["checks"].update({k: _check(m[k], claim, ok(m[k])) for k, (claim, ok) in checks.items()})
    return m


# -- recording -------------------------------------------------------------------------------------
def replay(meshcat, scene_diagram, t_offset, t, q_V, q_T):
    """Replay a logged trajectory into the current Meshcat animation at ``t_offset + t``."""

    t = np.asarray(t, float)
    frames = np.arange(0.0, t[-1] + 0.5 / RECORDING_FPS, 1.0 / RECORDING_FPS)
    frames = np.minimum(frames, t[-1])
    qv = np.column_stack([np.interp(frames, t, q_V[:, j]) for j in range(6)])
    qt = np.column_stack([np.interp(frames, t, q_T[:, j]) for j in range(6)])
    context = scene_diagram.CreateDefaultContext()
    for tk, a, b in zip(frames, qv, qt):
        context.SetTime(float(t_offset + tk))
        set_scene_positions(scene_diagram, context, q_V=a, q_T=b)
        scene_diagram.ForcedPublish(context)


def _check(value, claim, ok) -> dict:
    return {"value": value, "claim": claim, "passed": bool(ok)}


# -- the runner ------------------------------------------------------------------------------------
