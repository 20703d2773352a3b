"""The two-robot cell as a Drake diagram (docs/scene.md).

:func:`add_cell` adds everything to a ``DiagramBuilder`` (so inner loops and
the ``RgbdSensor`` rig can join the same builder); :func:`build_scene` is the
stand-alone diagram with exported ports and an optional Meshcat visualizer.

Model instances: ``camera_robot`` (welded at the world origin, W = V-bar),
``tool_robot`` (welded at X_WT = ``scene.X_VT``, eq. 3.145 with the scene's
yaw), ``zed2`` (frame ``camera`` at X_EC = translation(0, 0, L_CE) in the
camera robot's ``ee``, eq. 3.120), ``screwdriver`` (welded to the tool robot's
``ee``), ``reference_markers`` (R1..R3) and ``cell`` (floor, plate, bolt).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from vsdrake.diagrams.loading import (
    add_cell_fixtures,
    add_irb4600,
    add_reference_markers,
    add_screwdriver,
    add_zed2,
    as_rigid_transform,
)
from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.kinematics import IRB4600, RobotParameters, validate_q
from vsdrake.models.scene import Scene, load_scene

__all__ = [
    "CAMERA_ROBOT",
    "TOOL_ROBOT",
    "CellHandles",
    "add_robots_and_payloads",
    "add_cell",
    "build_scene",
    "scene_plant",
    "set_robot_positions",
    "set_scene_positions",
    "TOOL_START_DEG",
    "demo_trajectory",
    "record_scene_animation",
]

CAMERA_ROBOT = "camera_robot"
TOOL_ROBOT = "tool_robot"

#: Tool-robot start of the `vsdrake view` demo (deg): turned 90 deg away from
#: the workpiece with the arm raised, out of the camera's view.
TOOL_START_DEG = (90.0, -20.0, -40.0, 0.0, 60.0, 0.0)


@dataclass
class CellHandles:
    """Model instances and named frames of the cell (all in one plant).

    Attributes
    ----------
    camera_robot, tool_robot, zed2, screwdriver, reference_markers, cell : ModelInstanceIndex
    camera_robot_ee, tool_robot_ee : Frame
        The robots' ``ee`` frames (D-H frame 6).
    camera, camera_left, camera_right : Frame
        Stereo camera frame C (baseline centre) and the two lens frames.
    tool_markers : tuple of Frame
        I1, I2 (and I3) marker-centre frames.
    reference_markers_frames : tuple of Frame
        R1..R3 marker-centre frames.
    tool_tip, bolt_head : Frame
    """

    camera_robot: object
    tool_robot: object
    zed2: object
    screwdriver: object
    reference_markers: object
    cell: object
    camera_robot_ee: object
    tool_robot_ee: object
    camera: object
    camera_left: object
    camera_right: object
    tool_markers: tuple
    reference_markers_frames: tuple
    tool_tip: object
    bolt_head: object

    @classmethod
    def from_plant(cls, plant) -> "CellHandles":
        """Look the handles up by name in a plant built by :func:`add_cell`."""
        get = plant.GetModelInstanceByName
        zed2, tool = get("zed2"), get("screwdriver")
        markers = get("reference_markers")
        tool_markers = tuple(
            plant.GetFrameByName(f"I{k}", tool) for k in (1, 2, 3) if plant.HasFrameNamed(f"I{k}", tool)
        )
        return cls(
            camera_robot=get(CAMERA_ROBOT),
            tool_robot=get(TOOL_ROBOT),
            zed2=zed2,
            screwdriver=tool,
            reference_markers=markers,
            cell=get("cell"),
            camera_robot_ee=plant.GetFrameByName("ee", get(CAMERA_ROBOT)),
            tool_robot_ee=plant.GetFrameByName("ee", get(TOOL_ROBOT)),
            camera=plant.GetFrameByName("camera", zed2),
            camera_left=plant.GetFrameByName("camera_left", zed2),
            camera_right=plant.GetFrameByName("camera_right", zed2),
            tool_markers=tool_markers,
            reference_markers_frames=tuple(plant.GetFrameByName(f"R{k}", markers) for k in (1, 2, 3)),
            tool_tip=plant.GetFrameByName("tip", tool),
            bolt_head=plant.GetFrameByName("bolt_head", get("cell")),
        )


def add_robots_and_payloads(
    plant,
    parser,
    scene: Scene,
    *,
    camera_robot_params: RobotParameters = IRB4600,
    tool_robot_params: RobotParameters = IRB4600,
    third_marker: bool | None = None,
    **irb4600_options,
):
    """Add both IRB 4600s with their payloads (ZED 2 on the camera robot, screwdriver on the tool robot).

    The parts of the cell that have dynamics; :func:`add_cell` adds the fixtures and
    markers around them, and the inner loop's controller model uses this alone.
    ``irb4600_options`` (e.g. ``inertia=...``) go to :func:`add_irb4600` for both robots.

    Returns
    -------
    (camera_robot, tool_robot) : ModelInstanceIndex
    """
    camera_robot = add_irb4600(plant, parser, name=CAMERA_ROBOT, params=camera_robot_params, **irb4600_options)
    tool_robot = add_irb4600(
        plant, parser, name=TOOL_ROBOT, X_WB=as_rigid_transform(scene.X_VT), params=tool_robot_params, **irb4600_options
    )
    add_zed2(plant, parser, parent_frame=plant.GetFrameByName("ee", camera_robot), X_PC=scene.X_EC)
    add_screwdriver(
        plant,
        parser,
        parent_frame=plant.GetFrameByName("ee", tool_robot),
        tool=scene.tool,
        third_marker=third_marker,
        marker_diameter=scene.marker_diameter,
    )
    return camera_robot, tool_robot


def add_cell(
    builder,
    scene: Scene | None = None,
    *,
    time_step: float = 0.001,
    third_marker: bool | None = None,
    camera_robot_params: RobotParameters = IRB4600,
    tool_robot_params: RobotParameters = IRB4600,
    finalize: bool = True,
    **irb4600_options,
):
    """Add the plant, scene graph and every model of the cell to ``builder``.

    Parameters
    ----------
    builder : DiagramBuilder
    scene : Scene, optional
        Default: ``models/scene.yaml``.
    time_step : float
        Plant period (s); 0 for a continuous plant.
    third_marker : bool, optional
        Add the off-axis tool marker I3 (default: ``scene.tool.use_third_marker``).
    camera_robot_params, tool_robot_params : RobotParameters
        D-H lengths of each robot's *true* plant (e.g. ``IRB4600.scaled(L2=1.1)``).
    finalize : bool
        Finalize the plant (pass False to add more models first).
    irb4600_options
        Passed to :func:`add_irb4600` for both robots, e.g. ``inertia=`` or ``actuator=`` of the
        *true* plant (robustness studies).

    Returns
    -------
    plant : MultibodyPlant
        Named ``"plant"``. Default joint positions: q-bar_V for the camera
        robot and q_T_target for the tool robot, both from the nominal model.
    scene_graph : SceneGraph
        Named ``"scene_graph"``.
    handles : CellHandles
    """
    scene = load_scene() if scene is None else scene
    if not isinstance(scene, Scene):
        raise InvalidTypeError(f"scene must be a vsdrake Scene; got {type(scene).__name__}")
    if not (np.isfinite(time_step) and time_step >= 0):
        raise InvalidArgumentError(f"time_step must be >= 0 s; got {time_step}")
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    parser = Parser(plant)
    camera_robot, tool_robot = add_robots_and_payloads(
        plant,
        parser,
        scene,
        camera_robot_params=camera_robot_params,
        tool_robot_params=tool_robot_params,
        third_marker=third_marker,
        **irb4600_options,
    )
    add_reference_markers(plant, parser, scene=scene)
    add_cell_fixtures(plant, parser, scene=scene)
    _set_default_angles(plant, camera_robot, scene.q_V_nominal())
    _set_default_angles(plant, tool_robot, scene.q_T_target())
    if finalize:
        plant.Finalize()
    return plant, scene_graph, CellHandles.from_plant(plant)


def _set_default_angles(plant, instance, q) -> None:
    for i, angle in enumerate(validate_q(q)):
        plant.GetJointByName(f"joint{i + 1}", instance).set_default_angle(float(angle))


def build_scene(
    scene: Scene | None = None,
    meshcat=None,
    *,
    time_step: float = 0.001,
    third_marker: bool | None = None,
    camera_robot_params: RobotParameters = IRB4600,
    tool_robot_params: RobotParameters = IRB4600,
):
    """The cell as a Diagram named ``"scene"``.

    .. pydrake_system::

        name: scene
        input_ports:
        - camera_robot.actuation
        - tool_robot.actuation
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - query_object

    Exported ports:

    - inputs ``camera_robot.actuation``, ``tool_robot.actuation`` (6 joint torques each);
    - outputs ``camera_robot.state``, ``tool_robot.state`` ([q; v], 12 each) and
      ``query_object``.

    Parameters
    ----------
    scene : Scene, optional
        Default: ``models/scene.yaml``.
    meshcat : Meshcat, optional
        If given, a ``MeshcatVisualizer`` (illustration role) named
        ``"meshcat_visualizer"`` is added.
    time_step, third_marker, camera_robot_params, tool_robot_params
        As in :func:`add_cell`.
    """
    builder = DiagramBuilder()
    plant, scene_graph, handles = add_cell(
        builder,
        scene,
        time_step=time_step,
        third_marker=third_marker,
        camera_robot_params=camera_robot_params,
        tool_robot_params=tool_robot_params,
    )
    for name, instance in ((CAMERA_ROBOT, handles.camera_robot), (TOOL_ROBOT, handles.tool_robot)):
        builder.ExportInput(plant.get_actuation_input_port(instance), f"{name}.actuation")
        builder.ExportOutput(plant.get_state_output_port(instance), f"{name}.state")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
        visualizer.set_name("meshcat_visualizer")
    diagram = builder.Build()
    diagram.set_name("scene")
    return diagram


def scene_plant(diagram):
    """The ``MultibodyPlant`` (subsystem ``"plant"``) of a diagram built from :func:`add_cell`."""
    return diagram.GetSubsystemByName("plant")


def set_robot_positions(plant, plant_context, *, q_V=None, q_T=None) -> None:
    """Set the camera robot's (``q_V``) and/or tool robot's (``q_T``) joint angles (rad)."""
    if q_V is not None:
        plant.SetPositions(plant_context, plant.GetModelInstanceByName(CAMERA_ROBOT), validate_q(q_V, "q_V"))
    if q_T is not None:
        plant.SetPositions(plant_context, plant.GetModelInstanceByName(TOOL_ROBOT), validate_q(q_T, "q_T"))


def set_scene_positions(diagram, context, *, q_V=None, q_T=None) -> None:
    """:func:`set_robot_positions` on the plant inside ``diagram``'s root ``context``."""
    plant = scene_plant(diagram)
    set_robot_positions(plant, plant.GetMyMutableContextFromRoot(context), q_V=q_V, q_T=q_T)


# -- demo animation ---------------------------------------------------------------------------
def _min_jerk(s):
    """Quintic blend 10 s^3 - 15 s^4 + 6 s^5: zero velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def demo_trajectory(scene: Scene | None = None, *, duration: float = 4.0, fps: float = 30.0):
    """Joint trajectories of the `vsdrake view` demo.

    The camera robot moves from ABB's home pose (q = 0) to q-bar_V during the
    first 60 % of ``duration``; the tool robot moves from :data:`TOOL_START_DEG`
    (out of view) to q_T_target during the last 70 %, both with minimum-jerk
    blends.

    Returns
    -------
    times : ndarray (K,)
    q_V, q_T : ndarray (K, 6)
        Joint angles (rad).
    """
    if not (np.isfinite(duration) and duration > 0):
        raise InvalidArgumentError(f"duration must be > 0 s; got {duration}")
    if not (np.isfinite(fps) and fps > 0):
        raise InvalidArgumentError(f"fps must be > 0; got {fps}")
    scene = load_scene() if scene is None else scene
    n = max(2, int(round(duration * fps)) + 1)
    times = np.linspace(0.0, duration, n)
    s = times / duration
    qV0, qV1 = np.zeros(6), scene.q_V_nominal()
    qT0, qT1 = np.deg2rad(TOOL_START_DEG), scene.q_T_target()
    a = _min_jerk(s / 0.6)[:, None]
    b = _min_jerk((s - 0.3) / 0.7)[:, None]
    return times, qV0 + a * (qV1 - qV0), qT0 + b * (qT1 - qT0)


def record_scene_animation(diagram, meshcat, times, q_V, q_T, *, context=None) -> int:
    """Publish every frame of a joint trajectory into a Meshcat recording.

    Calls ``meshcat.StartRecording``, sets both robots' positions and forces a
    publish at each time, then ``StopRecording`` and ``PublishRecording`` so
    the browser replays it. Returns the number of frames.
    """
    times = np.asarray(times, dtype=float)
    q_V = np.asarray(q_V, dtype=float)
    q_T = np.asarray(q_T, dtype=float)
    if not (q_V.shape == q_T.shape == (len(times), 6)):
        raise InvalidArgumentError(f"q_V and q_T must have shape ({len(times)}, 6); got {q_V.shape} and {q_T.shape}")
    context = diagram.CreateDefaultContext() if context is None else context
    fps = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 30.0
    meshcat.StartRecording(frames_per_second=float(fps))
    for t, qv, qt in zip(times, q_V, q_T):
        context.SetTime(float(t))
        set_scene_positions(diagram, context, q_V=qv, q_T=qt)
        diagram.ForcedPublish(context)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return len(times)
