"""The MIMO tool-manipulation system of Figs. 2.5-2.6 / 6.3 as one Drake diagram.

camera robot: q_ref = q-bar_V (held)
tool robot:   q_ref = q_T0 + T_forward(s)[q_ff - q_T0] + q_feedback          (section 6.1.2, Fig. 6.4)
              q_ff  = IK(target)                                          (eq. 6.21)
              q_feedback = AdaptiveYoulaController(p_fed_back, p_desired)  (section 6.1.1, Fig. 6.3)
              p_fed_back = BumplessSwitch(measured H(q), estimated H(q_encoder + d_q), view margin)  (eq. 6.24)
              p_desired = H(q_T_target) through the model camera (eq. 6.21), or tied to the observed
                          R1..R3 (ReferenceTiedTarget: rendered features or a camera-mount error)
both robots:  the inner loops of build_inner_loop (MultibodyPlant + feedback linearisation + Youla),
              with the joint disturbance d_q on the tool robot.

Features: ``"model"`` uses the analytic map H (CameraAndToolMap). ``"rendered"`` puts the
ZED 2 stereo rig (two VTK RgbdSensors, default 1920 x 1080 at 30 fps, pixel-area integrated marker windows) on the inner loop's SceneGraph and
feeds FeaturesFromImages into the switch's ``measured_features``, rescaled to the model camera's
pixels; the windows and identities follow the last detection (TrackedPrediction; the eq. 6.24
estimate for a marker not yet detected). The images are rendered only when the features are
evaluated: at the camera's frames (the frame holds).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from vsdrake.camera.stereo import StereoCamera
from vsdrake.config import ConfigError
from vsdrake.control.adaptive import DEFAULT_DELTA, DEFAULT_LAMBDA_MAX, DEFAULT_SIGMA_TH
from vsdrake.diagrams.rendered_features import (
    RENDERED_DEFAULT_FPS,
    MimoSystem,
    add_frame_prediction,
    add_frame_sampling,
    add_joint_reference,
    add_plant_loops,
    add_rendered_features,
    add_tracked_prediction,
    check_feature_options,
    controller_options,
    initialize_frame_holds,
    mount_error_lens_poses,
    rendered_detector_kwargs,
    resolve_supersample,
    rig_camera_for,
    run_handles,
    validate_run_options,
)
from vsdrake.diagrams.simulation import DEFAULT_LOG_PERIOD, Integration, resolve_integration, simulate_logged
from vsdrake.errors import InvalidArgumentError, VsdrakeError
from vsdrake.kinematics import IRB4600, UnreachablePoseError, inverse_kinematics
from vsdrake.maps.mimo import ToolModel, VisualModel, h_map, psi, tool_points_in_camera
from vsdrake.maps.references import mount_error_transform, target_markers_in_base
from vsdrake.models.limits import LimitsSpec, resolve_limits
from vsdrake.models.scene import TOOL_LAYOUTS, Scene, load_scene
from vsdrake.systems.adaptive import AdaptiveYoulaController
from vsdrake.systems.maps import CameraAndToolMap, CameraOnRobotMap, ReferenceTiedTarget
from vsdrake.systems.switch import MEASURED, BumplessSwitch
from vsdrake.systems.vision import FeaturesFromImages

__all__ = [
    "ToolSystem",
    "ToolScenario",
    "TargetError",
    "build_tool_system",
    "true_tool_model",
    "set_initial_conditions",
    "simulate_tool",
    "TOOL_LOGGED_OUTPUTS",
    "tool_logged_outputs",
]


class TargetError(VsdrakeError, ValueError):
    """The tool target cannot be reached or observed."""


@dataclass
class ToolScenario:
    """Parameters of a tool-manipulation run (Table 7.1, section 7.1.1).

    ``X_TTe_target`` is the tool-robot ee target in its base frame T-bar (default:
    the reference scene's target, tool vertical on the bolt).
    """

    q_start_deg: list[float]
    X_TTe_target: np.ndarray | None = None
    d_q_deg: list[float] = field(default_factory=lambda: [0.1, 0.5, 0.2, 0.3, -0.1, 0.3])
    zeta: float = 1.5
    omega_n: float = 10.0
    tau_in: float = 0.01
    tau_forward: float | None = None  # eq. (6.23): 0.1 tau_in
    controller_period: float = 0.002
    switch_time_constant: float = 0.05
    #: "sampled": the bumpless switch checks visibility at the controller's samples (its only reader);
    #: "continuous": a witness function locates the crossing (needs witness isolation, ~3x slower).
    switch: str = "sampled"
    #: Camera frame rate (fps): the switch and controller read the latest frame. None: a new measurement
    #: at every controller update with model features, RENDERED_DEFAULT_FPS (30, ZED 2 HD1080) rendered.
    camera_fps: float | None = None
    #: Flag the run (metrics ``markers_lost_timeout_exceeded``) if the fed-back features stay invalid longer (s).
    lost_timeout: float = 0.5
    #: Eq. (6.34)'s damping, on the normalised singular values sigma_i / sigma_1 (errata X4): lambda_max, the
    #: transition margin delta (both 0.01, eq. 6.35) and sigma_th (1e-3, not given in the dissertation).
    #: dls_lambda_max = 0 turns the damping off (the plain pseudo-inverse of eq. 6.31). dls_measure: the sigma_min
    #: lambda follows, "kinematic" (the arm's singularity measure, section 6.3) or "features" (J's own).
    dls_measure: str = "kinematic"
    dls_lambda_max: float = DEFAULT_LAMBDA_MAX
    dls_delta: float = DEFAULT_DELTA
    dls_sigma_th: float = DEFAULT_SIGMA_TH
    #: Robustness: the *true* plant's link masses and rotor inertias (J_a + J_g) relative to Tables A.1 / A.4;
    #: the inner loop's controller model stays nominal.
    plant_mass_scale: float = 1.0
    plant_rotor_inertia_scale: float = 1.0
    #: Camera robot joints (deg) held during the run (default q-bar_V), e.g. where stage 2 left it.
    q_V_deg: list[float] | None = None
    estimate: str = "features"
    #: Actuator limits (docs/limits.md): "ideal" (the dissertation's: none; the default) or "irb4600" (the
    #: labelled IRB 4600 estimates), or a mapping {preset, speed_deg_s, torque_nm, current_a, voltage_v,
    #: acceleration_deg_s2}. With limits the feedforward is a planned move, the feedback ramps between its
    #: updates, and the controllers are conditioned against windup.
    limits: str | LimitsSpec = "ideal"
    #: With limits: the feedforward's planner, "ruckig" (jerk-limited) or "toppra" (torque-limited; Drake).
    feedforward_planner: str = "ruckig"
    #: With limits: condition the controller on the inner loops' saturation (false: for comparison, it winds up).
    anti_windup: bool = True
    duration: float = 2.0
    scene: Scene | None = None
    #: Robustness (section 7.1.2): the *true* tool robot's D-H lengths relative to nominal, e.g.
    #: {"L2": 0.9}. The plant and the measured features use them; the controller, IK,
    #: feature estimator and hbar keep the nominal model.
    plant_tool_robot_scale: dict | None = None
    #: Tool marker layout (a key of vsdrake.models.scene.TOOL_LAYOUTS, e.g. "dissertation" for section
    #: 6.1's two on-axis markers, rank 5); None keeps the scene's (the reference scene: "constellation").
    tool_layout: str | None = None
    #: Carry each camera frame's features forward to the controller's updates by the encoders
    #: (FramePrediction); None: on with rendered features, off with model features.
    frame_prediction: bool | None = None
    #: Test of the camera path: cut the camera feed at this time (s); the holds keep the last frame.
    camera_cut_s: float | None = None
    #: Robustness: the *true* camera's mount error [dx, dy, dz (mm), rx, ry, rz (deg)] in the camera frame C
    #: (X_EC,true = X_EC E, vsdrake.maps.references.mount_error_transform); the model keeps the nominal X_EC.
    camera_mount_error: list[float] | None = None
    #: Where the desired tool features come from: "references" = the target tied to the observed reference
    #: markers R1..R3 (ReferenceTiedTarget: the camera pose relative to the workpiece from their features),
    #: "model" = H(q_T_target) through the model camera (eq. 6.21, the dissertation's). None: "references"
    #: whenever the true camera can differ from the model (rendered features or a camera-mount error), else
    #: "model" (with model features and no mount error the two are the same target).
    tool_target: str | None = None
    #: Frames of R1..R3 averaged by the reference-tied target (the camera is still during the run).
    reference_frames: int = 15
    #: Approach (m): the feedforward (IK of the model, section 6.1.2) aims this far back along the tool axis
    #: from the target, above the bolt, and the visual feedback closes the rest. 0: the dissertation's
    #: feedforward to the target itself (with a long true link the tool then ends below the workpiece surface).
    approach_m: float = 0.0
    #: Rendered only: render just the regions the tracking detectors read (WindowedStereoRender; the full frame
    #: when a marker is lost), the same features as the full frames at a fraction of the render time (the speed
    #: issue, benchmarks/bench_mimo.py). Not with average_frames > 1.
    render_windows: bool = False
    #: How the run is integrated (docs/performance.md): "continuous" (the continuous plant and inner loops,
    #: error-controlled RK3), "reference" (RK5, accuracy 1e-9), "discrete" (the plant stepped by SAP at
    #: 1 ms, the inner Youla controllers discretised at 1 ms), or an Integration mapping {integrator, accuracy,
    #: max_step, error_control, plant_time_step, contact_approximation, youla_period}.
    integration: str | Integration = "continuous"

    @property
    def plant_tool_params(self):
        return IRB4600.scaled(**(self.plant_tool_robot_scale or {}))

    def __post_init__(self):
        q = np.asarray(self.q_start_deg, float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise InvalidArgumentError(f"q_start_deg must be 6 finite angles; got {self.q_start_deg!r}")
        d = np.asarray(self.d_q_deg, float)
        if d.shape != (6,) or not np.all(np.isfinite(d)):
            raise InvalidArgumentError(f"d_q_deg must be 6 finite angles; got {self.d_q_deg!r}")
        validate_run_options(self)
        setting = resolve_integration(self.integration)  # ConfigError names what is wrong
        if setting.youla_period is not None and resolve_limits(self.limits) is not None:
            raise InvalidArgumentError(
                "integration.youla_period (discrete inner controllers) needs limits: ideal (the conditioned "
                "controllers are continuous)"
            )
        if self.q_V_deg is not None and (
            np.asarray(self.q_V_deg, float).shape != (6,) or not np.all(np.isfinite(self.q_V_deg))
        ):
            raise InvalidArgumentError(f"q_V_deg must be None or 6 finite angles; got {self.q_V_deg!r}")
        if self.switch not in ("sampled", "continuous"):
            raise InvalidArgumentError(f"switch must be 'sampled' or 'continuous'; got {self.switch!r}")
        if not (
            isinstance(self.approach_m, (int, float)) and np.isfinite(self.approach_m) and 0 <= self.approach_m <= 0.5
        ):
            raise ConfigError(
                f"approach_m must be a distance in [0, 0.5] m along the tool axis; got {self.approach_m!r}"
            )
        if self.camera_cut_s is not None and not (np.isfinite(self.camera_cut_s) and self.camera_cut_s >= 0):
            raise InvalidArgumentError(f"camera_cut_s must be None or a time >= 0 s; got {self.camera_cut_s!r}")
        if self.camera_mount_error is not None:
            mount_error_transform(self.camera_mount_error)  # MountErrorError names what is wrong
        if self.tool_target not in (None, "references", "model"):
            raise InvalidArgumentError(f"tool_target must be None, 'references' or 'model'; got {self.tool_target!r}")
        if (
            isinstance(self.reference_frames, bool)
            or int(self.reference_frames) != self.reference_frames
            or self.reference_frames < 1
        ):
            raise InvalidArgumentError(f"reference_frames must be an integer >= 1; got {self.reference_frames!r}")
        if self.tool_layout is not None and self.tool_layout not in TOOL_LAYOUTS:
            raise InvalidArgumentError(
                f"tool_layout must be None or one of {sorted(TOOL_LAYOUTS)}; got {self.tool_layout!r}"
            )

    def resolved_tool_target(self, features: str) -> str:
        """``tool_target`` with None resolved for ``features`` (see the field)."""
        if self.tool_target is not None:
            return self.tool_target
        mount = self.camera_mount_error is not None and np.any(np.asarray(self.camera_mount_error, float) != 0)
        return "references" if (features == "rendered" or mount) else "model"

    def resolved_scene(self) -> Scene:
        """The scenario's scene (default: the reference scene) with ``tool_layout`` applied."""
        scene = self.scene or load_scene()
        if self.tool_layout is not None:
            scene = replace(scene, tool=scene.tool.with_layout(self.tool_layout))
        return scene


class _FedBackValid(LeafSystem):
    """features_valid of the fed-back features: the detector's while measuring, all ones while estimating.

    The detector's input is evaluated only while ``active_source`` is ``MEASURED`` (no render
    for nothing while the switch feeds the estimate back).
    """

    def __init__(self, n_points: int):
        super().__init__()
        self._n = int(n_points)
        self._active = self.DeclareVectorInputPort(name="active_source", size=1)
        self._detected = self.DeclareVectorInputPort(name="detected_valid", size=self._n)
        self.DeclareVectorOutputPort("features_valid", BasicVector(self._n), self._calc)

    def _calc(self, context, output):
        if self._active.Eval(context)[0] == MEASURED:
            output.SetFromVector(self._detected.Eval(context))
        else:
            output.SetFromVector(np.ones(self._n))


def _along_tool(d: float) -> np.ndarray:
    """A translation by ``d`` m along the ee z axis (the tool axis, toward the tip)."""
    T = np.eye(4)
    T[2, 3] = d
    return T


def _target_joints(X_TTe, q_start, params):
    try:
        return inverse_kinematics(X_TTe, q_prev=q_start, params=params)
    except UnreachablePoseError as exc:
        p = np.asarray(X_TTe)[:3, 3]
        raise TargetError(
            f"tool target at {np.round(p, 4).tolist()} m (tool-robot base frame) is outside the "
            f"tool robot's workspace: {exc}"
        ) from exc


def true_tool_model(scenario: ToolScenario, scene: Scene, q_V) -> ToolModel:
    """The true tool robot's map H: the plant's D-H lengths (``plant_tool_robot_scale``) seen by the true camera
    (``camera_mount_error``); what the measured features and the view margin use."""
    true_model = ToolModel.from_scene(scene, q_V=q_V, params=scenario.plant_tool_params)
    return replace(true_model, X_VC=true_model.X_VC @ mount_error_transform(scenario.camera_mount_error))


def build_tool_system(
    scenario: ToolScenario,
    meshcat=None,
    *,
    features: str = "model",
    camera: StereoCamera | None = None,
    detector_options: dict | None = None,
    supersample: int | None = None,
):
    """Build the closed tool-manipulation system.

    .. pydrake_system::

        name: tool_system
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - tool_robot.q_ref
        - q_feedback
        - q_estimate
        - image_features
        - measured_features
        - desired_features
        - reference_frames
        - reference_rms_px
        - active_source
        - view_margin
        - sigma_min
        - damping
        - features_lost

    Parameters
    ----------
    scenario : ToolScenario
    meshcat : Meshcat, optional
    features : {"model", "rendered"}
        ``"rendered"``: the stereo rig renders the inner loop's SceneGraph and
        FeaturesFromImages measures the features (subsystems ``camera_left``,
        ``camera_right``, ``tool_feature_detector``); the cell and inner loops are then
        in the tool system's own builder (no nested ``inner_loop`` diagram).
    camera : StereoCamera, optional
        ``"rendered"`` only: the rig's intrinsics, the model camera at another resolution
        (default ``ZED2``, 1920 x 1080). Detected features are rescaled to the model
        camera's pixels, so every port has the same units as with ``"model"``.
    supersample : int, optional
        Rendered features only: k >= 2 integrates each pixel of the windows around the
        predicted markers over k x k rays and detects with ``refine="sphere"``; 1 = the
        point-sampled frames and the circle fit; default ``RENDERED_DEFAULT_SUPERSAMPLE``
        (docs/errata.md V11).
    detector_options : dict, optional
        ``"rendered"`` only: keyword arguments of ``FeaturesFromImages.for_tool`` (default ``roi=True``: tracking windows).

    Returns
    -------
    Diagram named ``tool_system``, with attributes ``q_T_start``, ``q_T_target``,
    ``q_V``, ``tool_model``, ``controller`` and ``unobservable_joints`` (``[5]``: joint 6,
    driven by feedforward only when the tool markers are on its axis). Call
    :func:`set_initial_conditions` on a new context.

    Raises
    ------
    TargetError
        The target is outside the workspace, or no target marker is in view.
    """
    check_feature_options(features, camera, detector_options, supersample, scenario.render_windows)
    supersample = resolve_supersample(features, supersample)
    scene = scenario.resolved_scene()
    q_V = scene.q_V_nominal() if scenario.q_V_deg is None else np.deg2rad(np.asarray(scenario.q_V_deg, float))
    model = ToolModel.from_scene(scene, q_V=q_V)
    q0 = np.deg2rad(np.asarray(scenario.q_start_deg, float))
    X_target = scene.X_TTe_target if scenario.X_TTe_target is None else np.asarray(scenario.X_TTe_target, float)
    q_target = _target_joints(X_target, q0, IRB4600)
    p_target = tool_points_in_camera(q_target, model)
    if not np.all(model.camera.visible(p_target)):
        raise TargetError(
            "the camera cannot see the tool markers at the target pose "
            f"(visible: {model.camera.visible(p_target).tolist()}); no feature target is defined"
        )
    p_desired = h_map(q_target, model)
    d_q = np.deg2rad(np.asarray(scenario.d_q_deg, float))

    true_params = scenario.plant_tool_params
    E_mount = mount_error_transform(scenario.camera_mount_error)
    true_model = true_tool_model(scenario, scene, q_V)
    tool_target = scenario.resolved_tool_target(features)

    if features == "rendered":
        rig_camera = rig_camera_for(camera, model)

    builder = DiagramBuilder()
    inner_in, inner_out, loop, inner = add_plant_loops(
        builder,
        scene,
        meshcat,
        scenario,
        features,
        plant_tool_robot_params=true_params,
        **resolve_integration(scenario.integration).plant_options(),
    )
    src = lambda name, v: builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(v, float)))  # noqa: E731
    builder.Connect(src("camera_q_ref", q_V).get_output_port(), inner_in("camera_robot.q_ref"))
    builder.Connect(src("camera_d_q", np.zeros(6)).get_output_port(), inner_in("camera_robot.d_q"))
    builder.Connect(src("tool_d_q", d_q).get_output_port(), inner_in("tool_robot.d_q"))

    select_q = np.hstack([np.eye(6), np.zeros((6, 6))])
    q_true = builder.AddNamedSystem("tool_q", MatrixGain(select_q))
    builder.Connect(inner_out("tool_robot.state"), q_true.get_input_port())
    q_enc = builder.AddNamedSystem("tool_q_encoder", MatrixGain(np.hstack([np.zeros((6, 6)), np.eye(6)])))
    builder.Connect(inner_out("q_measured"), q_enc.get_input_port())

    estimated = builder.AddNamedSystem("feature_estimator", CameraAndToolMap(model))  # eq. (6.24)
    builder.Connect(q_enc.get_output_port(), estimated.GetInputPort("q"))
    tracked = None
    if features == "model":
        measured = builder.AddNamedSystem("camera_and_tool_map", CameraAndToolMap(true_model))
        builder.Connect(q_true.get_output_port(), measured.GetInputPort("q"))
        measured_port, measured_valid = (
            measured.GetOutputPort("image_features"),
            measured.GetOutputPort("features_valid"),
        )
    else:
        detector = FeaturesFromImages.for_tool(
            scene,
            camera=rig_camera,
            q_V=q_V,
            q_T=q_target,
            **rendered_detector_kwargs(scene, supersample, detector_options),
        )
        detector.set_name("tool_feature_detector")
        # the windows follow the last detection (the estimate only for a marker not yet detected)
        tracked = add_tracked_prediction(builder, estimated.GetOutputPort("image_features"), model.n_points)
        rendered = add_rendered_features(
            builder,
            loop,
            detector,
            rig_camera,
            model.camera,
            tracked.GetOutputPort("predicted_features"),
            supersample=supersample,
            lens_poses=mount_error_lens_poses(rig_camera, scenario.camera_mount_error),
            render_windows=scenario.render_windows,
        )
        detector, measured_port, measured_valid = rendered.detector, rendered.image_features, rendered.features_valid
    # -- the reference markers R1..R3 (the reference-tied target) --
    visual_model = VisualModel.from_scene(scene)
    reference_port = reference_valid = None
    if tool_target == "references":
        if features == "model":
            q_V_true = builder.AddNamedSystem("camera_q", MatrixGain(select_q))
            builder.Connect(inner_out("camera_robot.state"), q_V_true.get_input_port())
            ref_map = builder.AddNamedSystem(
                "reference_map", CameraOnRobotMap(replace(visual_model, X_EC=visual_model.X_EC @ E_mount))
            )
            builder.Connect(q_V_true.get_output_port(), ref_map.GetInputPort("q"))
            reference_port, reference_valid = (
                ref_map.GetOutputPort("image_features"),
                ref_map.GetOutputPort("features_valid"),
            )
        else:
            ref_detector = FeaturesFromImages.for_reference(
                scene, camera=rig_camera, q_V=q_V, **rendered_detector_kwargs(scene, supersample, detector_options)
            )
            ref_detector.set_name("reference_feature_detector")
            ref_tracked = add_tracked_prediction(
                builder,
                src("reference_prediction", psi(q_V, visual_model)).get_output_port(),
                visual_model.n_points,
                prefix="reference_",
            )
            ref = add_rendered_features(
                builder,
                loop,
                ref_detector,
                rig_camera,
                model.camera,
                ref_tracked.GetOutputPort("predicted_features"),
                prefix="reference_",
                supersample=supersample,
                rig=rendered.rig,
                render_windows=scenario.render_windows,
            )
            reference_port, reference_valid = ref.image_features, ref.features_valid
    holds = []
    held_valid = None
    fps = scenario.camera_fps if (scenario.camera_fps is not None or features == "model") else RENDERED_DEFAULT_FPS
    if fps is None and scenario.camera_cut_s is not None:
        raise InvalidArgumentError(
            "camera_cut_s needs camera frames: set camera_fps (model features measure continuously)"
        )
    if fps is not None:  # the latest camera frame
        measured_port, measured_valid, holds = add_frame_sampling(
            builder, measured_port, measured_valid, model.n_points, 1.0 / fps, cut_time=scenario.camera_cut_s
        )
        held_valid = measured_valid
        if scenario.frame_prediction if scenario.frame_prediction is not None else features == "rendered":
            measured_port, q_holds = add_frame_prediction(
                builder,
                measured_port,
                q_enc.get_output_port(),
                lambda q: h_map(q, model, allow_behind=True),
                model.n_points,
                1.0 / fps,
                cut_time=scenario.camera_cut_s,
            )
            holds = holds + q_holds
    if tracked is not None:  # the held (and encoder-carried) detection centres the next frame's windows
        if held_valid is None:
            raise InvalidArgumentError("rendered features need camera frames (camera_fps)")
        builder.Connect(measured_port, tracked.GetInputPort("tracked_features"))
        builder.Connect(held_valid, tracked.GetInputPort("tracked_valid"))
    if features == "model":
        margin = measured
    else:  # visibility of the true markers, from the (true) analytic map
        margin = builder.AddNamedSystem("view_margin", CameraAndToolMap(true_model))
        builder.Connect(q_true.get_output_port(), margin.GetInputPort("q"))
    switch = builder.AddNamedSystem(
        "bumpless_switch",
        BumplessSwitch(
            3 * model.n_points,
            scenario.switch_time_constant,
            scenario.controller_period if scenario.switch == "sampled" else None,
        ),
    )
    builder.Connect(measured_port, switch.GetInputPort("measured_features"))
    builder.Connect(estimated.GetOutputPort("image_features"), switch.GetInputPort("estimated_features"))
    builder.Connect(margin.GetOutputPort("view_margin"), switch.GetInputPort("view_margin"))

    controller = builder.AddNamedSystem(
        "adaptive_youla_controller",
        AdaptiveYoulaController(model, q0, **controller_options(scenario)),
    )
    if tool_target == "references":
        desired = builder.AddNamedSystem(
            "reference_tied_target",
            ReferenceTiedTarget(
                visual_model.p_VR,
                target_markers_in_base(scene.X_VT @ X_target, model.markers),
                model.camera,
                p_desired,
                1.0 / (fps or RENDERED_DEFAULT_FPS),
                num_frames=scenario.reference_frames,
                cut_time=scenario.camera_cut_s,
            ),
        )
        builder.Connect(reference_port, desired.GetInputPort("reference_features"))
        builder.Connect(reference_valid, desired.GetInputPort("reference_valid"))
        if features == "rendered":  # the reference windows follow the seeded / averaged detections
            builder.Connect(desired.GetOutputPort("tracked_references"), ref_tracked.GetInputPort("tracked_features"))
            builder.Connect(desired.GetOutputPort("tracked_valid"), ref_tracked.GetInputPort("tracked_valid"))
    else:
        desired = src("desired_features", p_desired)
    builder.Connect(switch.GetOutputPort("image_features"), controller.GetInputPort("image_features"))
    desired_port = (
        desired.GetOutputPort("desired_features") if tool_target == "references" else desired.get_output_port()
    )
    if features == "model":
        # The switch always delivers a measurement or an estimate, so every fed-back feature is valid.
        builder.Connect(
            src("features_valid", np.ones(model.n_points)).get_output_port(), controller.GetInputPort("features_valid")
        )
    else:  # a marker the detector misses while measuring is invalid (the controller then holds)
        valid = builder.AddNamedSystem("features_valid", _FedBackValid(model.n_points))
        builder.Connect(switch.GetOutputPort("active_source"), valid.GetInputPort("active_source"))
        builder.Connect(measured_valid, valid.GetInputPort("detected_valid"))
        builder.Connect(valid.get_output_port(), controller.GetInputPort("features_valid"))
    builder.Connect(q_enc.get_output_port(), controller.GetInputPort("q"))

    q_ff = (
        q_target
        if scenario.approach_m == 0
        else _target_joints(X_target @ _along_tool(-scenario.approach_m), q0, IRB4600)
    )
    # section 6.1.2's q_T0 + T_forward(s)[q_ff - q_T0] + q_feedback, or with limits a planned move (docs/limits.md)
    reference = add_joint_reference(
        builder,
        scenario,
        scene,
        robot="tool_robot",
        q_start=q0,
        q_ff=q_ff,
        controller=controller,
        inner_out=inner_out,
        desired_port=desired_port,
        feature_map=lambda: CameraAndToolMap(model),
        end_features=h_map(q_ff, model, allow_behind=True),
    )
    q_ref_port, desired_port, move = reference.q_ref, reference.desired, reference.move
    builder.Connect(desired_port, controller.GetInputPort("desired_features"))
    builder.Connect(q_ref_port, inner_in("tool_robot.q_ref"))

    for name in ("camera_robot.state", "tool_robot.state", "actuation", "electrical_power"):
        builder.ExportOutput(inner_out(name), name)
    if resolve_limits(scenario.limits) is not None:  # the drives' peak |V|, L di/dt included (docs/limits.md)
        builder.ExportOutput(inner_out("peak_voltage"), "peak_voltage")
    builder.ExportOutput(q_ref_port, "tool_robot.q_ref")
    for name in ("q_feedback", "q_estimate", "sigma_min", "damping", "features_lost", "singularity_measure"):
        builder.ExportOutput(controller.GetOutputPort(name), name)
    builder.ExportOutput(switch.GetOutputPort("image_features"), "image_features")
    builder.ExportOutput(switch.GetOutputPort("active_source"), "active_source")
    builder.ExportOutput(measured_port, "measured_features")
    builder.ExportOutput(desired_port, "desired_features")
    for name, value in (("reference_frames", 0.0), ("reference_rms_px", np.nan)):  # the reference-tied target's
        builder.ExportOutput(
            desired.GetOutputPort(name) if tool_target == "references" else src(name, [value]).get_output_port(), name
        )
    builder.ExportOutput(margin.GetOutputPort("view_margin"), "view_margin")
    diagram = builder.Build()
    diagram.set_name("tool_system")
    return ToolSystem(
        diagram=diagram,
        controller=controller,
        supersample=supersample,
        q_T_start=q0,
        q_T_target=q_target,
        q_V=q_V,
        X_TTe_target=X_target,
        tool_model=model,
        true_tool_model=true_model,
        scene=scene,
        plant_tool_params=true_params,
        switch=switch,
        tool_target=tool_target,
        camera_mount_error=E_mount,
        unobservable_joints=[5] if model.observable_rank == 5 else [],
        feedforward_move=move,
        **run_handles(
            features=features,
            fps=fps,
            holds=holds,
            loop=loop,
            inner=inner,
            rig_camera=rig_camera if loop else None,
            detector=detector if loop else None,
        ),
    )


@dataclass(kw_only=True)
class ToolSystem(MimoSystem):
    """A built tool system (:func:`build_tool_system`): its ``diagram`` and what a run reads.

    ``q_T_start``, ``q_T_target``, ``q_V`` (rad): the tool robot's start and target joints, the camera robot's
    held joints; ``X_TTe_target``: the target ee pose in T-bar; ``tool_model`` / ``true_tool_model``: the
    controller's maps and the true ones (link lengths, camera mount); ``plant_tool_params``: the true robot's
    D-H lengths; ``unobservable_joints``: joints only the feedforward drives (rank-5 layouts).
    """

    q_T_start: np.ndarray
    q_T_target: np.ndarray
    q_V: np.ndarray
    X_TTe_target: np.ndarray
    tool_model: object
    true_tool_model: object
    scene: Scene
    plant_tool_params: object
    switch: object
    tool_target: str
    camera_mount_error: object
    unobservable_joints: list
    feedforward_move: object = None


def set_initial_conditions(system: ToolSystem, context) -> None:
    """Both robots at rest: camera robot at q-bar_V, tool robot at the scenario's start."""
    plant = system.plant
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(pc, np.r_[system.q_V, system.q_T_start])
    plant.SetVelocities(pc, np.zeros(12))
    initialize_frame_holds(system.frame_holds, context)


#: The tool loop's logged outputs (simulate_tool's series).
TOOL_LOGGED_OUTPUTS = (
    "tool_robot.state",
    "tool_robot.q_ref",
    "q_feedback",
    "q_estimate",
    "image_features",
    "desired_features",
    "sigma_min",
    "damping",
    "singularity_measure",
    "active_source",
    "view_margin",
    "features_lost",
    "reference_frames",
    "reference_rms_px",
    "actuation",
    "electrical_power",
)


def tool_logged_outputs(dut) -> tuple[str, ...]:
    """The outputs a run of the built :class:`ToolSystem` ``dut`` logs: :data:`TOOL_LOGGED_OUTPUTS`, and the drives'
    running peak voltage when it has actuator limits."""
    return TOOL_LOGGED_OUTPUTS + (("peak_voltage",) if dut.diagram.HasOutputPort("peak_voltage") else ())


def simulate_tool(
    scenario: ToolScenario,
    *,
    meshcat=None,
    features: str = "model",
    log_period: float = DEFAULT_LOG_PERIOD,
    accuracy: float | None = None,
    system: ToolSystem | None = None,
    root=None,
    prepare=None,
):
    """Simulate; return (the built :class:`ToolSystem`, series dict of arrays with key 't', wall time s).

    The integrator is ``scenario.integration``'s (docs/performance.md). ``accuracy`` overrides its accuracy;
    where neither gives one: 1e-3 with the sampled switch (trajectories within 1e-4 deg of a 1e-7 reference;
    tests/diagrams/test_tool_system.py), 1e-4 with the continuous switch (its witness isolation needs it).

    ``system``, ``root``, ``prepare``: run a system built before (:class:`vsdrake.diagrams.reuse.BuiltSystems`)
    instead of building one: its :func:`~vsdrake.diagrams.simulation.logged_root`, and ``prepare(root_context)``
    called before the initial conditions (the true plant's parameters).
    """
    setting = resolve_integration(scenario.integration)
    if accuracy is None:
        accuracy = setting.accuracy
    if accuracy is None:
        accuracy = 1e-4 if scenario.switch == "continuous" else 1e-3
    dut = build_tool_system(scenario, meshcat, features=features) if system is None else system

    def initialize(_diagram, context):
        if prepare is not None:
            prepare(context)
        set_initial_conditions(dut, context)

    series, wall = simulate_logged(
        dut.diagram,
        "tool_system",
        tool_logged_outputs(dut),
        scenario.duration,
        setting.simulator_config(accuracy),
        meshcat=meshcat,
        log_period=log_period,
        initialize=initialize,
        root=root,
    )
    return dut, series, wall
