"""What the stages of ``full-sequence`` (Figs. 2.2-2.3) hand over: stage 1's search, stage 2's camera-adjustment
target and averaging, the replay of a stage into the combined recording, and the sequence's errors.
"""

from __future__ import annotations

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.diagrams.scene import set_scene_positions
from vsdrake.diagrams.search import make_problem
from vsdrake.errors import VsdrakeError
from vsdrake.kinematics import UnreachablePoseError, inverse_kinematics
from vsdrake.maps.mimo import VisualModel, points_in_camera_visual
from vsdrake.models.scene import load_scene
from vsdrake.models.scene import look_at as look_at_pose
from vsdrake.scenarios.camera_location import locate_camera

#: Output sub-directory of each stage, in order.
STAGES = ("stage1_search", "stage2_camera_adjustment", "stage3_tool")

#: Frames per second of the combined recording (Meshcat's and MeshcatVisualizer's default).
RECORDING_FPS = 64.0

__all__ = [
    "RECORDING_FPS",
    "STAGES",
    "HandOverError",
    "SequenceError",
    "averaging_frames",
    "camera_adjustment_target",
    "locate_stage1",
    "replay",
]


class HandOverError(VsdrakeError, ValueError):
    """A stage's result cannot be handed to the next stage (unreachable, or markers not in view)."""


class SequenceError(VsdrakeError, ValueError):
    """A stage failed; raised after every output (and the summary) is written.

    ``metrics`` holds the summary that ``OUT/metrics.json`` has.
    """

    def __init__(self, message: str, metrics: dict):
        super().__init__(message)
        self.metrics = metrics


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
def locate_stage1(scene, meshcat, *, mode, driver, seed, resolution, field, q_tool, max_time, limits=None):
    """Stage 1: :func:`~vsdrake.scenarios.camera_location.locate_camera` with the tool robot at ``q_tool``
    (stage 3's start), inside the sequence's own recording session."""
    problem = make_problem(resolution=resolution, field=field, seed=seed, scene=scene).with_config(tie_break="random")
    return locate_camera(
        scene,
        meshcat if driver == "diagram" else None,
        mode=mode,
        driver=driver,
        seed=seed,
        problem=problem,
        max_time=max_time,
        q_tool=q_tool,
        record=False,
        limits=limits,
    )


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
