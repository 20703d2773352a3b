"""The ``full-sequence`` scenario: the three stages of Figs. 2.2-2.3 in one run (issue 6, item 7).

stage 1, search (chapter 4)
    :func:`~vsdrake.scenarios.search.locate_camera`'s search, by default on the simulated robot
    (``search_driver="diagram"``). It hands over the found node: camera centre ``p_VC``, joints
    ``q_V`` (the node's IK solution), pictures needed ``N`` and the field's noise ``sigma`` there.
stage 2, camera adjustment (section 2.4, Fig. 2.4; chapter 6.2)
    The visual system (:func:`~vsdrake.diagrams.visual_system.simulate_visual`) starts at the
    found joints ``q_V``. At the found node the camera looks straight down (section 4.3.3's
    search orientation), so reference marker R2 is out of view. The target keeps the found
    centre ``p_VC`` and re-aims the camera with the construction of q-bar_V
    (:func:`~vsdrake.models.scene.look_at` towards the scene's ``camera.look_at``, next to
    the bolt), converted to joints by the analytic IK nearest the found joints
    (:func:`camera_adjustment_target`). The start may have R1..R3 out of view
    (``require_start_in_view=False``): the feedforward moves the camera, the feedback holds
    until all three markers are seen. With ``features="rendered"`` each lens's image gets the
    found node's noise ``sigma`` and the camera delivers one average of
    ``min(N, max_average_frames)`` frames (eqs. 1.4-1.5).
stage 3, tool manipulation (section 2.5; chapter 6.1)
    ``tool-scenario-1`` (:func:`~vsdrake.scenarios.mimo.tool_scenario`) with the camera robot
    held at stage 2's final (simulated) camera joints. During stages 1 and 2 the tool robot holds
    stage 3's start pose, so the cell does not jump between stages.

Outputs: ``OUT/stage1_search/``, ``OUT/stage2_camera_adjustment/`` and ``OUT/stage3_tool/``
(``metrics.json``; stages 2-3 also ``timeseries.csv`` and plots), a summary ``OUT/metrics.json``
(found node and pose, the joints handed over at each stage, per-stage checks and wall times)
and one Meshcat recording ``OUT/recording.html``.

Status and checks. A stage is ``completed`` or ``failed``. It fails if it raises, or if it
cannot hand over: stage 2 must end stable with R1..R3 detected in its final frame, and the
re-aimed camera must be able to see the tool target (checked before stage 2 runs; stage 3's
builder checks it again at the final joints). A failed stage writes its ``metrics.json`` with
``status: failed``, the error and what it had measured; the later stages are not run, the summary
says which stage failed, and :func:`run` raises :class:`SequenceError` after writing it. A
completed stage also carries ``checks``: its numbers next to the dissertation's claims (stage 2:
section 7.2's 0.5 px; stage 3: tool-scenario-1's settling < 0.3 s, 1 mm, 0.1 deg), each with a
verdict. A missed claim is reported (``passed: false``), not an error: the hand-over is valid.

The recording. A ``MeshcatVisualizer`` records each frame at its context's time, so three
simulations that each start at t = 0 would overwrite one another's frames; and
``Meshcat.StartRecording`` discards the frames recorded so far (pydrake 1.51.1, checked), so the
stages cannot each open their own session either. :func:`run` opens one recording session.
Stage 1 (diagram driver) records live through its own ``MeshcatVisualizer`` on [0, T1]. Stages
2 and 3 are simulated without Meshcat, exactly as their stand-alone runners do, and their logged
joint trajectories are replayed afterwards into the same animation at [T1, T1 + T2] and
[T1 + T2, T1 + T2 + T3] through a :func:`~vsdrake.diagrams.scene.build_scene` visualizer (same
geometry paths) at 64 frames/s. The robot a stage holds (the tool robot in stage 2, the camera
robot in stage 3) is drawn at its held reference, where it starts at rest. With the library
search driver no robot moves in stage 1 and the recording starts at stage 2.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.control.metrics import is_stable, settling_time
from vsdrake.diagrams.scene import build_scene, set_scene_positions
from vsdrake.diagrams.search import build_camera_search, make_problem, simulate_camera_search
from vsdrake.diagrams.tool_system import simulate_tool
from vsdrake.diagrams.visual_system import VisualScenario, simulate_visual
from vsdrake.errors import VsdrakeError
from vsdrake.kinematics import UnreachablePoseError, forward_kinematics, inverse_kinematics
from vsdrake.maps.mimo import ToolModel, VisualModel, points_in_camera_visual, tool_points_in_camera
from vsdrake.models.scene import load_scene
from vsdrake.models.scene import look_at as look_at_pose
from vsdrake.scenarios.mimo import plot_tool_run, plot_visual_run, tool_metrics, tool_scenario, visual_metrics
from vsdrake.scenarios.output import json_safe, save_figure, write_metrics, write_timeseries
from vsdrake.scenarios.search import CameraLocation, locate_camera
from vsdrake.search.algorithm import FieldEnvironment
from vsdrake.search.space import camera_poses

__all__ = [
    "SEQUENCE_SCENARIOS",
    "STAGES",
    "HandOverError",
    "SequenceError",
    "camera_adjustment_target",
    "averaging_frames",
    "run",
]

SEQUENCE_SCENARIOS: dict[str, str] = {
    "full-sequence": (
        "Figs. 2.2-2.3 end to end: stage 1 camera-location search (simulated robot), stage 2 camera-adjustment "
        "IBVS from the found pose (re-aimed at the workpiece; rendered images with the found node's noise, "
        "averaged over its N pictures), stage 3 tool-scenario-1 from stage 2's final camera pose; one Meshcat "
        "recording and one metrics.json per stage"
    ),
}

#: Output sub-directory of each stage, in order.
STAGES = ("stage1_search", "stage2_camera_adjustment", "stage3_tool")

FEATURES = ("model", "rendered")
SEARCH_MODES = ("fast", "rendered")
SEARCH_DRIVERS = ("library", "diagram")

#: Frames per second of the combined recording (Meshcat's and MeshcatVisualizer's default).
RECORDING_FPS = 64.0

_DEFAULT_STAGE_DURATION_S = 2.0


class HandOverError(VsdrakeError, ValueError):
    """A stage's result cannot be handed to the next stage (unreachable, or markers not in view)."""


class SequenceError(VsdrakeError, ValueError):
    """A stage failed; raised by :func:`run` after every output (and the summary) is written.

    ``metrics`` holds the summary that ``OUT/metrics.json`` has.
    """

    def __init__(self, message: str, metrics: dict):
        super().__init__(message)
        self.metrics = metrics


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
def _locate(scene, meshcat, *, mode, driver, seed, resolution, field, q_tool, max_time):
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


def _stage1_metrics(loc, *, mode, driver, seed, resolution, field) -> dict:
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


def _stage2_metrics(dut, series, scenario, wall, *, loc, q_target, X_VC, look_at, n_used, cap, features) -> dict:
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


def _plot_stage2(out, series, scenario, q_target):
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
def _stage3_metrics(dut, series, scenario, wall, *, q_V, features) -> dict:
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
def _replay(meshcat, scene_diagram, t_offset, t, q_V, q_T):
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
def run(
    name: str = "full-sequence",
    *,
    out=None,
    duration=None,
    meshcat=None,
    features: str = "rendered",
    seed: int = 0,
    search_mode: str = "fast",
    search_driver: str = "diagram",
    resolution: float = 0.025,
    field: str = "dissertation",
    max_average_frames: int = 16,
    stage2_duration: float | None = None,
    stage3_duration: float | None = None,
    look_at=None,
    record: bool = True,
    plots: bool = True,
    max_search_time: float = 120.0,
    stream=None,
) -> dict:
    """Run the three stages into ``out``; return the summary (also ``out/metrics.json``).

    Parameters
    ----------
    out : path, optional
        Output directory (default ``results/full-sequence``).
    duration : float, optional
        Simulated time of stages 2 and 3 each (s); shorthand for both ``stage2_duration`` and
        ``stage3_duration`` (default 2 s each).
    meshcat : Meshcat, optional
        Record into this Meshcat; without it (and ``record=True``) a private ``Meshcat`` records.
    features : {"rendered", "model"}
        Image features of stages 2 and 3: rendered ZED 2 images (1920 x 1080, 30 fps, pixel-area
        integrated marker windows; stage 2 with the found node's noise and a running average of up
        to N frames while the camera is still) or the analytic maps (a quick run).
    seed : int
        Search field and tie-break seed (stage 1).
    search_mode : {"fast", "rendered"}
        Where stage 1's N comes from (the NoiseField, or rendered images and Algorithm 1).
    search_driver : {"diagram", "library"}
        Stage 1 on the simulated robot (recorded) or the pure search loop (no robot moves).
    resolution : float
        Stage 1's grid spacing (m); 0.05 is a coarse, fast grid.
    field : {"dissertation", "two_minima", "random"}
        Stage 1's noise field.
    max_average_frames : int
        Cap on stage 2's frames per averaged image (N = min(stage 1's N, cap)). With the running
        average the measurement rate stays the camera's; the cap bounds the average's memory.
        Both N and the cap are reported.
    stage2_duration, stage3_duration : float, optional
        Simulated time of each stage (s).
    look_at : (3,), optional
        Where stage 2 aims the camera (default the scene's ``camera.look_at``).
    record : bool
        Write ``out/recording.html``.
    plots : bool
        Write the stage 2-3 plots.
    max_search_time : float
        Simulated-time limit of stage 1's diagram driver (s).
    stream : file, optional
        Progress lines (default stdout).

    Raises
    ------
    ConfigError
        A bad option (before anything runs).
    SequenceError
        A stage failed; its metrics.json has the error and the summary is written first.
    """
    if name not in SEQUENCE_SCENARIOS:
        raise ConfigError(f"unknown sequence scenario {name!r}; valid names: {sorted(SEQUENCE_SCENARIOS)}")
    _check_choice("features", features, FEATURES)
    _check_choice("search_mode", search_mode, SEARCH_MODES)
    _check_choice("search_driver", search_driver, SEARCH_DRIVERS)
    _check_choice("field", field, ("dissertation", "two_minima", "random"))
    averaging_frames(1, max_average_frames)  # validates the cap
    durations = {}
    for key, value in (("stage2_duration", stage2_duration), ("stage3_duration", stage3_duration)):
        if duration is not None and value is not None and value != duration:
            raise ConfigError(f"conflicting options: duration={duration} and {key}={value}; give one")
        v = value if value is not None else (duration if duration is not None else _DEFAULT_STAGE_DURATION_S)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
            raise ConfigError(f"{key} must be a number of seconds > 0; got {v!r}")
        durations[key] = float(v)
    stream = sys.stdout if stream is None else stream
    out = Path("results") / name if out is None else Path(out)

    scene = load_scene()
    look_at = np.asarray(scene.camera.look_at if look_at is None else look_at, float)
    if record and meshcat is None:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
    if not record:
        meshcat = None
    if meshcat is not None:
        meshcat.Delete()
        meshcat.DeleteRecording()
        # One recording session for all stages: StartRecording discards the frames recorded so far.
        meshcat.StartRecording(frames_per_second=RECORDING_FPS)

    wall0 = time.perf_counter()
    summary = {
        "scenario": name,
        "features": features,
        "search_mode": search_mode,
        "search_driver": search_driver,
        "seed": seed,
        "grid_resolution_m": resolution,
        "field": field,
        "durations_s": durations,
        "stages": {s: {"status": "not_run"} for s in STAGES},
        "completed": False,
        "passed": False,
        "failed_stage": None,
        "error": None,
    }
    segments = []  # (stage, t_offset, t, q_V, q_T) for the recording
    t_offset = 0.0

    def stage(key, label, body):
        """Run ``body() -> metrics``; record status, wall time and checks; False if it failed."""
        sub = out / key
        t0 = time.perf_counter()
        try:
            m = body(sub)
        except Exception as exc:  # noqa: BLE001 - a failed stage is written, and the sequence stops
            err = f"{type(exc).__name__}: {exc}"
            wall = time.perf_counter() - t0
            partial = state.get("partial", {}).get(key, {})  # what the stage measured before it failed
            write_metrics(sub, {**partial, "stage": label, "status": "failed", "error": err, "stage_wall_time_s": wall})
            summary["stages"][key] = {"status": "failed", "error": err, "wall_time_s": wall, "out": str(sub)}
            summary.update(failed_stage=key, error=err)
            print(f"{key}: FAILED ({err})", file=stream, flush=True)
            return False
        wall = time.perf_counter() - t0
        m["status"] = "completed"
        m["stage_wall_time_s"] = wall
        write_metrics(sub, m)
        checks = m.get("checks", {})
        summary["stages"][key] = {
            "status": "completed",
            "passed": all(c["passed"] for c in checks.values()),
            "checks": checks,
            "wall_time_s": wall,
            "out": str(sub),
        }
        print(
            f"{key}: "
            + ", ".join(
                f"{k}={c['value']:.4g}{'' if c['passed'] else ' (NOT ' + c['claim'] + ')'}"
                if isinstance(c["value"], float)
                else f"{k}={c['value']}"
                for k, c in checks.items()
            )
            + f" [{wall:.1f} s wall]",
            file=stream,
            flush=True,
        )
        return True

    stage3 = tool_scenario("tool-scenario-1", scene=scene, duration=durations["stage3_duration"])
    q_T_start = np.deg2rad(np.asarray(stage3.q_start_deg, float))
    state = {}

    # -- stage 1 ------------------------------------------------------------------------------------
    def stage1(sub):
        loc = _locate(
            scene,
            meshcat if search_driver == "diagram" else None,
            mode=search_mode,
            driver=search_driver,
            seed=seed,
            resolution=resolution,
            field=field,
            q_tool=q_T_start,
            max_time=max_search_time,
        )
        state["loc"] = loc
        m = _stage1_metrics(loc, mode=search_mode, driver=search_driver, seed=seed, resolution=resolution, field=field)
        m["q_T_held_deg"] = np.rad2deg(q_T_start).tolist()
        return m

    ok = stage("stage1_search", "search", stage1)
    loc = state.get("loc")
    if loc is not None:
        summary["found"] = {
            "node": loc.node,
            "p_VC_m": loc.p_VC.tolist(),
            "q_V_rad": loc.q_V.tolist(),
            "q_V_deg": np.rad2deg(loc.q_V).tolist(),
            "pictures_needed": loc.pictures_needed,
            "sigma": loc.sigma,
            "reached_global_minimum": loc.reached_global_minimum,
        }
        if loc.diagram_run is not None and meshcat is not None:
            t_offset = float(loc.diagram_run.sim_time)
            segments.append(("stage1_search", 0.0, t_offset))

    # -- stage 2 ------------------------------------------------------------------------------------
    def stage2(sub):
        X_VC, q_target = camera_adjustment_target(loc.p_VC, loc.q_V, scene, look_at=look_at)
        tool_model = ToolModel.from_scene(scene, q_V=q_target)  # fail now rather than after stage 2
        if not np.all(tool_model.camera.visible(tool_points_in_camera(scene.q_T_target(), tool_model))):
            raise HandOverError(
                "the tool target would not be in view of the re-aimed camera at "
                f"{np.round(loc.p_VC, 4).tolist()} m; stage 3 could not run"
            )
        n_used = averaging_frames(loc.pictures_needed, max_average_frames)
        noise = dict(image_noise_sigma=loc.sigma, average_frames=n_used) if features == "rendered" else {}
        scenario = VisualScenario(
            q_start_deg=np.rad2deg(loc.q_V).tolist(),
            q_target_deg=np.rad2deg(q_target).tolist(),
            require_start_in_view=False,
            q_T_deg=np.rad2deg(q_T_start).tolist(),
            duration=durations["stage2_duration"],
            scene=scene,
            **noise,
        )
        dut, series, wall = simulate_visual(scenario, features=features)
        m = _stage2_metrics(
            dut,
            series,
            scenario,
            wall,
            loc=loc,
            q_target=q_target,
            X_VC=X_VC,
            look_at=look_at,
            n_used=n_used,
            cap=int(max_average_frames),
            features=features,
        )
        write_timeseries(sub, series["t"], {k: v for k, v in series.items() if k != "t"})
        if plots:
            _plot_stage2(sub, series, scenario, q_target)
        q_final = series["camera_robot.state"][-1, :6]
        state.setdefault("partial", {})["stage2_camera_adjustment"] = m
        if not (m["stable"] and np.all(np.isfinite(q_final)) and m["checks"]["markers_seen_at_end"]["passed"]):
            raise HandOverError(
                f"stage 2 ended without a camera pose to hand over (stable: {m['stable']}, markers "
                f"valid in the final frame: {m['markers_valid_final']})"
            )
        state["q_V_final"] = q_final.copy()
        state["stage2_series"] = series
        state["q_T_held"] = dut.q_T.copy()
        summary["handover"] = {"stage2": m["handover"]}
        summary["averaging"] = m["averaging"]
        return m

    if ok:
        ok = stage("stage2_camera_adjustment", "camera adjustment", stage2)
        if "stage2_series" in state and meshcat is not None:
            s = state["stage2_series"]
            segments.append(("stage2_camera_adjustment", t_offset, t_offset + s["t"][-1]))
            state["replay2"] = (
                t_offset,
                s["t"],
                s["camera_robot.state"][:, :6],
                np.tile(state["q_T_held"], (len(s["t"]), 1)),
            )
            t_offset += float(s["t"][-1])

    # -- stage 3 ------------------------------------------------------------------------------------
    def stage3_body(sub):
        q_V = state["q_V_final"]
        scenario = tool_scenario(
            "tool-scenario-1", scene=scene, duration=durations["stage3_duration"], q_V_deg=np.rad2deg(q_V).tolist()
        )
        dut, series, wall = simulate_tool(scenario, features=features)
        m = _stage3_metrics(dut, series, scenario, wall, q_V=q_V, features=features)
        write_timeseries(sub, series["t"], {k: v for k, v in series.items() if k != "t"})
        if plots:
            plot_tool_run(sub, series, dut, scenario, "full-sequence stage 3")
        state["stage3_series"] = series
        summary["handover"]["stage3"] = m["handover"]
        return m

    if ok:
        ok = stage("stage3_tool", "tool manipulation", stage3_body)
        if "stage3_series" in state and meshcat is not None:
            s = state["stage3_series"]
            segments.append(("stage3_tool", t_offset, t_offset + s["t"][-1]))
            state["replay3"] = (
                t_offset,
                s["t"],
                np.tile(state["q_V_final"], (len(s["t"]), 1)),
                s["tool_robot.state"][:, :6],
            )

    # -- recording and summary ---------------------------------------------------------------------
    if meshcat is not None:
        t0 = time.perf_counter()
        replays = [state[k] for k in ("replay2", "replay3") if k in state]
        if replays:
            scene_diagram = build_scene(scene, meshcat)
            for args in replays:
                _replay(meshcat, scene_diagram, *args)
        meshcat.StopRecording()
        meshcat.PublishRecording()
        out.mkdir(parents=True, exist_ok=True)
        (out / "recording.html").write_text(meshcat.StaticHtml())
        summary["recording"] = {
            "path": str(out / "recording.html"),
            "frames_per_second": RECORDING_FPS,
            "stage_time_offsets_s": {k: [a, b] for k, a, b in segments},
            "how": "stage 1 live (diagram driver), stages 2-3 replayed from their logged joint trajectories",
            "wall_time_s": time.perf_counter() - t0,
        }
    summary["completed"] = all(summary["stages"][s]["status"] == "completed" for s in STAGES)
    summary["passed"] = summary["completed"] and all(summary["stages"][s]["passed"] for s in STAGES)
    summary["wall_time_s"] = time.perf_counter() - wall0
    write_metrics(out, summary)
    summary = json_safe(summary)
    print(
        f"full-sequence: completed={summary['completed']}, all checks passed={summary['passed']}, "
        f"{summary['wall_time_s']:.1f} s wall; wrote {out}/metrics.json",
        file=stream,
        flush=True,
    )
    if not summary["completed"]:
        raise SequenceError(
            f"full-sequence stopped at {summary['failed_stage']}: {summary['error']} (outputs in {out})", summary
        )
    return summary
