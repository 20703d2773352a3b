"""What a recording and a video of a run show: a view that frames the whole cell, the camera's frustum, the
tool's path, and an offscreen video of the run from that fixed viewpoint.

- :func:`cell_view` is the viewpoint: both robots' bases and the bolt in view, from the side the camera robot
  looks along (computed from the scene, so a moved bolt or a longer L_VT stays in frame);
- :func:`annotate_recording` sets Meshcat's camera to it and draws the ZED 2's view frustum (a child of the
  ZED body, so it moves with the camera robot in the recording) and the tool (or camera) path as a polyline;
- :func:`write_video` replays logged joint trajectories through an ``RgbdSensor`` at that viewpoint
  (``RenderEngineVtk``, headless) and writes the frames with OpenCV. The replay is kinematic: the run's own
  diagram and numbers are untouched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from vsdrake.camera.stereo import ZED2, StereoCamera
from vsdrake.diagrams.scene import add_cell, set_robot_positions
from vsdrake.errors import InvalidArgumentError
from vsdrake.models.scene import Scene, load_scene
from vsdrake.progress import periodic as progress_periodic

__all__ = ["VIDEO_FORMATS", "cell_view", "annotate_recording", "frustum_segments", "path_motion", "write_video"]

#: Video containers and their OpenCV codecs.
VIDEO_FORMATS = {".mp4": "mp4v", ".avi": "MJPG"}
#: Vertical field of view of the viewpoint (rad): Meshcat's default perspective camera (75 deg).
VIEW_FOV_Y = np.deg2rad(75.0)
#: Robot height the view keeps in frame (m): the IRB 4600's reach above its base.
_ROBOT_HEIGHT = 2.0
#: Where MeshcatVisualizer (illustration role) publishes the bodies: ``/drake/visualizer/<model>/<body>``.
_VISUALIZER = "/drake/visualizer"
#: Length of the drawn frustum along the optical axis (m): about the camera-to-bolt distance of the scene.
FRUSTUM_DEPTH = 1.2


def cell_view(scene: Scene | None = None, *, aspect: float = 16 / 9) -> tuple[np.ndarray, np.ndarray]:
    """(eye, target) in the world frame (V-bar): both robots' bases, their height and the bolt in view."""
    scene = load_scene() if scene is None else scene
    tool_base = np.asarray(scene.X_VT)[:3, 3]
    points = np.array([[0, 0, 0], [0, 0, _ROBOT_HEIGHT], tool_base, tool_base + [0, 0, _ROBOT_HEIGHT], scene.bolt])
    lo, hi = points.min(axis=0), points.max(axis=0)
    target = (lo + hi) / 2
    half_width = (hi[0] - lo[0]) / 2 + 1.0  # a metre of margin for the arms' reach to the side
    half_height = (hi[2] - lo[2]) / 2 + 0.5
    distance = max(half_width / (np.tan(VIEW_FOV_Y / 2) * aspect), half_height / np.tan(VIEW_FOV_Y / 2))
    direction = np.array([0.0, -1.0, 0.45])  # from the side, a little above
    eye = target + distance * direction / np.linalg.norm(direction)
    return eye, target


def _look_at(eye, target) -> RigidTransform:
    """The pose of a camera (Drake's convention: +z forward, +x right, +y down) at ``eye`` looking at ``target``."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return RigidTransform(RotationMatrix(np.column_stack([x, y, z])), np.asarray(eye, float))


def frustum_segments(camera: StereoCamera = ZED2, depth: float = FRUSTUM_DEPTH) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) points (3 x 8 each) of the left lens's view frustum in its camera frame (+z forward):
    four edges from the centre to the image corners at ``depth``, and the rectangle joining the corners."""
    corners = []
    for u, v in ((0, 0), (camera.width, 0), (camera.width, camera.height), (0, camera.height)):
        corners.append([(u - camera.c_u) / camera.f_u * depth, (v - camera.c_v) / camera.f_v * depth, depth])
    corners = np.array(corners).T
    start = np.hstack([np.zeros((3, 4)), corners])
    end = np.hstack([corners, np.roll(corners, -1, axis=1)])
    return start, end


def annotate_recording(
    meshcat, scene: Scene | None = None, *, path_points=None, camera: StereoCamera = ZED2, plant=None
) -> None:
    """Frame the cell (:func:`cell_view`), draw the left lens's view frustum as a child of the ZED body (so it
    moves with the camera robot in the recording) and ``path_points`` (N x 3, world) as a polyline.

    ``plant``: the run's MultibodyPlant, for the lens frame's pose in the ZED body (identity without it).
    """
    scene = load_scene() if scene is None else scene
    eye, target = cell_view(scene)
    meshcat.SetCameraPose(eye, target)
    start, end = frustum_segments(camera)
    X_BC = RigidTransform()
    if plant is not None and plant.HasFrameNamed("camera_left"):
        lens = plant.GetFrameByName("camera_left")
        X_BC = lens.GetFixedPoseInBodyFrame()
    frustum = f"{_VISUALIZER}/zed2/zed2_body/frustum"
    meshcat.SetLineSegments(frustum, start, end, 2.0, Rgba(1.0, 0.55, 0.0, 1.0))
    meshcat.SetTransform(frustum, X_BC)
    if path_points is not None and len(path_points) > 1:
        meshcat.SetLine("/annotations/path", np.asarray(path_points, float).T, 3.0, Rgba(0.1, 0.4, 1.0, 1.0))


def path_motion(q_nodes, *, hold_s: float = 0.25, move_s: float = 0.6, fps: float = 30.0):
    """(times, q) visiting the joint configurations ``q_nodes`` (k x 6) in turn: ``hold_s`` at each, a
    minimum-jerk move of ``move_s`` between them (a kinematic replay: the moves' dynamics are not simulated)."""
    q_nodes = np.atleast_2d(np.asarray(q_nodes, float))
    n_hold, n_move = max(1, round(hold_s * fps)), max(2, round(move_s * fps))
    s = np.linspace(0.0, 1.0, n_move, endpoint=False)[:, None]
    blend = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)  # zero velocity and acceleration at both ends
    frames = []
    for a, b in zip(q_nodes[:-1], q_nodes[1:]):
        frames += [a] * n_hold + list(a + blend * (b - a))
    frames += [q_nodes[-1]] * n_hold
    q = np.array(frames)
    return np.arange(len(q)) / fps, q


def _interpolate(times, q, at):
    q = np.asarray(q, float)
    return np.column_stack([np.interp(at, times, q[:, j]) for j in range(q.shape[1])])


def write_video(
    path, times, q_V, q_T, *, scene: Scene | None = None, fps: float = 30.0, width: int = 1280, height: int = 720
) -> Path:
    """Render the joint trajectories ``q_V``, ``q_T`` (samples x 6, at ``times``) as a video at ``path``.

    Frames at ``fps`` over ``[times[0], times[-1]]`` from :func:`cell_view`, through an ``RgbdSensor`` on a
    kinematic copy of the cell; ``.mp4`` (mp4v) or ``.avi`` (MJPG). Returns the path.
    """
    import cv2

    path = Path(path)
    if path.suffix not in VIDEO_FORMATS:
        raise InvalidArgumentError(f"--video {path}: the file must end in one of {sorted(VIDEO_FORMATS)}")
    if not (0 < fps <= 120):
        raise InvalidArgumentError(f"video fps must be in (0, 120]; got {fps!r}")
    for name, value in (("width", width), ("height", height)):
        if not (isinstance(value, int) and 16 <= value <= 3840):
            raise InvalidArgumentError(f"video {name} must be an integer in [16, 3840] px; got {value!r}")
    times = np.asarray(times, float)
    if times.ndim != 1 or len(times) < 2 or not np.all(np.diff(times) >= 0):
        raise InvalidArgumentError("write_video needs at least two increasing sample times")
    scene = load_scene() if scene is None else scene
    builder = DiagramBuilder()
    plant, scene_graph, _ = add_cell(builder, scene, time_step=0.0)
    scene_graph.AddRenderer("video", MakeRenderEngineVtk(RenderEngineVtkParams()))
    info = CameraInfo(width, height, VIEW_FOV_Y)
    core = RenderCameraCore("video", info, ClippingRange(0.05, 50.0), RigidTransform())
    eye, target = cell_view(scene, aspect=width / height)
    sensor = builder.AddSystem(
        RgbdSensor(
            SceneGraph.world_frame_id(),
            _look_at(eye, target),
            ColorRenderCamera(core, False),
            DepthRenderCamera(core, DepthRange(0.05, 50.0)),
        )
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sensor_context = sensor.GetMyContextFromRoot(context)
    frames = np.arange(times[0], times[-1] + 0.5 / fps, 1.0 / fps)
    qs_V, qs_T = _interpolate(times, q_V, frames), _interpolate(times, q_T, frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter.fourcc(*VIDEO_FORMATS[path.suffix]), fps, (width, height))
    tick = progress_periodic("video frame", len(frames), "frames")
    try:
        if not writer.isOpened():
            raise InvalidArgumentError(f"--video {path}: OpenCV cannot write a {path.suffix} file here")
        for k in range(len(frames)):
            set_robot_positions(plant, plant_context, q_V=qs_V[k], q_T=qs_T[k])
            rgba = sensor.color_image_output_port().Eval(sensor_context).data
            writer.write(cv2.cvtColor(np.asarray(rgba[:, :, :3]), cv2.COLOR_RGB2BGR))
            if tick is not None:
                tick(k + 1)
        writer.release()
        tmp.replace(path)
    finally:
        writer.release()
        tmp.unlink(missing_ok=True)
    return path
