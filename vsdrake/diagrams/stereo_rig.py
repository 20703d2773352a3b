"""The ZED 2 stereo rig: two ``RgbdSensor``s rendering the cell with VTK (the HIL camera).

The dissertation's red "HIL" blocks (Figs. 2.4-2.8) replace the mathematical
camera model with real images. Here a pair of Drake ``RgbdSensor``s, one per
lens, renders the scene headless with ``MakeRenderEngineVtk``:

- the sensors are mounted with the identity pose on the ZED 2 model's lens
  frames ``camera_left`` and ``camera_right`` (at x = -b/2 and +b/2 in the
  camera frame C; Drake's sensor convention +x right, +y down, +z forward is
  the convention of :mod:`vsdrake.camera`);
- their ``CameraInfo`` is built from a :class:`~vsdrake.camera.StereoCamera`
  (``ZED2`` at 1920 x 1080, or ``ZED2.scaled(960, 540)``), principal point
  included, so a rendered marker centre lands on ``StereoCamera.project`` of
  the marker centre.

:func:`add_stereo_rig` adds the rig to the caller's ``DiagramBuilder`` (and by
default exports ``camera_left.rgb_image`` and ``camera_right.rgb_image``);
:func:`build_stereo_rig` is the stand-alone diagram (cell + rig) and
:func:`add_feature_source` switches a diagram between analytic
(``features="model"``) and rendered (``features="rendered"``) image features.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from vsdrake.camera.stereo import ZED2, StereoCamera
from vsdrake.diagrams.scene import CAMERA_ROBOT, TOOL_ROBOT, add_cell
from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.maps import ToolModel, VisualModel
from vsdrake.models.scene import Scene, load_scene
from vsdrake.systems.maps import CameraAndToolMap, CameraOnRobotMap
from vsdrake.systems.vision import FeaturesFromImages, SupersampledStereoWindows, WindowedStereoRender

__all__ = [
    "LENSES",
    "VTK_PRINCIPAL_POINT_SHIFT",
    "StereoRig",
    "camera_info",
    "add_stereo_rig",
    "build_stereo_rig",
    "add_feature_source",
    "add_supersampled_windows",
    "add_windowed_render",
    "lens_mounts",
    "stereo_images",
]

#: Lens frame names of the ZED 2 model, left first; also the exported port prefixes.
LENSES = ("camera_left", "camera_right")

#: Near/far clipping planes (m) of the colour camera; the markers are 0.5 ... 2.5 m away.
_CLIPPING = (0.05, 20.0)


@dataclass
class StereoRig:
    """Handles of a rig added by :func:`add_stereo_rig`.

    Attributes
    ----------
    left, right : RgbdSensor
        The sensors on ``camera_left`` and ``camera_right`` (named
        ``camera_left`` and ``camera_right`` in the diagram).
    camera : StereoCamera
        The intrinsics both sensors use.
    renderer_name : str
    exported : tuple of str
        Names of the exported output ports (empty if ``export=False``).
    """

    left: RgbdSensor
    right: RgbdSensor
    camera: StereoCamera
    renderer_name: str
    exported: tuple = ()
    #: Each sensor's pose in its lens frame (None: identity; a camera-mount error otherwise).
    lens_poses: tuple | None = None

    @property
    def sensors(self) -> dict:
        return {LENSES[0]: self.left, LENSES[1]: self.right}


#: Half-pixel shift between vsdrake's pixel convention and Drake's VTK renderer (docs/errata.md V1).
#: vsdrake (and OpenCV) put pixel centres at integer coordinates, so the image centre is
#: (W/2 - 1/2, H/2 - 1/2), the value Drake's own ``CameraInfo(width, height, fov_y)`` uses.
#: RenderEngineVtk, however, renders the principal point at (c_x - 1/2, c_y - 1/2) in that
#: convention (measured: a sphere on the optical axis lands 0.500 px up and left of (c_x, c_y)).
#: Passing c + 1/2 makes rendered images obey ``StereoCamera.project`` exactly.
VTK_PRINCIPAL_POINT_SHIFT = 0.5


def camera_info(camera: StereoCamera = ZED2) -> CameraInfo:
    """Drake ``CameraInfo`` for ``camera`` such that VTK renders obey ``camera.project``.

    The principal point is shifted by :data:`VTK_PRINCIPAL_POINT_SHIFT` (see there).
    """
    if not isinstance(camera, StereoCamera):
        raise InvalidTypeError(f"camera must be a vsdrake StereoCamera; got {type(camera).__name__}")
    shift = VTK_PRINCIPAL_POINT_SHIFT
    return CameraInfo(
        int(camera.width), int(camera.height), camera.f_u, camera.f_v, camera.c_u + shift, camera.c_v + shift
    )


def add_stereo_rig(
    builder,
    plant,
    scene_graph,
    camera: StereoCamera = ZED2,
    *,
    renderer_name: str = "vtk",
    lens_frames=None,
    export: bool = True,
    export_label_images: bool = False,
    lens_poses=None,
) -> StereoRig:
    """Add a VTK renderer (if missing) and one ``RgbdSensor`` per lens to ``builder``.

    Parameters
    ----------
    builder : DiagramBuilder
        The builder that holds ``plant`` and ``scene_graph`` (from
        :func:`vsdrake.diagrams.scene.add_cell`).
    plant : MultibodyPlant
    scene_graph : SceneGraph
    camera : StereoCamera
        Intrinsics and resolution (``ZED2`` = 1920 x 1080; ``ZED2.scaled(960, 540)``).
    renderer_name : str
        Name of the ``RenderEngineVtk`` in ``scene_graph``; added if it does not exist yet.
    lens_frames : (Frame, Frame), optional
        Left and right lens frames (default: the ZED 2's ``camera_left``, ``camera_right``).
    export : bool
        Export ``camera_left.rgb_image`` and ``camera_right.rgb_image`` (ImageRgba8U).
    export_label_images : bool
        Also export ``camera_left.label_image`` and ``camera_right.label_image``
        (ImageLabel16I; MultibodyPlant labels each geometry with its body index).
    lens_poses : (RigidTransform, RigidTransform), optional
        Each sensor's pose in its lens frame (default identity): a camera-mount error
        (:func:`vsdrake.diagrams.rendered_features.mount_error_lens_poses`).

    Returns
    -------
    StereoRig
    """
    info = camera_info(camera)
    if not scene_graph.HasRenderer(renderer_name):
        scene_graph.AddRenderer(renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams()))
    if lens_frames is None:
        lens_frames = tuple(plant.GetFrameByName(name) for name in LENSES)
    if len(lens_frames) != 2:
        raise InvalidArgumentError(f"lens_frames must be (left, right); got {len(lens_frames)} frames")
    core = RenderCameraCore(renderer_name, info, ClippingRange(*_CLIPPING), RigidTransform())
    color = ColorRenderCamera(core, False)
    depth = DepthRenderCamera(core, DepthRange(_CLIPPING[0] + 0.01, _CLIPPING[1] - 0.1))
    sensors = []
    exported = []
    offsets = lens_poses if lens_poses is not None else (RigidTransform(), RigidTransform())
    for name, frame, X_LS in zip(LENSES, lens_frames, offsets):
        body_id = plant.GetBodyFrameIdOrThrow(frame.body().index())
        X_BS = RigidTransform(frame.GetFixedPoseInBodyFrame()) @ X_LS  # sensor = lens frame (+ mount error)
        sensor = builder.AddSystem(RgbdSensor(body_id, X_BS, color, depth))
        sensor.set_name(name)
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        if export:
            builder.ExportOutput(sensor.color_image_output_port(), f"{name}.rgb_image")
            exported.append(f"{name}.rgb_image")
            if export_label_images:
                builder.ExportOutput(sensor.label_image_output_port(), f"{name}.label_image")
                exported.append(f"{name}.label_image")
        sensors.append(sensor)
    return StereoRig(sensors[0], sensors[1], camera, renderer_name, tuple(exported), lens_poses)


def add_supersampled_windows(
    builder,
    plant,
    scene_graph,
    rig: StereoRig,
    n_markers: int,
    *,
    samples_per_pixel: int = 3,
    marker_diameter: float = 0.012,
    lens_frames=None,
    lens_poses=None,
    name: str = "supersampled_windows",
    sources=None,
):
    """Add :class:`~vsdrake.systems.vision.SupersampledStereoWindows` behind ``rig``'s sensors.

    Its ``left_rgb_image`` / ``right_rgb_image`` outputs are the rig's frames with pixel-area
    integrated windows around ``predicted_features`` (connect that input; rig pixels).
    ``sources``: {"left": port, "right": port} frames to integrate into instead of the rig's sensors
    (e.g. a :func:`add_windowed_render`'s).
    """
    lenses = lens_mounts(plant, lens_frames, lens_poses)
    windows = builder.AddSystem(
        SupersampledStereoWindows(
            rig.camera,
            lenses,
            n_markers,
            samples_per_pixel=samples_per_pixel,
            marker_diameter=marker_diameter,
            renderer_name=rig.renderer_name,
        )
    )
    windows.set_name(name)
    builder.Connect(scene_graph.get_query_output_port(), windows.GetInputPort("geometry_query"))
    if sources is None:
        sources = {"left": rig.left.color_image_output_port(), "right": rig.right.color_image_output_port()}
    builder.Connect(sources["left"], windows.GetInputPort("left_rgb_image"))
    builder.Connect(sources["right"], windows.GetInputPort("right_rgb_image"))
    return windows


def lens_mounts(plant, lens_frames=None, lens_poses=None):
    """((FrameId, X_BS), (FrameId, X_BS)): each sensor's parent body frame and pose, as :func:`add_stereo_rig`
    mounts them (lens frame, then the optional camera-mount error ``lens_poses``)."""
    if lens_frames is None:
        lens_frames = tuple(plant.GetFrameByName(name) for name in LENSES)
    offsets = lens_poses if lens_poses is not None else (RigidTransform(), RigidTransform())
    return tuple(
        (plant.GetBodyFrameIdOrThrow(f.body().index()), RigidTransform(f.GetFixedPoseInBodyFrame()) @ X_LS)
        for f, X_LS in zip(lens_frames, offsets)
    )


def add_windowed_render(
    builder, plant, scene_graph, rig: StereoRig, detector, *, lens_frames=None, name: str = "windowed_render"
):
    """Add :class:`~vsdrake.systems.vision.WindowedStereoRender` for ``detector`` beside ``rig``'s sensors.

    Its ``left_rgb_image`` / ``right_rgb_image`` hold only the regions the tracking ``detector``
    (a :class:`~vsdrake.systems.vision.FeaturesFromImages` with ``roi=True``) reads around
    ``predicted_features`` (connect that input; rig pixels); the full frames it falls back on are the
    rig's sensors, connected here.
    """
    if not detector.roi:
        raise InvalidArgumentError("render_windows needs the tracking detector (FeaturesFromImages roi=True)")
    windowed = builder.AddSystem(
        WindowedStereoRender(
            rig.camera,
            camera_info(rig.camera),
            lens_mounts(plant, lens_frames, rig.lens_poses),
            [m.colour for m in detector.markers],
            detector.params,
            clipping=_CLIPPING,
            renderer_name=rig.renderer_name,
        )
    )
    windowed.set_name(name)
    builder.Connect(scene_graph.get_query_output_port(), windowed.GetInputPort("geometry_query"))
    builder.Connect(rig.left.color_image_output_port(), windowed.GetInputPort("left_full_rgb_image"))
    builder.Connect(rig.right.color_image_output_port(), windowed.GetInputPort("right_full_rgb_image"))
    return windowed


def build_stereo_rig(
    scene: Scene | None = None,
    meshcat=None,
    *,
    camera: StereoCamera = ZED2,
    third_marker: bool | None = None,
    export_label_images: bool = False,
    supersample: int = 1,
    supersample_markers: int = 0,
    render_windows=None,
):
    """The cell with the stereo rig, as a Diagram named ``"stereo_rig"``.

    With ``render_windows`` = a tracking :class:`~vsdrake.systems.vision.FeaturesFromImages` (not
    added; its markers, parameters), the exported ``camera_left.rgb_image`` /
    ``camera_right.rgb_image`` hold only the regions it reads around the exported input
    ``predicted_features`` (:func:`add_windowed_render`, then the integrated windows if
    ``supersample`` >= 2, whose markers are then the detector's), and ``camera_left.full_rgb_image``
    / ``camera_right.full_rgb_image`` are the same chain on the full frames.

    With ``supersample`` = k >= 2 the exported ``camera_left.rgb_image`` /
    ``camera_right.rgb_image`` are pixel-area integrated around ``supersample_markers``
    predicted markers (:func:`add_supersampled_windows`), whose [u_l, u_r, v] come in on
    the exported input ``predicted_features``; the point-sampled frames are exported as
    ``camera_left.point_sampled_rgb_image`` / ``camera_right.point_sampled_rgb_image``.

    .. pydrake_system::

        name: stereo_rig
        input_ports:
        - camera_robot.actuation
        - tool_robot.actuation
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - camera_left.rgb_image
        - camera_right.rgb_image

    The plant (subsystem ``"plant"``) is continuous, so
    :func:`vsdrake.diagrams.scene.set_scene_positions` poses both robots for
    a render. ``meshcat`` adds a ``MeshcatVisualizer``.
    """
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role

    builder = DiagramBuilder()
    plant, scene_graph, handles = add_cell(builder, scene, time_step=0.0, third_marker=third_marker)
    for name, instance in ((CAMERA_ROBOT, handles.camera_robot), (TOOL_ROBOT, handles.tool_robot)):
        builder.ExportInput(plant.get_actuation_input_port(instance), f"{name}.actuation")
        builder.ExportOutput(plant.get_state_output_port(instance), f"{name}.state")
    if render_windows is not None:
        rig = add_stereo_rig(
            builder, plant, scene_graph, camera, lens_frames=(handles.camera_left, handles.camera_right), export=False
        )
        windowed = add_windowed_render(
            builder, plant, scene_graph, rig, render_windows, lens_frames=(handles.camera_left, handles.camera_right)
        )
        predicted = builder.ExportInput(windowed.GetInputPort("predicted_features"), "predicted_features")
        chains = {
            "rgb_image": {side: windowed.GetOutputPort(f"{side}_rgb_image") for side in ("left", "right")},
            "full_rgb_image": {
                "left": rig.left.color_image_output_port(),
                "right": rig.right.color_image_output_port(),
            },
        }
        for port, sources in chains.items():
            if supersample > 1:
                ss = add_supersampled_windows(
                    builder,
                    plant,
                    scene_graph,
                    rig,
                    len(render_windows.markers),
                    samples_per_pixel=supersample,
                    marker_diameter=render_windows.params.marker_diameter,
                    lens_frames=(handles.camera_left, handles.camera_right),
                    name=f"{port}_supersampled_windows",
                    sources=sources,
                )
                builder.ConnectInput(predicted, ss.GetInputPort("predicted_features"))
                sources = {side: ss.GetOutputPort(f"{side}_rgb_image") for side in sources}
            for lens, side in zip(LENSES, ("left", "right")):
                builder.ExportOutput(sources[side], f"{lens}.{port}")
    elif supersample == 1:
        add_stereo_rig(
            builder,
            plant,
            scene_graph,
            camera,
            lens_frames=(handles.camera_left, handles.camera_right),
            export_label_images=export_label_images,
        )
    else:
        rig = add_stereo_rig(
            builder, plant, scene_graph, camera, lens_frames=(handles.camera_left, handles.camera_right), export=False
        )
        windows = add_supersampled_windows(
            builder,
            plant,
            scene_graph,
            rig,
            supersample_markers,
            samples_per_pixel=supersample,
            marker_diameter=scene.marker_diameter if scene else load_scene().marker_diameter,
            lens_frames=(handles.camera_left, handles.camera_right),
        )
        builder.ExportInput(windows.GetInputPort("predicted_features"), "predicted_features")
        for lens, sensor, side in ((LENSES[0], rig.left, "left"), (LENSES[1], rig.right, "right")):
            builder.ExportOutput(windows.GetOutputPort(f"{side}_rgb_image"), f"{lens}.rgb_image")
            builder.ExportOutput(sensor.color_image_output_port(), f"{lens}.point_sampled_rgb_image")
            if export_label_images:
                builder.ExportOutput(sensor.label_image_output_port(), f"{lens}.label_image")
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        ).set_name("meshcat_visualizer")
    diagram = builder.Build()
    diagram.set_name("stereo_rig")
    return diagram


def stereo_images(diagram, context, *, labels: bool = False):
    """Evaluate the exported images of a :func:`build_stereo_rig` diagram as numpy arrays.

    Returns ``(left_rgb, right_rgb)``, each (H, W, 3) uint8, or with
    ``labels=True`` also ``(left_label, right_label)`` (H, W) int16.
    """
    rgb = tuple(np.array(diagram.GetOutputPort(f"{lens}.rgb_image").Eval(context).data[:, :, :3]) for lens in LENSES)
    if not labels:
        return rgb
    lab = tuple(np.array(diagram.GetOutputPort(f"{lens}.label_image").Eval(context).data[:, :, 0]) for lens in LENSES)
    return rgb, lab


def _select_q(builder, state_port, name):
    """[q; v] (12) -> q (6) with a MatrixGain."""
    gain = builder.AddSystem(MatrixGain(np.hstack([np.eye(6), np.zeros((6, 6))])))
    gain.set_name(name)
    builder.Connect(state_port, gain.get_input_port())
    return gain.get_output_port()


def add_feature_source(
    builder,
    plant,
    scene_graph,
    scene: Scene | None = None,
    *,
    markers: str = "tool",
    features: str = "model",
    camera: StereoCamera = ZED2,
    rig: StereoRig | None = None,
    detector_options: dict | None = None,
):
    """Add the system that produces ``image_features`` and ``features_valid`` for one marker set.

    The one option ``features`` switches between the analytic map
    (``"model"``: :class:`~vsdrake.systems.CameraAndToolMap` on the tool
    robot's q, or :class:`~vsdrake.systems.CameraOnRobotMap` on the camera
    robot's q) and the rendered images (``"rendered"``: the stereo rig and
    :class:`~vsdrake.systems.vision.FeaturesFromImages`). Both systems have the
    output ports ``image_features`` and ``features_valid`` in the same order
    (R1..R3 or I1, I2 (, I3)).

    Parameters
    ----------
    builder, plant, scene_graph
        From :func:`vsdrake.diagrams.scene.add_cell` (plant finalized).
    scene : Scene, optional
    markers : {"tool", "reference"}
    features : {"model", "rendered"}
    camera : StereoCamera
    rig : StereoRig, optional
        Reuse an existing rig (``"rendered"``); default: add one (not exported).
    detector_options : dict, optional
        Keyword arguments of ``FeaturesFromImages`` (e.g. ``roi_half_size``).

    Returns
    -------
    System
        Its ports ``image_features`` and ``features_valid`` are the features.
    """

    if markers not in ("tool", "reference"):
        raise InvalidArgumentError(f"markers must be one of ['reference', 'tool']; got {markers!r}")
    if features not in ("model", "rendered"):
        raise InvalidArgumentError(f"features must be one of ['model', 'rendered']; got {features!r}")
    scene = load_scene() if scene is None else scene
    n_tool = sum(1 for k in (1, 2, 3) if plant.HasFrameNamed(f"I{k}", plant.GetModelInstanceByName("screwdriver")))
    if scene.tool.use_third_marker != (n_tool == 3):
        from dataclasses import replace

        scene = replace(scene, tool=replace(scene.tool, use_third_marker=n_tool == 3))
    if features == "model":
        if markers == "tool":
            system = builder.AddSystem(CameraAndToolMap(ToolModel.from_scene(scene, camera=camera)))
            robot = TOOL_ROBOT
        else:
            system = builder.AddSystem(CameraOnRobotMap(VisualModel.from_scene(scene, camera=camera)))
            robot = CAMERA_ROBOT
        system.set_name(f"{markers}_feature_map")
        q = _select_q(builder, plant.get_state_output_port(plant.GetModelInstanceByName(robot)), f"{robot}_q")
        builder.Connect(q, system.GetInputPort("q"))
        return system
    if rig is None:
        rig = add_stereo_rig(builder, plant, scene_graph, camera, export=False)
    if rig.camera != camera:
        raise InvalidArgumentError("rig.camera differs from camera: the detector must use the rig's intrinsics")
    factory = FeaturesFromImages.for_tool if markers == "tool" else FeaturesFromImages.for_reference
    system = builder.AddSystem(factory(scene, camera=camera, **(detector_options or {})))
    system.set_name(f"{markers}_feature_detector")
    builder.Connect(rig.left.color_image_output_port(), system.GetInputPort("left_rgb_image"))
    builder.Connect(rig.right.color_image_output_port(), system.GetInputPort("right_rgb_image"))
    return system
