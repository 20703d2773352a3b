"""Rendered-image features for the MIMO diagrams: the "HIL" blocks of Figs. 2.4-2.8.

:func:`add_rendered_features` puts the ZED 2 stereo rig (two VTK ``RgbdSensor``s on
the lens frames of the camera robot) on an inner loop's SceneGraph and a
:class:`~vsdrake.systems.vision.FeaturesFromImages` detector behind it. The
detector's identities are predicted by an analytic map (in model-camera pixels);
its features are rescaled back to the model camera's pixels, so every port has the
same units as the analytic map it replaces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain, MatrixGain, ZeroOrderHold

from vsdrake.camera.stereo import ZED2, StereoCamera
from vsdrake.config import check_choice
from vsdrake.control.adaptive import check_dls_measure
from vsdrake.control.youla import feedforward_filter
from vsdrake.diagrams.inner_loop import add_inner_loop, build_inner_loop, controller_model
from vsdrake.diagrams.scene import CAMERA_ROBOT, TOOL_ROBOT
from vsdrake.diagrams.stereo_rig import add_stereo_rig, add_supersampled_windows, add_windowed_render
from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.maps.references import mount_error_transform
from vsdrake.models.limits import resolve_limits
from vsdrake.systems.feedforward import FEEDFORWARD_PLANNERS, PlannedFeedforward, plan_feedforward
from vsdrake.systems.linear import to_linear_system
from vsdrake.systems.maps import FramePrediction
from vsdrake.systems.vision import CameraFeedCut, ImageAverager, ImageNoise, TrackedPrediction
from vsdrake.vision.detection import DetectorParams

__all__ = [
    "RenderedFeatures",
    "default_rig_camera",
    "pixel_rescale",
    "add_rendered_features",
    "add_frame_sampling",
    "initialize_frame_holds",
    "RENDERED_DEFAULT_FPS",
    "RENDERED_DEFAULT_SUPERSAMPLE",
    "resolve_supersample",
    "add_frame_prediction",
    "rendered_detector_kwargs",
    "sphere_detector_params",
    "validate_run_options",
    "add_plant_loops",
    "MimoSystem",
    "run_handles",
    "check_feature_options",
    "rig_camera_for",
    "add_tracked_prediction",
    "mount_error_lens_poses",
    "JointReference",
    "add_joint_reference",
    "add_path_target",
]

#: Frame rate of the rendered camera when a scenario does not set one: the ZED 2's rate in its
#: HD1080 mode (30 fps), the rig's default resolution.
RENDERED_DEFAULT_FPS = 30.0

#: Rays per pixel side of the pixel-area integrated marker windows when a rendered run does not set
#: one (docs/errata.md V11: the point-sampled frame cannot locate a 5-7 px marker better than ~0.08 px).
RENDERED_DEFAULT_SUPERSAMPLE = 5


def default_rig_camera() -> StereoCamera:
    """The rig's default intrinsics: the ZED 2 in its HD1080 mode, 1920 x 1080 at 30 fps.

    Measured (docs/errata.md V11): HD720 at 60 fps images the 12 mm markers at ~4.4 px, below eq.
    4.60's 5 px, and leaves the rendered tool-scenario-2 at 0.94 mm (1080p: 0.11 mm); the
    encoder-based FramePrediction makes up for 1080p's lower frame rate.
    """
    return ZED2


def resolve_supersample(features: str, supersample: int | None) -> int:
    """The windows' k: ``supersample``, or :data:`RENDERED_DEFAULT_SUPERSAMPLE` (rendered) / 1 (model) for None."""
    if supersample is None:
        return RENDERED_DEFAULT_SUPERSAMPLE if features == "rendered" else 1
    if isinstance(supersample, bool) or int(supersample) != supersample or supersample < 1:
        raise InvalidArgumentError(
            f"supersample must be None or an integer >= 1 (rays per pixel side); got {supersample!r}"
        )
    return int(supersample)


def rendered_detector_kwargs(scene, supersample: int, detector_options: dict | None) -> dict:
    """Keyword arguments of the rendered loop's FeaturesFromImages: ROI tracking, and the sphere fit on
    integrated windows (``refine="sphere"``) or the circle fit on point-sampled frames; ``detector_options``
    override them."""
    if supersample > 1:
        params = sphere_detector_params(float(scene.marker_diameter))
    else:
        params = DetectorParams(marker_diameter=float(scene.marker_diameter), refine="circle")
    return {"roi": True, "params": params, **(detector_options or {})}


def sphere_detector_params(marker_diameter: float = 0.012):
    """DetectorParams of the integrated-window path: the sphere fit, and a 5 px epipolar gate.

    The candidates' silhouette centroids can be 2-4 px off where a mounting arm or the robot lies
    behind a marker (measured on the benchmark poses); the pair's sphere fit removes that, so the
    pairing must not reject the pair first. Identities still come from the prediction.
    """
    return DetectorParams(marker_diameter=marker_diameter, refine="sphere", epipolar_tolerance_px=5.0)


def pixel_rescale(rig_camera: StereoCamera, model_camera: StereoCamera, n_points: int):
    """(D, y0) with model pixels = D rig pixels + y0 ([u_l, u_r, v] per point; NaN stays NaN)."""
    if not isinstance(rig_camera, StereoCamera):
        raise InvalidTypeError(f"camera must be a vsdrake StereoCamera; got {type(rig_camera).__name__}")
    expected = model_camera.scaled(rig_camera.width, rig_camera.height)
    if not all(
        np.isclose(getattr(expected, f), getattr(rig_camera, f), rtol=1e-12, atol=1e-9)
        for f in expected.__dataclass_fields__
    ):
        raise InvalidArgumentError(
            f"camera must be the model camera at another resolution, e.g. ZED2.scaled(960, 540); got {rig_camera!r}"
        )
    su, sv = rig_camera.width / model_camera.width, rig_camera.height / model_camera.height
    # rig u' = (u + 1/2) s - 1/2  <=>  u = (u' + 1/2) / s - 1/2 (StereoCamera.scaled)
    scale = np.tile([1 / su, 1 / su, 1 / sv], n_points)
    offset = np.tile([0.5 / su - 0.5, 0.5 / su - 0.5, 0.5 / sv - 0.5], n_points)
    return np.diag(scale), offset


@dataclass
class RenderedFeatures:
    """Handles of :func:`add_rendered_features`: the rig, the detector and the output ports
    (``image_features`` in model-camera pixels, ``features_valid``)."""

    rig: object
    detector: object
    image_features: object
    features_valid: object


def add_rendered_features(
    builder,
    loop,
    detector,
    rig_camera: StereoCamera,
    model_camera: StereoCamera,
    predicted_features,
    *,
    prefix: str = "",
    image_noise=None,
    average_frames: int = 1,
    frame_period: float | None = None,
    seed: int = 0,
    supersample: int = 1,
    average_mode: str = "block",
    motion_features=None,
    rig=None,
    lens_poses=None,
    render_windows: bool = False,
) -> RenderedFeatures:
    """Wire rig -> [windows] -> [ImageNoise -> ImageAverager] -> detector -> model pixels into ``builder``.

    With ``supersample`` = k >= 2 the rig's frames pass through
    :class:`~vsdrake.systems.vision.SupersampledStereoWindows`: pixel-area integrated windows
    (k x k rays per pixel) around the predicted markers, before any noise (the sensor's
    pixels integrate, then its electronics add noise). Use it with
    ``DetectorParams(refine="sphere")`` (:func:`sphere_detector_params`, docs/errata.md V11).

    With ``image_noise`` (sigma in grey levels) each
    lens's frames get noise (eqs. 1.1-1.2; seeds ``seed`` and ``seed + 1``); with
    ``average_frames`` = N > 1 each lens's ImageAverager takes a frame every ``frame_period``
    s: ``average_mode="block"`` latches the mean of N (eqs. 1.4-1.5), so the detector sees one
    averaged image per N frames (hold the features at N * frame_period,
    :func:`add_frame_sampling`); ``"running"`` updates a recursive mean of up to N frames at
    every frame and restarts it when the predicted features move (hold at ``frame_period``).

    Parameters
    ----------
    loop : InnerLoop
        From :func:`vsdrake.diagrams.inner_loop.add_inner_loop` in the same builder.
    detector : FeaturesFromImages
        Built for ``rig_camera`` (not yet added).
    predicted_features : OutputPort
        Features in model-camera pixels that predict the markers' identities and centre the
        windows: the analytic estimate, or :func:`add_tracked_prediction`'s port.
    motion_features : OutputPort, optional
        What restarts a running average when it moves (model pixels; default
        ``predicted_features``): the encoders' estimate, not the noisy detections.
    rig : StereoRig, optional
        An existing rig in ``builder`` (e.g. another detector's): its sensors are shared.
    lens_poses : (RigidTransform, RigidTransform), optional
        New rig only: each sensor's pose in its lens frame (a camera-mount error,
        :func:`mount_error_lens_poses`); default identity.
    render_windows : bool
        Render only the regions the tracking detector reads
        (:class:`~vsdrake.systems.vision.WindowedStereoRender`, the speed issue): the chain
        windowed render -> [windows] -> [noise] -> detector, and beside it the same chain on the rig's
        full frames, which the detector evaluates (renders) only when a marker is lost in its window.
        The detector's result is the full-frame chain's (tests/diagrams/test_windowed_render.py). Not
        with ``average_frames`` > 1 (an average holds pixels of earlier frames' windows).
    """
    n = len(detector.markers)
    D, y0 = pixel_rescale(rig_camera, model_camera, n)
    # D is diagonal: elementwise gains, so a missing marker's NaN stays in its own three entries (a matrix
    # product would spread it to every marker: 0 x NaN = NaN)
    d = np.diag(D).copy()
    if int(supersample) != supersample or supersample < 1:
        raise InvalidArgumentError(f"supersample must be an integer >= 1 (rays per pixel side); got {supersample!r}")
    if rig is None:
        rig = add_stereo_rig(
            builder,
            loop.plant,
            loop.scene_graph,
            rig_camera,
            lens_frames=(loop.handles.camera_left, loop.handles.camera_right),
            export=False,
            lens_poses=lens_poses,
        )
    if not isinstance(render_windows, bool):
        raise InvalidTypeError(f"render_windows must be true or false; got {render_windows!r}")
    if render_windows and average_frames > 1:
        raise InvalidArgumentError(
            "render_windows cannot be used with average_frames > 1: an averaged image holds pixels of earlier "
            "frames, whose windows were elsewhere (use render_windows: false)"
        )
    lens_frames = (loop.handles.camera_left, loop.handles.camera_right)
    full = {"left": rig.left.color_image_output_port(), "right": rig.right.color_image_output_port()}
    windows = []  # the SupersampledStereoWindows (their predicted_features are connected below)

    def integrated(sources, chain_prefix):  # [pixel-area integrated windows]
        if supersample == 1:
            return sources
        ss = add_supersampled_windows(
            builder,
            loop.plant,
            loop.scene_graph,
            rig,
            n,
            samples_per_pixel=int(supersample),
            marker_diameter=detector.params.marker_diameter,
            lens_frames=lens_frames,
            lens_poses=rig.lens_poses,
            name=f"{chain_prefix}supersampled_windows",
            sources=sources,
        )
        windows.append(ss)
        return {side: ss.GetOutputPort(f"{side}_rgb_image") for side in sources}

    def noisy(sources, chain_prefix):  # [image noise], the same seeds in both chains
        if image_noise is None:
            return sources
        out = {}
        for k, lens in enumerate(("left", "right")):
            noise = builder.AddNamedSystem(
                f"{chain_prefix}{lens}_image_noise", ImageNoise(image_noise, rig_camera, seed=int(seed) + k)
            )
            builder.Connect(sources[lens], noise.GetInputPort("rgb_image"))
            out[lens] = noise.GetOutputPort("rgb_image")
        return out

    name = detector.get_name() or f"{prefix}feature_detector"
    if image_noise is not None and not isinstance(image_noise, (int, float)):
        raise InvalidTypeError(
            "image_noise must be a sigma in grey levels (a number): a NoiseField would need the camera "
            "position wired to ImageNoise's camera_position port (vsdrake.diagrams.search does that); "
            f"got {type(image_noise).__name__}"
        )
    if int(average_frames) != average_frames or average_frames < 1:
        raise InvalidArgumentError(f"average_frames must be an integer >= 1; got {average_frames!r}")
    if average_frames > 1 and frame_period is None:
        raise InvalidArgumentError("average_frames > 1 needs frame_period (s between the averaged frames)")
    windowed = None
    if render_windows:
        windowed = add_windowed_render(
            builder,
            loop.plant,
            loop.scene_graph,
            rig,
            detector,
            lens_frames=lens_frames,
            name=f"{prefix}windowed_render",
        )
        sources = integrated({side: windowed.GetOutputPort(f"{side}_rgb_image") for side in full}, prefix)
        full_sources = integrated(full, f"{prefix}full_frame_")
    else:
        sources = integrated(full, prefix)
    detector = builder.AddNamedSystem(name, detector)
    sources = noisy(sources, prefix)
    if windowed is not None:  # a marker lost in its window: the detector renders the full frames
        full_sources = noisy(full_sources, f"{prefix}full_frame_")
        for lens in ("left", "right"):
            builder.Connect(full_sources[lens], detector.GetInputPort(f"{lens}_full_rgb_image"))
    averagers = []
    for lens in ("left", "right"):
        image = sources[lens]
        if average_frames > 1:
            avg = builder.AddNamedSystem(
                f"{prefix}{lens}_image_averager",
                ImageAverager(int(average_frames), frame_period, rig_camera, mode=average_mode, motion_size=3 * n),
            )
            builder.Connect(image, avg.GetInputPort("rgb_image"))
            averagers.append(avg)
            image = avg.GetOutputPort("rgb_image")
        builder.Connect(image, detector.GetInputPort(f"{lens}_rgb_image"))
    # identity tracking: the prediction in rig pixels = D^-1 (model pixels - y0)
    to_rig = builder.AddNamedSystem(f"{prefix}predicted_features_in_rig_pixels", Gain(1.0 / d))
    rig_offset = builder.AddNamedSystem(f"{prefix}predicted_features_offset", Adder(2, 3 * n))
    builder.Connect(predicted_features, to_rig.get_input_port())
    builder.Connect(to_rig.get_output_port(), rig_offset.get_input_port(0))
    builder.Connect(
        builder.AddNamedSystem(f"{prefix}rig_pixel_offset", ConstantVectorSource(-y0 / d)).get_output_port(),
        rig_offset.get_input_port(1),
    )
    builder.Connect(rig_offset.get_output_port(), detector.GetInputPort("predicted_features"))
    motion = rig_offset.get_output_port()
    if motion_features is not None and average_mode == "running" and averagers:
        to_rig_m = builder.AddNamedSystem(f"{prefix}motion_features_in_rig_pixels", Gain(1.0 / d))
        builder.Connect(motion_features, to_rig_m.get_input_port())
        motion = to_rig_m.get_output_port()  # a constant offset does not matter to "has it moved"
    for avg in averagers:  # a running average restarts when the predicted markers move
        if average_mode == "running":
            builder.Connect(motion, avg.GetInputPort("motion"))
    for system in windows + ([windowed] if windowed is not None else []):
        builder.Connect(rig_offset.get_output_port(), system.GetInputPort("predicted_features"))
    to_model = builder.AddNamedSystem(f"{prefix}rendered_features_in_model_pixels", Gain(d))
    measured = builder.AddNamedSystem(f"{prefix}rendered_features", Adder(2, 3 * n))
    builder.Connect(detector.GetOutputPort("image_features"), to_model.get_input_port())
    builder.Connect(to_model.get_output_port(), measured.get_input_port(0))
    builder.Connect(
        builder.AddNamedSystem(f"{prefix}model_pixel_offset", ConstantVectorSource(y0)).get_output_port(),
        measured.get_input_port(1),
    )
    return RenderedFeatures(rig, detector, measured.get_output_port(), detector.GetOutputPort("features_valid"))


def add_tracked_prediction(builder, estimated_features, n_points: int, *, prefix: str = ""):
    """Add :class:`~vsdrake.systems.vision.TrackedPrediction` with ``estimated_features`` as the fallback.

    Returns the system; connect its ``tracked_features`` / ``tracked_valid`` inputs to the held
    (and encoder-carried) detections once they exist, and pass ``predicted_features`` to
    :func:`add_rendered_features`.
    """
    tracked = builder.AddNamedSystem(f"{prefix}tracked_prediction", TrackedPrediction(n_points))
    builder.Connect(estimated_features, tracked.GetInputPort("estimated_features"))
    return tracked


def mount_error_lens_poses(camera: StereoCamera, error):
    """Each lens sensor's pose in its lens frame for a camera-mount error E (mount_error_transform).

    The lenses sit at x = -+b/2 in the camera frame C with C's orientation, so the sensor of a lens
    at X_CL = T(x_L) is at X_L,sensor = X_LC E X_CL. None or zeros: identity poses.
    """
    E = mount_error_transform(error)
    poses = []
    for x in (-camera.baseline / 2, camera.baseline / 2):
        X_CL = np.eye(4)
        X_CL[0, 3] = x
        X_LC = np.eye(4)
        X_LC[0, 3] = -x
        poses.append(RigidTransform(X_LC @ E @ X_CL))
    return tuple(poses)


def _frame_hold(builder, name, period, size, cut_time):
    if cut_time is None:
        return builder.AddNamedSystem(name, ZeroOrderHold(period, size))
    return builder.AddNamedSystem(name, CameraFeedCut(period, size, cut_time))


def add_frame_sampling(
    builder,
    image_features,
    features_valid,
    n_points: int,
    period: float,
    *,
    prefix: str = "",
    cut_time: float | None = None,
):
    """Hold the features of the latest camera frame: one ``ZeroOrderHold`` each for features and validity.

    A camera delivers a frame every ``period`` s (1 / fps); the controller, which may run
    faster, reads the latest one. With rendered features the holds are also what makes the
    renderer run once per frame: nothing downstream evaluates the detector between frames.
    Returns (held image_features port, held features_valid port, [holds]); call
    :func:`initialize_frame_holds` on a new context so the first frame is the one at t = 0.
    ``cut_time``: the camera feed is cut there (the holds keep the last frame; a test of the loop).
    """
    if not (np.isfinite(period) and period > 0):
        raise InvalidArgumentError(f"frame period must be a finite number of seconds > 0; got {period!r}")
    hold_f = _frame_hold(builder, f"{prefix}frame_hold_features", period, 3 * n_points, cut_time)
    hold_v = _frame_hold(builder, f"{prefix}frame_hold_valid", period, n_points, cut_time)
    builder.Connect(image_features, hold_f.get_input_port())
    builder.Connect(features_valid, hold_v.get_input_port())
    return hold_f.get_output_port(), hold_v.get_output_port(), [hold_f, hold_v]


def add_frame_prediction(
    builder,
    held_features,
    q_port,
    feature_map,
    n_points: int,
    period: float,
    *,
    prefix: str = "",
    cut_time: float | None = None,
):
    """Carry the held frame's features forward by the encoders (:class:`~vsdrake.systems.maps.FramePrediction`).

    Holds ``q_port`` (the encoders) at the frame instants, beside the features' hold; returns
    (predicted image_features port, [the q hold]) (initialise it with the other holds).
    """
    hold_q = _frame_hold(builder, f"{prefix}frame_hold_q", period, 6, cut_time)
    builder.Connect(q_port, hold_q.get_input_port())
    prediction = builder.AddNamedSystem(f"{prefix}frame_prediction", FramePrediction(feature_map, n_points))
    builder.Connect(held_features, prediction.GetInputPort("frame_features"))
    builder.Connect(hold_q.get_output_port(), prediction.GetInputPort("frame_q"))
    builder.Connect(q_port, prediction.GetInputPort("q"))
    return prediction.GetOutputPort("image_features"), [hold_q]


def initialize_frame_holds(holds, root_context) -> None:
    """Load each hold with its input at the context's time (the frame at t = 0).

    Behind an ImageAverager that input is the averager's initial (black) image: the first
    averaged image exists only after N frames, and until then the features are missing.
    """
    for hold in holds:
        ctx = hold.GetMyMutableContextFromRoot(root_context)
        hold.SetVectorState(ctx, hold.get_input_port().Eval(ctx))


def check_feature_options(
    features: str, camera, detector_options, supersample: int | None = None, render_windows: bool = False
) -> None:
    """The ``features`` / ``camera`` / ``detector_options`` / ``supersample`` / ``render_windows`` arguments of the
    MIMO diagram builders."""
    if features not in ("model", "rendered"):
        raise InvalidArgumentError(f"features must be 'model' or 'rendered'; got {features!r}")
    if features == "model" and (camera is not None or detector_options is not None or supersample not in (None, 1)):
        raise InvalidArgumentError("camera, detector_options and supersample apply to features='rendered' only")
    if features == "model" and render_windows:
        raise InvalidArgumentError("render_windows applies to features='rendered' only")


def rig_camera_for(camera, model) -> StereoCamera:
    """The rig's intrinsics (default :func:`default_rig_camera`), checked against ``model``'s camera."""
    rig_camera = default_rig_camera() if camera is None else camera
    pixel_rescale(rig_camera, model.camera, model.n_points)  # validates the camera before building
    return rig_camera


def validate_run_options(scenario) -> None:
    """Checks shared by ToolScenario and VisualScenario (duration, plant errors, lost timeout, frame rate)."""
    if not (np.isfinite(scenario.duration) and scenario.duration > 0):
        raise InvalidArgumentError(f"duration must be > 0 s; got {scenario.duration!r}")
    for name in ("plant_mass_scale", "plant_rotor_inertia_scale"):
        v = getattr(scenario, name)
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise InvalidArgumentError(f"{name} must be a positive number (1 = nominal); got {v!r}")
    if not (np.isfinite(scenario.lost_timeout) and scenario.lost_timeout > 0):
        raise InvalidArgumentError(f"lost_timeout must be > 0 s; got {scenario.lost_timeout!r}")
    if scenario.camera_fps is not None and not (np.isfinite(scenario.camera_fps) and scenario.camera_fps > 0):
        raise InvalidArgumentError(f"camera_fps must be None or a frame rate > 0; got {scenario.camera_fps!r}")
    for name in ("dls_lambda_max", "dls_delta", "dls_sigma_th"):
        v = getattr(scenario, name)
        if not (
            isinstance(v, (int, float))
            and not isinstance(v, bool)
            and np.isfinite(v)
            and v >= 0
            and (v > 0 or name != "dls_delta")
        ):
            raise InvalidArgumentError(f"{name} must be a finite number >= 0 (dls_delta > 0; eq. 6.34); got {v!r}")
    check_dls_measure(scenario.dls_measure)
    if not isinstance(scenario.render_windows, bool):
        raise InvalidArgumentError(f"render_windows must be true or false; got {scenario.render_windows!r}")
    if scenario.render_windows and getattr(scenario, "average_frames", 1) > 1:
        raise InvalidArgumentError(
            "render_windows cannot be used with average_frames > 1 (an averaged image holds pixels of earlier "
            "frames, whose windows were elsewhere)"
        )
    resolve_limits(scenario.limits)  # LimitsError names what is wrong
    check_choice("feedforward_planner", scenario.feedforward_planner, FEEDFORWARD_PLANNERS)


def controller_options(scenario) -> dict:
    """The AdaptiveYoulaController's keywords from a ToolScenario / VisualScenario: its period, eq. (6.14)'s
    zeta and omega_n, tau_in, the estimate source and eq. (6.34)'s dls_* fields; with limits, ``limited``
    (a ramped output and the conditioning input)."""
    return dict(
        period=scenario.controller_period,
        zeta=scenario.zeta,
        omega_n=scenario.omega_n,
        tau_in=scenario.tau_in,
        estimate=scenario.estimate,
        lambda_max=scenario.dls_lambda_max,
        delta=scenario.dls_delta,
        sigma_th=scenario.dls_sigma_th,
        dls_measure=scenario.dls_measure,
        limited=resolve_limits(scenario.limits) is not None,
    )


def add_plant_loops(builder, scene, meshcat, scenario, features: str, **robot_params):
    """Both inner loops on the true plant: a nested ``inner_loop`` diagram (model features) or, for
    rendered features, the cell in ``builder`` itself so the RgbdSensors see its SceneGraph.

    ``robot_params``: ``plant_camera_robot_params`` / ``plant_tool_robot_params``. Returns
    (input port by name, output port by name, InnerLoop or None, nested diagram or None).
    """
    errors = dict(
        tau=scenario.tau_in,
        plant_mass_scale=scenario.plant_mass_scale,
        plant_rotor_inertia_scale=scenario.plant_rotor_inertia_scale,
        **robot_params,
    )
    if resolve_limits(scenario.limits) is not None:  # the MIMO systems plan their references themselves: no governor
        errors.update(limits=resolve_limits(scenario.limits), governed=())
    if features == "model":
        inner = builder.AddNamedSystem("inner_loop", build_inner_loop(scene, meshcat, **errors))
        return inner.GetInputPort, inner.GetOutputPort, None, inner
    loop = add_inner_loop(builder, scene, meshcat, **errors)
    return loop.inputs.__getitem__, loop.outputs.__getitem__, loop, None


@dataclass(kw_only=True)
class MimoSystem:
    """A built MIMO system (the handle style of manipulation's ``station.py``): its ``diagram`` and what a run
    and its metrics read. :class:`~vsdrake.diagrams.tool_system.ToolSystem` and
    :class:`~vsdrake.diagrams.visual_system.VisualSystem` add their own.

    ``plant``: the true cell's MultibodyPlant (inside ``diagram``); ``features``: "model" or "rendered";
    ``camera_fps``: the frame rate (None: a measurement at every controller update); ``frame_holds``: the
    camera frames' sample-and-holds; with rendered features ``rig_camera`` and ``detector``.
    """

    diagram: object
    plant: object
    features: str
    camera_fps: float | None
    frame_holds: list
    controller: object
    supersample: int | None
    rig_camera: object = None
    detector: object = None


def run_handles(*, features, fps, holds, loop, inner, rig_camera=None, detector=None) -> dict:
    """The :class:`MimoSystem` fields the feature source decides (``plant``: inside the nested inner loop, or the
    builder's own with rendered features; ``rig_camera`` and ``detector``: None with model features)."""
    return dict(
        features=features,
        camera_fps=fps,
        frame_holds=holds,
        plant=inner.GetSubsystemByName("plant") if loop is None else loop.plant,
        rig_camera=rig_camera,
        detector=detector,
    )


@dataclass
class JointReference:
    """What :func:`add_joint_reference` adds: the moving robot's ``q_ref`` port, the ``desired`` features port the
    controller is to read, and the planned :class:`~vsdrake.systems.feedforward.PlannedMove` (None without limits
    or without a move)."""

    q_ref: object
    desired: object
    move: object


#: The ideal reference's start-joint source, by moving robot.
_START_NAMES = {CAMERA_ROBOT: "q_V_start", TOOL_ROBOT: "q_T_start"}


def add_joint_reference(
    builder, scenario, scene, *, robot, q_start, q_ff, controller, inner_out, desired_port, feature_map, end_features
) -> JointReference:
    """The moving robot's joint reference, and the desired features the controller reads.

    ``limits: ideal`` (sections 6.1.2 / 6.2.3): q_ref = q_start + T_forward(s)[q_ff - q_start] + q_feedback, and
    ``desired_port`` as given. With limits (docs/limits.md):

        q_ref = PlannedFeedforward(q_start -> q_ff) + q_feedback

    The move is planned (``scenario.feedforward_planner``) within PLANNING_MARGIN of the speed and acceleration
    limits (the rest is the feedback's and the coupling's), and the desired features follow it
    (:func:`add_path_target` with ``feature_map()``, a map system of the controller's model, and
    ``end_features``, the map at q_ff). The controller (``limited``, see :func:`controller_options`) ramps its
    output over each period, and with ``scenario.anti_windup`` it is conditioned by the inner loop's saturation
    share for this robot: the realisable minus the commanded reference, (v_applied - v) / D_in.
    """
    limits = resolve_limits(scenario.limits)
    src = lambda name, v: builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(v, float)))  # noqa: E731
    k = (CAMERA_ROBOT, TOOL_ROBOT).index(robot)
    prefix = robot.split("_")[0]
    if limits is None:
        t_fwd = builder.AddNamedSystem(
            "t_forward", to_linear_system(feedforward_filter(scenario.tau_in, scenario.tau_forward), n_channels=6)
        )
        builder.Connect(src("q_ff_step", q_ff - q_start).get_output_port(), t_fwd.get_input_port())
        q_ref = builder.AddNamedSystem(f"{prefix}_q_ref", Adder(3, 6))
        builder.Connect(src(_START_NAMES[robot], q_start).get_output_port(), q_ref.get_input_port(0))
        builder.Connect(t_fwd.get_output_port(), q_ref.get_input_port(1))
        builder.Connect(controller.GetOutputPort("q_feedback"), q_ref.get_input_port(2))
        return JointReference(q_ref=q_ref.get_output_port(), desired=desired_port, move=None)
    move = None
    if not np.allclose(q_ff, q_start, atol=1e-12, rtol=0):
        move = plan_feedforward(
            q_start,
            q_ff,
            limits,
            planner=scenario.feedforward_planner,
            plant=controller_model(scene),
            rows=np.arange(6 * k, 6 * k + 6),
            q_other=np.zeros(12),  # the held robot's joints do not enter the moving one's dynamics
        )
        path = builder.AddNamedSystem("planned_feedforward", PlannedFeedforward(move)).GetOutputPort("q_ff")
        # the feedback corrects the move's model error, not the move
        desired_port = add_path_target(builder, desired_port, feature_map(), path, end_features)
    else:
        path = src("q_start", q_start).get_output_port()
    q_ref = builder.AddNamedSystem(f"{prefix}_q_ref", Adder(2, 6))
    builder.Connect(path, q_ref.get_input_port(0))
    builder.Connect(controller.GetOutputPort("q_feedback"), q_ref.get_input_port(1))
    if scenario.anti_windup:  # the inner loop's saturation share conditions the controller (docs/limits.md)
        rows = builder.AddNamedSystem("saturation_share", MatrixGain(np.eye(12)[6 * k : 6 * k + 6]))
        builder.Connect(inner_out("reference_correction"), rows.get_input_port())
        correction = rows.get_output_port()
    else:  # for comparison: the controller is not told (its filter winds up)
        correction = src("no_conditioning", np.zeros(6)).get_output_port()
    builder.Connect(correction, controller.GetInputPort("reference_correction"))
    return JointReference(q_ref=q_ref.get_output_port(), desired=desired_port, move=move)


def add_path_target(builder, desired_port, feature_map, q_path, end_features):
    """The desired features along the planned move: desired + map(q_path(t)) - map(q_ff).

    The feedback then corrects only what the feedforward misses (the model's error), not the move itself,
    which the drives cannot make at once. ``feature_map`` is a map system of the controller's model (not yet
    added); returns the new desired port.
    """
    fmap = builder.AddNamedSystem("path_features", feature_map)
    builder.Connect(q_path, fmap.GetInputPort("q"))
    total = builder.AddNamedSystem("path_desired_features", Adder(3, len(end_features)))
    builder.Connect(desired_port, total.get_input_port(0))
    builder.Connect(fmap.GetOutputPort("image_features"), total.get_input_port(1))
    end = builder.AddNamedSystem("path_end_features", ConstantVectorSource(-np.asarray(end_features, float)))
    builder.Connect(end.get_output_port(), total.get_input_port(2))
    return total.get_output_port()
