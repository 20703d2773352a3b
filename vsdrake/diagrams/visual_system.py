"""The MIMO visual (camera-adjustment) system of Figs. 2.4 / 6.7 as one Drake diagram.

camera robot: q_ref = q_V0 + [T_forward(s)(q-bar_V - q_V0)] + q_feedback    (section 6.2.3; feedforward optional)
              q_feedback = AdaptiveYoulaController(Psi(q_V), Psi(q-bar_V))  (9x6, sections 6.2.1-6.2.2)
tool robot:   held at its start pose.
both robots:  the inner loops of build_inner_loop, with the joint disturbance d_q on the camera robot.

Features: ``"model"`` uses the analytic map Psi (CameraOnRobotMap) of the *true*
camera robot. ``"rendered"`` renders R1..R3 with the ZED 2 rig on the camera robot
(two VTK RgbdSensors, default 1920 x 1080 at 30 fps, pixel-area integrated marker windows) and detects them (FeaturesFromImages; the
identities are predicted by Psi at the encoder angles), rescaled to the model
camera's pixels. A marker the detector misses is invalid: the controller then holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from vsdrake.camera.stereo import StereoCamera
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
from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import IRB4600
from vsdrake.maps.mimo import VisualModel, points_in_camera_visual, psi
from vsdrake.maps.references import mount_error_transform
from vsdrake.models.limits import LimitsSpec, resolve_limits
from vsdrake.models.scene import Scene, load_scene
from vsdrake.systems.adaptive import AdaptiveYoulaController
from vsdrake.systems.maps import CameraOnRobotMap
from vsdrake.systems.vision import FeaturesFromImages

__all__ = [
    "VisualSystem",
    "VisualScenario",
    "build_visual_system",
    "true_visual_model",
    "set_initial_conditions",
    "simulate_visual",
    "VISUAL_LOGGED_OUTPUTS",
    "visual_logged_outputs",
]


@dataclass
class VisualScenario:
    """Start offset of the camera robot from q-bar_V (deg), disturbance, design (section 7.2)."""

    q_start_offset_deg: list[float] = field(default_factory=lambda: [0.0] * 6)
    d_q_deg: list[float] = field(default_factory=lambda: [0.0] * 6)
    feedforward: bool = True
    zeta: float = 1.5
    omega_n: float = 10.0
    tau_in: float = 0.01
    tau_forward: float | None = None
    controller_period: float = 0.002
    q_T_deg: list[float] | None = None  # tool robot pose (default: the scene's tool target)
    #: Actuator limits (docs/limits.md): "ideal" (the dissertation's: none; the default) or "irb4600" (the
    #: labelled IRB 4600 estimates), or a mapping {preset, speed_deg_s, torque_nm, current_a, voltage_v,
    #: acceleration_deg_s2}. With limits the feedforward is a planned move, the feedback ramps between its
    #: updates, and the controllers are conditioned against windup.
    limits: str | LimitsSpec = "ideal"
    #: With limits: the feedforward's planner, "ruckig" (jerk-limited) or "toppra" (torque-limited; Drake).
    feedforward_planner: str = "ruckig"
    #: With limits: condition the controller on the inner loops' saturation (false: for comparison, it winds up).
    anti_windup: bool = True
    duration: float = 3.0
    scene: Scene | None = None
    #: Robustness (section 7.2.2): the *true* camera robot's D-H lengths relative to nominal, e.g.
    #: {"L4": 0.6}. The plant and the measured features use them; the controller, phi and the
    #: feedforward IK keep the nominal model.
    plant_camera_robot_scale: dict | None = None
    #: Robustness: the *true* plant's link masses and rotor inertias (J_a + J_g) relative to Tables A.1 / A.4;
    #: the inner loop's controller model stays nominal.
    plant_mass_scale: float = 1.0
    plant_rotor_inertia_scale: float = 1.0
    #: Flag the run (metrics ``markers_lost_timeout_exceeded``) if the features stay invalid longer (s).
    lost_timeout: float = 0.5
    #: Eq. (6.34)'s damping, on the normalised singular values sigma_i / sigma_1 (errata X4): lambda_max, the
    #: transition margin delta (both 0.01, eq. 6.35) and sigma_th (1e-3, not given in the dissertation).
    #: dls_lambda_max = 0 turns the damping off (the plain pseudo-inverse of eq. 6.31). dls_measure: the sigma_min
    #: lambda follows, "kinematic" (the arm's singularity measure, section 6.3) or "features" (J's own).
    dls_measure: str = "kinematic"
    dls_lambda_max: float = DEFAULT_LAMBDA_MAX
    dls_delta: float = DEFAULT_DELTA
    dls_sigma_th: float = DEFAULT_SIGMA_TH
    #: Camera frame rate (fps): the controller reads the latest frame. None: a new measurement at every
    #: controller update with model features, RENDERED_DEFAULT_FPS (30, the ZED 2 at HD1080) rendered.
    camera_fps: float | None = None
    #: Absolute start / target joints (deg); default q-bar_V + q_start_offset_deg / q-bar_V.
    q_start_deg: list[float] | None = None
    q_target_deg: list[float] | None = None
    #: False: the markers may be out of view at the start (the controller holds until they are
    #: seen, the feedforward moves the camera); the target must show them.
    require_start_in_view: bool = True
    #: Rendered only: image noise sigma (grey levels) on each frame, and N-frame averaging (eqs. 1.4-1.5):
    #: the camera delivers one averaged image per N frames.
    image_noise_sigma: float | None = None
    average_frames: int = 1
    #: "running": a recursive mean of up to average_frames frames, updated every frame and restarted when the
    #: camera moves (the measurement rate stays the camera's); "block": eq. (1.5)'s one image per N frames.
    average_mode: str = "running"
    #: Rendered only: render just the regions the tracking detectors read (WindowedStereoRender; the full frame
    #: when a marker is lost), the same features as the full frames at a fraction of the render time (the speed
    #: issue, benchmarks/bench_mimo.py). Not with average_frames > 1.
    render_windows: bool = False
    #: Carry each camera frame's features forward to the controller's updates by the encoders
    #: (FramePrediction); None: on with rendered features, off with model features.
    frame_prediction: bool | None = None
    #: Markers whose errors are fed back (0 = R1): default all three; [0, 1] is the R1/R2-only reading of
    #: eq. (6.33) that reproduces section 7.2.1's feedback-only result (docs/errata.md X12).
    feedback_points: list[int] | None = None
    #: Robustness: the *true* camera's mount error [dx, dy, dz (mm), rx, ry, rz (deg)] in the camera frame C
    #: (vsdrake.maps.references.mount_error_transform); the controller's model keeps the nominal X_EC.
    camera_mount_error: list[float] | None = None
    #: "features": phi of the measured features (eq. 6.28); "encoders": the encoder angles.
    estimate: str = "features"
    #: The printed chapter-7 scenarios only (docs/errata.md X17): pinhole formulas through Z < 0, every
    #: point "seen"; needs features="model" and estimate="encoders" (phi cannot triangulate such points).
    literal_projection: bool = False
    #: How the run is integrated (docs/performance.md): "continuous" (the continuous plant and inner loops,
    #: error-controlled RK3), "reference" (RK5, accuracy 1e-9), "discrete" (the plant stepped by SAP at
    #: 1 ms, the inner Youla controllers discretised at 1 ms), or an Integration mapping {integrator, accuracy,
    #: max_step, error_control, plant_time_step, contact_approximation, youla_period}.
    integration: str | Integration = "continuous"

    @property
    def plant_camera_params(self):
        return IRB4600.scaled(**(self.plant_camera_robot_scale or {}))

    def __post_init__(self):
        for name in ("q_start_offset_deg", "d_q_deg"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (6,) or not np.all(np.isfinite(v)):
                raise InvalidArgumentError(f"{name} must be 6 finite angles; got {getattr(self, name)!r}")
        validate_run_options(self)
        setting = resolve_integration(self.integration)  # ConfigError names what is wrong
        if setting.youla_period is not None and resolve_limits(self.limits) is not None:
            raise InvalidArgumentError(
                "integration.youla_period (discrete inner controllers) needs limits: ideal (the conditioned "
                "controllers are continuous)"
            )
        if self.camera_mount_error is not None:
            mount_error_transform(self.camera_mount_error)  # MountErrorError names what is wrong
        for name in ("q_start_deg", "q_target_deg"):
            v = getattr(self, name)
            if v is not None and (np.asarray(v, float).shape != (6,) or not np.all(np.isfinite(v))):
                raise InvalidArgumentError(f"{name} must be None or 6 finite angles; got {v!r}")
        if self.q_start_deg is not None and np.any(np.asarray(self.q_start_offset_deg, float) != 0):
            raise InvalidArgumentError("conflicting options: q_start_deg and a non-zero q_start_offset_deg; give one")
        if self.average_mode not in ("running", "block"):
            raise InvalidArgumentError(f"average_mode must be 'running' or 'block'; got {self.average_mode!r}")
        if int(self.average_frames) != self.average_frames or self.average_frames < 1:
            raise InvalidArgumentError(f"average_frames must be an integer >= 1; got {self.average_frames!r}")
        if self.image_noise_sigma is not None and not (
            np.isfinite(self.image_noise_sigma) and self.image_noise_sigma >= 0
        ):
            raise InvalidArgumentError(
                f"image_noise_sigma must be None or >= 0 grey levels; got {self.image_noise_sigma!r}"
            )
        if self.estimate not in ("features", "encoders"):
            raise InvalidArgumentError(f"estimate must be 'features' or 'encoders'; got {self.estimate!r}")
        if self.literal_projection and self.estimate != "encoders":
            raise InvalidArgumentError(
                "conflicting options: literal_projection needs estimate='encoders' (phi cannot "
                "triangulate points behind the camera)"
            )
        if not isinstance(self.feedforward, bool):
            raise InvalidArgumentError(f"feedforward must be true or false; got {self.feedforward!r}")


def true_visual_model(scenario: VisualScenario, scene: Scene, q_start, q_target) -> VisualModel:
    """The true camera robot's map Psi: the plant's D-H lengths (``plant_camera_robot_scale``) and the true
    camera (``camera_mount_error``); raises InvalidArgumentError unless R1..R3 are all in its view at the target
    pose (and at ``q_start`` with ``require_start_in_view``)."""
    true_model = VisualModel.from_scene(
        scene, params=scenario.plant_camera_params, literal_projection=scenario.literal_projection
    )
    true_model = replace(true_model, X_EC=true_model.X_EC @ mount_error_transform(scenario.camera_mount_error))
    checks = (("start", q_start), ("target", q_target)) if scenario.require_start_in_view else (("target", q_target),)
    for label, q in checks if not scenario.literal_projection else ():
        vis = true_model.camera.visible(points_in_camera_visual(q, true_model))
        if not np.all(vis):
            raise InvalidArgumentError(
                f"reference markers R1..R3 not all in view at the {label} pose (visible: {vis.tolist()})"
                "; phi cannot estimate the camera pose"
            )
    return true_model


def build_visual_system(
    scenario: VisualScenario,
    meshcat=None,
    *,
    features: str = "model",
    camera: StereoCamera | None = None,
    detector_options: dict | None = None,
    supersample: int | None = None,
):
    """Build the closed visual system.

    .. pydrake_system::

        name: visual_system
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - camera_robot.q_ref
        - q_feedback
        - q_estimate
        - image_features
        - desired_features
        - features_valid
        - features_lost
        - sigma_min
        - damping

    Parameters
    ----------
    scenario : VisualScenario
    meshcat : Meshcat, optional
    features : {"model", "rendered"}
        ``"rendered"``: subsystems ``camera_left``, ``camera_right`` (RgbdSensors on the
        camera robot's lenses) and ``reference_feature_detector``.
    camera : StereoCamera, optional
        ``"rendered"`` only: the rig's intrinsics (default ``ZED2``, 1920 x 1080).
    supersample : int, optional
        Rendered features only: k >= 2 integrates each pixel of the windows around the
        predicted markers over k x k rays and detects with ``refine="sphere"``; 1 = the
        point-sampled frames and the circle fit; default ``RENDERED_DEFAULT_SUPERSAMPLE``
        (docs/errata.md V11).
    detector_options : dict, optional
        ``"rendered"`` only: keyword arguments of ``FeaturesFromImages.for_reference`` (default ``roi=True``).

    Raises
    ------
    ValueError
        A reference marker is not in view at the start or at q-bar_V (no estimate possible),
        or an option is invalid.
    """
    check_feature_options(features, camera, detector_options, supersample, scenario.render_windows)
    supersample = resolve_supersample(features, supersample)
    if scenario.literal_projection and features != "model":
        raise InvalidArgumentError(
            "conflicting options: literal_projection (points behind the camera) cannot be rendered; "
            "use features='model'"
        )
    scene = scenario.scene or load_scene()
    model = VisualModel.from_scene(scene, literal_projection=scenario.literal_projection)
    true_params = scenario.plant_camera_params
    if features == "model" and (scenario.image_noise_sigma is not None or scenario.average_frames != 1):
        raise InvalidArgumentError("image_noise_sigma and average_frames apply to features='rendered' only")
    q_bar = scene.q_V_nominal() if scenario.q_target_deg is None else np.deg2rad(np.asarray(scenario.q_target_deg))
    q0 = (
        q_bar + np.deg2rad(np.asarray(scenario.q_start_offset_deg, float))
        if scenario.q_start_deg is None
        else np.deg2rad(np.asarray(scenario.q_start_deg, float))
    )
    true_model = true_visual_model(scenario, scene, q0, q_bar)
    q_T = scene.q_T_target() if scenario.q_T_deg is None else np.deg2rad(np.asarray(scenario.q_T_deg, float))
    if features == "rendered":
        rig_camera = rig_camera_for(camera, model)

    builder = DiagramBuilder()
    inner_in, inner_out, loop, inner = add_plant_loops(
        builder,
        scene,
        meshcat,
        scenario,
        features,
        plant_camera_robot_params=true_params,
        **resolve_integration(scenario.integration).plant_options(),
    )
    src = lambda name, v: builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(v, float)))  # noqa: E731
    builder.Connect(src("tool_q_ref", q_T).get_output_port(), inner_in("tool_robot.q_ref"))
    builder.Connect(src("tool_d_q", np.zeros(6)).get_output_port(), inner_in("tool_robot.d_q"))
    builder.Connect(src("camera_d_q", np.deg2rad(scenario.d_q_deg)).get_output_port(), inner_in("camera_robot.d_q"))
    q_sel = builder.AddNamedSystem("camera_q", MatrixGain(np.hstack([np.eye(6), np.zeros((6, 6))])))
    builder.Connect(inner_out("camera_robot.state"), q_sel.get_input_port())
    if features == "model":
        fmap = builder.AddNamedSystem("camera_on_robot_map", CameraOnRobotMap(true_model))
        builder.Connect(q_sel.get_output_port(), fmap.GetInputPort("q"))
        features_port, valid_port = fmap.GetOutputPort("image_features"), fmap.GetOutputPort("features_valid")
    else:
        # identity prediction: Psi (nominal model) at the encoder angles
        q_enc = builder.AddNamedSystem("camera_q_encoder", MatrixGain(np.hstack([np.eye(6), np.zeros((6, 6))])))
        builder.Connect(inner_out("q_measured"), q_enc.get_input_port())
        predicted = builder.AddNamedSystem("predicted_features", CameraOnRobotMap(model))
        builder.Connect(q_enc.get_output_port(), predicted.GetInputPort("q"))
        detector = FeaturesFromImages.for_reference(
            scene, camera=rig_camera, q_V=q0, **rendered_detector_kwargs(scene, supersample, detector_options)
        )
        detector.set_name("reference_feature_detector")
    fps = scenario.camera_fps if (scenario.camera_fps is not None or features == "model") else RENDERED_DEFAULT_FPS
    tracked = None
    if features == "rendered":
        # the windows follow the last detection; the running average restarts when the encoders move
        tracked = add_tracked_prediction(builder, predicted.GetOutputPort("image_features"), model.n_points)
        rendered = add_rendered_features(
            builder,
            loop,
            detector,
            rig_camera,
            model.camera,
            tracked.GetOutputPort("predicted_features"),
            motion_features=predicted.GetOutputPort("image_features"),
            lens_poses=mount_error_lens_poses(rig_camera, scenario.camera_mount_error),
            image_noise=scenario.image_noise_sigma,
            average_frames=scenario.average_frames,
            frame_period=1.0 / fps,
            supersample=supersample,
            average_mode=scenario.average_mode,
            render_windows=scenario.render_windows,
        )
        features_port, valid_port = rendered.image_features, rendered.features_valid
    # the controller's encoders: q + d_q, like the tool system's (never the true joints)
    q_encoders = builder.AddNamedSystem("camera_q_encoders", MatrixGain(np.hstack([np.eye(6), np.zeros((6, 6))])))
    builder.Connect(inner_out("q_measured"), q_encoders.get_input_port())
    holds = []
    # one measurement per (averaged) camera image: every frame, or every N frames for block averaging
    frame_period = (scenario.average_frames if scenario.average_mode == "block" else 1) / fps if fps else None
    if fps is not None:
        features_port, valid_port, holds = add_frame_sampling(
            builder, features_port, valid_port, model.n_points, frame_period
        )
        held_valid = valid_port
        if scenario.frame_prediction if scenario.frame_prediction is not None else features == "rendered":
            features_port, q_holds = add_frame_prediction(
                builder,
                features_port,
                q_encoders.get_output_port(),
                lambda q: psi(q, model, allow_behind=True),
                model.n_points,
                frame_period,
            )
            holds = holds + q_holds
    if tracked is not None:  # the held (and encoder-carried) detection centres the next frame's windows
        builder.Connect(features_port, tracked.GetInputPort("tracked_features"))
        builder.Connect(held_valid, tracked.GetInputPort("tracked_valid"))
    controller = builder.AddNamedSystem(
        "adaptive_youla_controller",
        AdaptiveYoulaController(
            model,
            q0,
            feedback_points=scenario.feedback_points,
            **controller_options(scenario),
        ),
    )
    desired = src("desired_features", psi(q_bar, model))
    desired_port = desired.get_output_port()
    builder.Connect(features_port, controller.GetInputPort("image_features"))
    builder.Connect(valid_port, controller.GetInputPort("features_valid"))
    builder.Connect(q_encoders.get_output_port(), controller.GetInputPort("q"))
    # section 6.2.3's q_V0 + T_forward(s)[q-bar_V - q_V0] + q_feedback, or with limits a planned move
    reference = add_joint_reference(
        builder,
        scenario,
        scene,
        robot="camera_robot",
        q_start=q0,
        q_ff=q_bar if scenario.feedforward else q0,
        controller=controller,
        inner_out=inner_out,
        desired_port=desired_port,
        feature_map=lambda: CameraOnRobotMap(model),
        end_features=psi(q_bar, model, allow_behind=True),
    )
    q_ref_port, desired_port, move = reference.q_ref, reference.desired, reference.move
    builder.Connect(desired_port, controller.GetInputPort("desired_features"))
    builder.Connect(q_ref_port, inner_in("camera_robot.q_ref"))
    for name in ("camera_robot.state", "tool_robot.state", "actuation", "electrical_power"):
        builder.ExportOutput(inner_out(name), name)
    if resolve_limits(scenario.limits) is not None:  # the drives' peak |V|, L di/dt included (docs/limits.md)
        builder.ExportOutput(inner_out("peak_voltage"), "peak_voltage")
    builder.ExportOutput(q_ref_port, "camera_robot.q_ref")
    for name in ("q_feedback", "q_estimate", "sigma_min", "damping", "features_lost", "singularity_measure"):
        builder.ExportOutput(controller.GetOutputPort(name), name)
    builder.ExportOutput(features_port, "image_features")
    builder.ExportOutput(valid_port, "features_valid")
    builder.ExportOutput(desired_port, "desired_features")
    diagram = builder.Build()
    diagram.set_name("visual_system")
    return VisualSystem(
        diagram=diagram,
        controller=controller,
        supersample=supersample,
        q_V_start=q0,
        q_V_target=q_bar,
        q_T=q_T,
        visual_model=model,
        true_visual_model=true_model,
        plant_camera_params=true_params,
        average_mode=scenario.average_mode,
        feedforward_move=move,
        **run_handles(
            features=features,
            fps=fps,
            holds=holds,
            loop=loop,
            inner=inner,
            rig_camera=rig_camera if loop else None,
            detector=rendered.detector if loop else None,
        ),
    )


@dataclass(kw_only=True)
class VisualSystem(MimoSystem):
    """A built camera-adjustment system (:func:`build_visual_system`): its ``diagram`` and what a run reads.

    ``q_V_start``, ``q_V_target``, ``q_T`` (rad): the camera robot's start and target, the tool robot's held
    joints; ``visual_model`` / ``true_visual_model``: the controller's maps and the true robot and camera
    (mount error: what the metrics judge); ``plant_camera_params``: the true robot's D-H lengths.
    """

    q_V_start: np.ndarray
    q_V_target: np.ndarray
    q_T: np.ndarray
    visual_model: object
    true_visual_model: object
    plant_camera_params: object
    average_mode: str
    feedforward_move: object = None


def set_initial_conditions(system: VisualSystem, context) -> None:
    pc = system.plant.GetMyMutableContextFromRoot(context)
    system.plant.SetPositions(pc, np.r_[system.q_V_start, system.q_T])
    system.plant.SetVelocities(pc, np.zeros(12))
    initialize_frame_holds(system.frame_holds, context)


#: The visual loop's logged outputs (simulate_visual's series).
VISUAL_LOGGED_OUTPUTS = (
    "camera_robot.state",
    "q_feedback",
    "image_features",
    "desired_features",
    "features_valid",
    "features_lost",
    "sigma_min",
    "damping",
    "singularity_measure",
    "actuation",
    "electrical_power",
)


def visual_logged_outputs(dut) -> tuple[str, ...]:
    """The outputs a run of the built :class:`VisualSystem` ``dut`` logs: :data:`VISUAL_LOGGED_OUTPUTS`, and the
    drives' running peak voltage when it has actuator limits."""
    return VISUAL_LOGGED_OUTPUTS + (("peak_voltage",) if dut.diagram.HasOutputPort("peak_voltage") else ())


def simulate_visual(
    scenario: VisualScenario,
    *,
    meshcat=None,
    features: str = "model",
    log_period: float = DEFAULT_LOG_PERIOD,
    accuracy: float | None = None,
    system: VisualSystem | None = None,
    root=None,
    prepare=None,
    **build_options,
):
    """Simulate; return (the built :class:`VisualSystem`, series dict of arrays with key 't', wall time s).

    The integrator is ``scenario.integration``'s (docs/performance.md); ``accuracy`` overrides its accuracy
    (where neither gives one: 1e-3). ``system``, ``root``, ``prepare``: run a system built before, as
    :func:`~vsdrake.diagrams.tool_system.simulate_tool`.
    """
    setting = resolve_integration(scenario.integration)
    if accuracy is None:
        accuracy = 1e-3 if setting.accuracy is None else setting.accuracy
    dut = build_visual_system(scenario, meshcat, features=features, **build_options) if system is None else system

    def initialize(_diagram, context):
        if prepare is not None:
            prepare(context)
        set_initial_conditions(dut, context)

    series, wall = simulate_logged(
        dut.diagram,
        "visual_system",
        visual_logged_outputs(dut),
        scenario.duration,
        setting.simulator_config(accuracy),
        meshcat=meshcat,
        log_period=log_period,
        initialize=initialize,
        root=root,
    )
    return dut, series, wall
