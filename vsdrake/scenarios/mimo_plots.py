"""The plot set of the MIMO runs (cf. Figs. 7.1, 7.5-7.8), written next to their metrics.

:func:`tool_run_figures` / :func:`visual_run_figures` turn a run's logged series (``simulate_tool`` /
``simulate_visual``) and its built system's parameters into {file name: figure} with the pure functions of
:mod:`vsdrake.scenarios.plots`; :func:`plot_tool_run` / :func:`plot_visual_run` save them in ``out``.
"""

from __future__ import annotations

import numpy as np

from vsdrake.models.irb4600 import IRB4600_MAX_SPEED_DEG_S
from vsdrake.models.limits import resolve_limits
from vsdrake.scenarios.mimo_metrics import FEATURE_BAND_PX, POSITION_BAND_MM, camera_pose_errors, tool_pose_errors
from vsdrake.scenarios.output import save_figures
from vsdrake.scenarios.plots import (
    feature_coordinates_figure,
    feature_error_figure,
    image_plane_figure,
    jacobian_figure,
    joint_angles_figure,
    joint_velocities_figure,
    pose_error_figure,
    tool_pose_figure,
)

__all__ = ["tool_run_figures", "visual_run_figures", "plot_tool_run", "plot_visual_run", "TOOL_PLOTS", "VISUAL_PLOTS"]

#: The files a tool run writes (and what each shows: :mod:`vsdrake.scenarios.plots`).
TOOL_PLOTS = (
    "tool_pose.png",
    "image_plane.png",
    "feature_error.png",
    "pose_error.png",
    "joint_angles.png",
    "joint_velocities.png",
    "jacobian.png",
)
#: The files a camera-adjustment run writes.
VISUAL_PLOTS = (
    "features.png",
    "image_plane.png",
    "feature_error.png",
    "pose_error.png",
    "joint_angles.png",
    "joint_velocities.png",
    "jacobian.png",
)


def _speed(scenario):
    """(speed limits rad/s, enforced?, name): the run's limits, else the IRB 4600's axis speeds for reference."""
    limits = resolve_limits(scenario.limits)
    if limits is None:
        return np.deg2rad(IRB4600_MAX_SPEED_DEG_S), False, "ideal"
    return limits.speed, True, limits.name


def _dls(scenario) -> dict:
    """Eq. (6.34)-(6.35)'s constants of the run."""
    return dict(
        lambda_max=scenario.dls_lambda_max,
        delta=scenario.dls_delta,
        sigma_th=scenario.dls_sigma_th,
        dls_measure=scenario.dls_measure,
    )


def _common(series, name, robot, state, q_target, joint_limits, camera, names, scenario) -> dict:
    """The figures both kinds share: image plane, feature error, joints, Jacobian (the switch panel is the caller's)."""
    t = series["t"]
    speed, enforced, limits_name = _speed(scenario)
    x = series[state]
    return {
        "image_plane.png": image_plane_figure(
            series["image_features"],
            series["desired_features"],
            image_size=(camera.width, camera.height),
            names=names,
            title=f"{name}: image-plane trajectories of {', '.join(names)}",
        ),
        "feature_error.png": feature_error_figure(
            t,
            series["image_features"],
            series["desired_features"],
            band_px=FEATURE_BAND_PX,
            title=f"{name}: feature error",
        ),
        "joint_angles.png": joint_angles_figure(
            t, x[:, :6], q_target, joint_limits, robot=robot, title=f"{name}: {robot} joint angles"
        ),
        "joint_velocities.png": joint_velocities_figure(
            t,
            x[:, 6:12],
            speed,
            enforced=enforced,
            limits_name=limits_name,
            robot=robot,
            title=f"{name}: {robot} joint velocities (limits: {limits_name})",
        ),
    }


def tool_run_figures(series, dut, scenario, name: str) -> dict:
    """A tool run's plots (:data:`TOOL_PLOTS`) as {file name: figure}, titled ``name``."""
    t = series["t"]
    pose = tool_pose_errors(dut, series)
    model = dut.tool_model
    names = [f"I{i + 1}" for i in range(model.n_points)]
    figs = {
        "tool_pose.png": tool_pose_figure(
            t, pose["X"], pose["X_target"], title=f"{name}: end-effector pose response (cf. Fig. 7.1)"
        ),
        **_common(
            series,
            name,
            "tool robot",
            "tool_robot.state",
            dut.q_T_target,
            dut.plant_tool_params.joint_limits,
            model.camera,
            names,
            scenario,
        ),
        "pose_error.png": pose_error_figure(
            t,
            pose["position_m"],
            {"tool axis (observable)": pose["axis_deg"], "full rotation (adds the unobservable q6)": pose["full_deg"]},
            band_mm=POSITION_BAND_MM,
            what="tool end effector",
            title=f"{name}: tool pose error against the target",
        ),
        "jacobian.png": jacobian_figure(
            t,
            series["sigma_min"][:, 0],
            series["damping"][:, 0],
            measure=series["singularity_measure"][:, 0],
            active_source=series["active_source"][:, 0],
            title=f"{name}: J_H conditioning, DLS damping and the bumpless switch",
            **_dls(scenario),
        ),
    }
    return {k: figs[k] for k in TOOL_PLOTS}


def visual_run_figures(series, dut, scenario, name: str) -> dict:
    """A camera-adjustment run's plots (:data:`VISUAL_PLOTS`) as {file name: figure}, titled ``name``."""
    t = series["t"]
    pose = camera_pose_errors(dut, series)
    model = dut.visual_model
    names = [f"R{i + 1}" for i in range(model.n_points)]
    mode = "feedforward + feedback" if scenario.feedforward else "feedback only"
    figs = {
        "features.png": feature_coordinates_figure(
            t,
            series["image_features"],
            series["desired_features"],
            names=names,
            title=f"{name} ({mode}): reference-point features against their targets (cf. Figs. 7.5-7.8)",
        ),
        **_common(
            series,
            name,
            "camera robot",
            "camera_robot.state",
            dut.q_V_target,
            dut.plant_camera_params.joint_limits,
            model.camera,
            names,
            scenario,
        ),
        "pose_error.png": pose_error_figure(
            t,
            pose["position_m"],
            {"camera rotation": pose["angle_deg"]},
            band_mm=POSITION_BAND_MM,
            what="camera",
            title=f"{name}: camera pose error against the target pose",
        ),
        "jacobian.png": jacobian_figure(
            t,
            series["sigma_min"][:, 0],
            series["damping"][:, 0],
            measure=series["singularity_measure"][:, 0],
            markers_valid=series["features_valid"],
            title=f"{name}: J_Psi conditioning and DLS damping",
            **_dls(scenario),
        ),
    }
    return {k: figs[k] for k in VISUAL_PLOTS}


def plot_tool_run(out, series, dut, scenario, name: str):
    """Write a tool run's plots (:func:`tool_run_figures`) to ``out``; return their paths."""
    return save_figures(out, tool_run_figures(series, dut, scenario, name))


def plot_visual_run(out, series, dut, scenario, name: str):
    """Write a camera-adjustment run's plots (:func:`visual_run_figures`) to ``out``; return their paths."""
    return save_figures(out, visual_run_figures(series, dut, scenario, name))
