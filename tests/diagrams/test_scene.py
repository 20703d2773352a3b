"""The cell diagram: instances, frames, markers, ports, positions, demo animation."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.geometry import Box, Cylinder, Meshcat, Role, Sphere
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from vsdrake.camera import ZED2
from vsdrake.diagrams.scene import (
    TOOL_START_DEG,
    CellHandles,
    add_cell,
    build_scene,
    demo_trajectory,
    record_scene_animation,
    scene_plant,
    set_robot_positions,
    set_scene_positions,
)
from vsdrake.kinematics import IRB4600, JOINT_LIMITS, InvalidJointError, forward_kinematics
from vsdrake.models.cell import reference_marker_centers
from vsdrake.models.scene import TOOL_LAYOUTS, load_scene

deg = np.deg2rad
DOC_SCENE_MD = Path(__file__).resolve().parents[2] / "docs" / "scene.md"


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def dissertation_scene(scene):
    """The reference scene with section 6.1's two on-axis tool markers (TOOL_LAYOUTS["dissertation"])."""
    return replace(scene, tool=scene.tool.with_layout("dissertation"))


@pytest.fixture(scope="module")
def dut(scene):
    diagram = build_scene(scene)
    context = diagram.CreateDefaultContext()
    plant = scene_plant(diagram)
    return diagram, context, plant, CellHandles.from_plant(plant)


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def _plant_context(dut):
    diagram, context, plant, _ = dut
    return plant.GetMyMutableContextFromRoot(context)


def _geometries(plant, scene_graph_inspector, body):
    frame_id = plant.GetBodyFrameIdOrThrow(body.index())
    return scene_graph_inspector.GetGeometries(frame_id, Role.kIllustration)


def test_ports_and_names(dut):
    diagram, _, plant, handles = dut
    assert diagram.get_name() == "scene"
    inputs = [diagram.get_input_port(i).get_name() for i in range(diagram.num_input_ports())]
    outputs = [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]
    assert inputs == ["camera_robot.actuation", "tool_robot.actuation"]
    assert outputs == ["camera_robot.state", "tool_robot.state", "query_object"]
    assert diagram.GetInputPort("tool_robot.actuation").size() == 6
    assert diagram.GetOutputPort("camera_robot.state").size() == 12
    assert {s.get_name() for s in diagram.GetSystems()} == {"plant", "scene_graph"}
    names = {plant.GetModelInstanceName(i) for i in (handles.camera_robot, handles.tool_robot, handles.zed2)}
    assert names == {"camera_robot", "tool_robot", "zed2"}
    assert plant.num_positions() == 12 and plant.num_actuators() == 12


def test_default_positions_are_the_nominal_poses(dut, scene):
    diagram, _, plant, handles = dut
    context = diagram.CreateDefaultContext()
    state_V = diagram.GetOutputPort("camera_robot.state").Eval(context)
    state_T = diagram.GetOutputPort("tool_robot.state").Eval(context)
    assert_allclose(state_V[:6], scene.q_V_nominal(), atol=1e-12)
    assert_allclose(state_T[:6], scene.q_T_target(), atol=1e-12)
    assert_allclose(state_V[6:], 0)
    assert_allclose(state_T[6:], 0)
    pc = plant.GetMyContextFromRoot(context)
    # The nominal camera pose and the tool tip on the bolt head (scene.py).
    assert_allclose(handles.camera.CalcPoseInWorld(pc).GetAsMatrix4(), scene.X_VC_nominal, atol=1e-9)
    assert_allclose(
        handles.tool_tip.CalcPoseInWorld(pc).translation(),
        handles.bolt_head.CalcPoseInWorld(pc).translation(),
        atol=1e-9,
    )
    # Marker M at L_M = 2.87 m (docs/scene.md), head top 0.02 m above the floor.
    assert_allclose(handles.bolt_head.CalcPoseInWorld(pc).translation(), [2.87, 0, 0.02], atol=1e-12)


def test_robots_are_welded_where_the_scene_says(dut, scene):
    _, _, plant, handles = dut
    pc = _plant_context(dut)
    X_WV = plant.GetFrameByName("base_link", handles.camera_robot).CalcPoseInWorld(pc).GetAsMatrix4()
    X_WT = plant.GetFrameByName("base_link", handles.tool_robot).CalcPoseInWorld(pc).GetAsMatrix4()
    assert_allclose(X_WV, np.eye(4), atol=1e-15)
    assert_allclose(X_WT, scene.X_VT, atol=1e-15)  # eq. (3.145) with the scene's yaw


def test_camera_frame_is_ee_times_X_EC(dut, scene):
    _, _, plant, handles = dut
    pc = _plant_context(dut)
    rng = np.random.default_rng(4)
    for q in rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(50, 6)):
        set_robot_positions(plant, pc, q_V=q)
        X_WE = forward_kinematics(q)
        # X_VC = X_VE(q) X_EC, eq. (3.120) with X_EC = translation(0, 0, L_CE = 0.017).
        assert_allclose(handles.camera.CalcPoseInWorld(pc).GetAsMatrix4(), X_WE @ scene.X_EC, atol=1e-9)
        for frame, x in ((handles.camera_left, -0.06), (handles.camera_right, 0.06)):
            X_CL = frame.CalcPose(pc, handles.camera).GetAsMatrix4()
            assert_allclose(X_CL, np.array([[1, 0, 0, x], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]]), atol=1e-15)
    assert scene.X_EC[2, 3] == 0.017 and ZED2.baseline == 0.12


def _max_z(shape, X_CG):
    """Largest z, in frame C, of a box/cylinder/sphere posed at X_CG."""
    R, p = X_CG.rotation().matrix(), X_CG.translation()
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        return p[2] + np.abs(R[2]) @ half
    if isinstance(shape, Cylinder):
        c = abs(R[2, 2])
        return p[2] + c * shape.length() / 2 + shape.radius() * np.sqrt(max(0.0, 1 - c * c))
    return p[2] + shape.radius()


def test_camera_body_is_behind_the_lens_plane(dut):
    diagram, _, plant, handles = dut
    inspector = diagram.GetSubsystemByName("scene_graph").model_inspector()
    body = plant.GetBodyByName("zed2_body", handles.zed2)
    assert body.default_mass() == pytest.approx(0.17)
    assert_allclose(handles.camera.GetFixedPoseInBodyFrame().GetAsMatrix4(), np.eye(4))
    ids = _geometries(plant, inspector, body)
    assert len(ids) == 3
    for gid in ids:
        assert _max_z(inspector.GetShape(gid), inspector.GetPoseInFrame(gid)) <= 1e-12


def test_reference_markers_are_red_spheres_at_the_scene_positions(dut, scene):
    diagram, _, plant, handles = dut
    inspector = diagram.GetSubsystemByName("scene_graph").model_inspector()
    pc = _plant_context(dut)
    # The scene's markers rest on the floor (z = D/2), so the rendered centres are the YAML points.
    assert_allclose(reference_marker_centers(scene), scene.p_VR, atol=0)
    for k, frame in enumerate(handles.reference_markers_frames):
        assert frame.name() == f"R{k + 1}"
        assert_allclose(frame.CalcPoseInWorld(pc).translation(), scene.p_VR[k], atol=1e-15)
        (gid,) = _geometries(plant, inspector, frame.body())
        assert inspector.GetName(gid) == f"reference_markers::R{k + 1}"
        shape = inspector.GetShape(gid)
        assert isinstance(shape, Sphere) and shape.radius() == pytest.approx(0.006)
        rgba = inspector.GetIllustrationProperties(gid).GetProperty("phong", "diffuse")
        assert (rgba.r(), rgba.g(), rgba.b(), rgba.a()) == (1, 0, 0, 1)
        assert inspector.GetPerceptionProperties(gid) is not None  # RgbdSensors see it


def test_raised_marker_when_it_would_sink(scene):
    sunk = replace(scene, reference_markers=[[2.62, -0.25, 0.0], [3.12, -0.25, 0.001], [2.87, 0.3, 0.5]])
    assert_allclose(reference_marker_centers(sunk)[:, 2], [0.006, 0.006, 0.5])


def test_tool_markers_are_green_spheres_in_the_ee_frame(dut, scene):
    diagram, _, plant, handles = dut
    inspector = diagram.GetSubsystemByName("scene_graph").model_inspector()
    pc = _plant_context(dut)
    set_robot_positions(plant, pc, q_T=deg([10, 20, 30, 40, 50, 60]))
    assert [f.name() for f in handles.tool_markers] == ["I1", "I2", "I3"]
    for frame, p_TeI in zip(handles.tool_markers, scene.tool.p_TeI):
        assert_allclose(frame.CalcPose(pc, handles.tool_robot_ee).translation(), p_TeI, atol=1e-15)
        (gid,) = _geometries(plant, inspector, frame.body())
        assert inspector.GetName(gid) == f"screwdriver::{frame.name()}"
        assert inspector.GetShape(gid).radius() == pytest.approx(0.006)
        rgba = inspector.GetIllustrationProperties(gid).GetProperty("phong", "diffuse")
        assert (rgba.r(), rgba.g(), rgba.b(), rgba.a()) == (0, 1, 0, 1)
    # The constellation layout (docs/scene.md): three markers 50 mm off the tool axis on the camera
    # side (+y of Te), away from the flange face (section 6.1's I1 = (0, 0, 0) is hidden by the wrist
    # in a render, errata M5), 80 mm apart across and 70 mm along the tool.
    assert scene.tool.layout == "constellation"
    assert_allclose(scene.tool.p_TeI, [[-0.04, 0.03, 0.045], [0.04, 0.03, 0.115], [0.04, 0.03, 0.045]], atol=1e-15)
    assert_allclose(handles.tool_tip.CalcPose(pc, handles.tool_robot_ee).translation(), [0, 0, 0.127], atol=1e-15)


def test_dissertation_layout_has_two_markers_on_the_tool_axis(dissertation_scene):
    # TOOL_LAYOUTS["dissertation"]: section 6.1's two on-axis markers, away from the flange face:
    # I1 at L_tool/2, I2 near the tip (errata M5); no I3 unless asked for.
    tool = dissertation_scene.tool
    assert tool.layout == "dissertation" and not tool.use_third_marker
    assert_allclose(tool.p_TeI, [[0, 0, tool.length / 2], [0, 0, 0.115]], atol=1e-15)
    assert_allclose(TOOL_LAYOUTS["dissertation"]["third_marker"], [0.04, 0, 0.0635])
    plant, _, handles = add_cell(DiagramBuilder(), dissertation_scene)
    pc = plant.CreateDefaultContext()
    assert [f.name() for f in handles.tool_markers] == ["I1", "I2"]
    for frame, p_TeI in zip(handles.tool_markers, tool.p_TeI):
        assert_allclose(frame.CalcPose(pc, handles.tool_robot_ee).translation(), p_TeI, atol=1e-15)


@pytest.mark.parametrize("how", ["argument", "scene"])
def test_third_marker_option_adds_I3(dissertation_scene, how):
    scene = dissertation_scene  # two markers unless I3 is asked for
    if how == "argument":
        plant, _, handles = add_cell(DiagramBuilder(), scene, third_marker=True)
    else:
        plant, _, handles = add_cell(DiagramBuilder(), replace(scene, tool=replace(scene.tool, use_third_marker=True)))
    pc = plant.CreateDefaultContext()
    assert [f.name() for f in handles.tool_markers] == ["I1", "I2", "I3"]
    dut = handles.tool_markers[2].CalcPose(pc, handles.tool_robot_ee).translation()
    assert_allclose(dut, scene.tool.third_marker, atol=1e-14)
    plant, _, handles = add_cell(DiagramBuilder(), scene, third_marker=False)
    assert len(handles.tool_markers) == 2


def test_perturbed_robots(scene):
    params = IRB4600.scaled(L2=1.1)
    plant, _, handles = add_cell(DiagramBuilder(), scene, camera_robot_params=params, tool_robot_params=params)
    pc = plant.CreateDefaultContext()
    q = deg([5, 30, -20, 10, 40, -60])
    set_robot_positions(plant, pc, q_V=q, q_T=q)
    X = forward_kinematics(q, params)
    assert_allclose(handles.camera_robot_ee.CalcPoseInWorld(pc).GetAsMatrix4(), X, atol=1e-9)
    X = scene.X_VT @ forward_kinematics(q, params)
    assert_allclose(handles.tool_robot_ee.CalcPoseInWorld(pc).GetAsMatrix4(), X, atol=1e-9)


def test_add_cell_can_leave_the_plant_open(scene):
    builder = DiagramBuilder()
    plant, scene_graph, handles = add_cell(builder, scene, finalize=False)
    assert not plant.is_finalized()
    plant.Finalize()
    assert handles.camera_left.name() == "camera_left"
    assert scene_graph.get_name() == "scene_graph"


def test_position_helpers_validate(dut):
    diagram, context, _, _ = dut
    with pytest.raises(InvalidJointError, match="q_V must have shape"):
        set_scene_positions(diagram, context, q_V=np.zeros(5))
    with pytest.raises(InvalidJointError, match="q_T contains 1 non-finite"):
        set_scene_positions(diagram, context, q_T=[0, 0, np.nan, 0, 0, 0])
    with pytest.raises(TypeError, match="scene must be a vsdrake Scene"):
        add_cell(DiagramBuilder(), {"L_VT": 4.2})
    with pytest.raises(ValueError, match="time_step must be >= 0"):
        add_cell(DiagramBuilder(), time_step=-1.0)


def test_gravity_compensation_holds_the_pose(scene):
    # The exported ports are usable: feeding -tau_g keeps both robots still.
    diagram = build_scene(scene, time_step=0.001)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant = scene_plant(diagram)
    pc = plant.GetMyContextFromRoot(context)
    tau_g = plant.CalcGravityGeneralizedForces(pc)
    for name in ("camera_robot", "tool_robot"):
        instance = plant.GetModelInstanceByName(name)
        u = -plant.GetVelocitiesFromArray(instance, tau_g)
        diagram.GetInputPort(f"{name}.actuation").FixValue(context, u)
    simulator.AdvanceTo(0.05)
    assert_allclose(diagram.GetOutputPort("camera_robot.state").Eval(context)[:6], scene.q_V_nominal(), atol=1e-9)
    assert_allclose(diagram.GetOutputPort("tool_robot.state").Eval(context)[:6], scene.q_T_target(), atol=1e-9)


def test_demo_trajectory_starts_out_of_view_and_ends_at_the_targets(scene, dut):
    times, q_V, q_T = demo_trajectory(scene, duration=2.0, fps=30)
    assert len(times) == 61 and times[-1] == 2.0
    assert_allclose(q_V[0], 0)
    assert_allclose(np.rad2deg(q_T[0]), TOOL_START_DEG)
    assert_allclose(q_V[-1], scene.q_V_nominal(), atol=1e-12)
    assert_allclose(q_T[-1], scene.q_T_target(), atol=1e-12)
    for q in (q_V, q_T):
        assert np.all((q >= JOINT_LIMITS[:, 0]) & (q <= JOINT_LIMITS[:, 1]))
    # At the start the tool markers are outside both images (camera already at its nominal pose).
    _, _, plant, handles = dut
    pc = _plant_context(dut)
    set_robot_positions(plant, pc, q_V=scene.q_V_nominal(), q_T=q_T[0])
    X_CW = handles.camera.CalcPoseInWorld(pc).inverse()
    p_C = np.array([X_CW @ f.CalcPoseInWorld(pc).translation() for f in handles.tool_markers])
    assert not ZED2.in_image(ZED2.project(p_C, allow_behind=True)).any()
    with pytest.raises(ValueError, match="duration must be > 0"):
        demo_trajectory(scene, duration=0)


def test_meshcat_visualizer_and_recording(scene, meshcat):
    diagram = build_scene(scene, meshcat)
    assert diagram.GetSubsystemByName("meshcat_visualizer") is not None
    times, q_V, q_T = demo_trajectory(scene, duration=0.2, fps=20)
    assert record_scene_animation(diagram, meshcat, times, q_V, q_T) == 5
    assert "set_animation" in meshcat.StaticHtml()
    with pytest.raises(ValueError, match="must have shape"):
        record_scene_animation(diagram, meshcat, times, q_V[:2], q_T)


def _fmt(x, digits, whole=False):
    """``x`` as docs/scene.md prints it: Unicode minus; with ``whole``, whole numbers without decimals."""
    s = f"{x:.{digits}f}"
    if whole and float(s) == int(float(s)):
        s = str(int(float(s)))
    return s.replace("-", "\N{MINUS SIGN}")


def test_numbers_stated_in_docs_scene_md(scene):
    # docs/scene.md states these; recompute them (tolerances = the digits printed there).
    from vsdrake.camera.stereo import marker_depth_limit
    from vsdrake.maps import ToolModel
    from vsdrake.maps.mimo import h_jacobian

    doc = DOC_SCENE_MD.read_text()
    P = IRB4600
    forearm = np.hypot(P.L3, P.L4)
    r_V = P.L2 + forearm - P.Lt - 0.017  # eq. (4.51), PC = 17 mm
    r_T = P.L2 + forearm - P.Lt - 0.127  # eq. (4.52), PJ_tool = 127 mm
    r_Vr = P.L2 + forearm + P.Lt + 0.034  # eq. (4.55), PJ_camera = 34 mm
    r_Tr = P.L2 + forearm + P.Lt + 0.127  # eq. (4.56)

    # L_VT: bases 4.55 m apart (eq. 3.145); chapter 4's shoulders O = (a1, 0, L1) 4.2 m apart.
    O = np.array([P.a1, 0.0, P.L1, 1.0])
    O_V, O_T = O[:3], (scene.X_VT @ O)[:3]
    shoulders = np.linalg.norm(O_T - O_V)
    assert scene.L_VT == 4.55
    assert_allclose(O_T, [4.375, 0, 0.495], atol=1e-12)
    assert shoulders == pytest.approx(4.2, abs=1e-12)
    assert r_Vr + r_Tr == pytest.approx(4.1826, abs=5e-5)
    assert shoulders - (r_Vr + r_Tr) == pytest.approx(0.017, abs=5e-4)  # eq. (4.57) holds
    assert r_Vr + r_Tr + 2 * P.a1 == pytest.approx(4.533, abs=5e-4)  # the smallest base distance

    # L_M window, eqs. (4.58)-(4.70), with the formula and the printed radii.
    ta, tb = np.tan(ZED2.fov_x / 2), np.tan(ZED2.fov_y / 2)
    d = (ZED2.baseline / 2) / ta  # eq. (4.59)
    assert d == pytest.approx(0.0642, abs=5e-5)

    def low(r):  # a1 + L_VT - r cos(asin(L1 / r)), L_VT between the shoulders
        return P.a1 + shoulders - np.sqrt(r**2 - P.L1**2)

    def high(r):
        return r / np.cos(ZED2.fov_x / 2) + (P.L1 - d) * ta + P.a1

    assert low(r_T) == pytest.approx(2.839, abs=5e-4)
    assert low(1.606) == pytest.approx(2.847, abs=5e-4)
    assert high(r_V) == pytest.approx(2.936, abs=5e-4)
    assert high(1.716) == pytest.approx(2.925, abs=5e-4)
    L_M = scene.bolt[0]
    assert L_M == 2.87
    assert max(low(r_T), low(1.606)) < L_M < min(high(r_V), high(1.716))
    # The bolt inside the tool robot's dexterous sphere (floor radius r_T cos(theta2)), 31 mm in.
    assert abs(O_T[0] - L_M) == pytest.approx(1.505, abs=5e-4)
    assert np.sqrt(r_T**2 - P.L1**2) == pytest.approx(1.536, abs=5e-4)

    # The camera centre in the operational space, eqs. (4.74)-(4.78).
    C = np.asarray(scene.camera.position)
    margin_77 = r_V**2 - (C[2] - P.L1) ** 2 - (C[0] - P.a1) ** 2 - C[1] ** 2  # eq. (4.77)
    margin_78 = (C[2] - d) ** 2 - (C[0] - L_M) ** 2 / ta**2 - C[1] ** 2 / tb**2  # eq. (4.78)
    assert margin_77 == pytest.approx(0.0289, abs=5e-5)
    assert margin_78 == pytest.approx(0.0711, abs=5e-5)
    assert (C[2] - d) * ta - abs(C[0] - L_M) == pytest.approx(0.024, abs=5e-4)
    coeffs = [1 + ta**2, -2 * (ta**2 * d + ta * (L_M - P.a1) + P.L1)]
    coeffs.append(ta**2 * d**2 + 2 * ta * (L_M - P.a1) * d + (L_M - P.a1) ** 2 - r_V**2 + P.L1**2)
    assert_allclose(coeffs, [1.8722, -6.1359, 4.8635], atol=5e-5)  # eq. (4.74)
    Z_range = np.sort(np.roots(coeffs))
    assert_allclose(Z_range, [1.343, 1.935], atol=5e-4)
    assert Z_range[0] < C[2] < Z_range[1]
    assert marker_depth_limit(ZED2.f_u, 0.012, 5.0) == pytest.approx(2.467, abs=5e-4)  # eq. (4.64)

    # The nominal camera pose.
    axis = scene.X_VC_nominal[:3, 2]
    assert_allclose(axis, [0.672, 0, -0.741], atol=5e-4)
    assert np.rad2deg(np.arcsin(-axis[2])) == pytest.approx(47.8, abs=0.05)
    assert np.linalg.norm(C - scene.bolt) == pytest.approx(1.928, abs=5e-4)
    assert np.linalg.norm(C - scene.bolt - [0, 0, scene.bolt_head_height]) == pytest.approx(1.913, abs=5e-4)
    q_V, q_T = np.rad2deg(scene.q_V_nominal()), np.rad2deg(scene.q_T_target())
    assert_allclose(q_V, [0, 24.982, -29.603, 0, 52.409, -90], atol=5e-4)
    assert_allclose(q_T, [0, 60.472, -7.854, 0, 37.382, 90], atol=5e-4)
    for q in (q_V, q_T):
        assert "(" + ", ".join(_fmt(x, 3, whole=True) for x in q) + ") deg" in doc

    # Rank 6 with the constellation (the reference scene).
    J = h_jacobian(scene.q_T_target(), ToolModel.from_scene(scene))
    s = np.linalg.svd(J, compute_uv=False)
    assert J.shape == (9, 6) and np.linalg.matrix_rank(J) == 6
    assert_allclose(s, [2333, 721, 90.3, 28.9, 23.9, 13.2], rtol=6e-3)
    assert s[0] / s[-1] == pytest.approx(177, abs=0.5)
    # Rank 5 with the dissertation's I1, I2 on the tool axis; rank 6 with its I3 (smallest singular value 8.80).
    diss = replace(scene, tool=scene.tool.with_layout("dissertation"))
    J = h_jacobian(scene.q_T_target(), ToolModel.from_scene(diss))
    assert np.linalg.matrix_rank(J) == 5 and np.linalg.norm(J[:, 5]) < 1e-12
    assert_allclose(np.linalg.svd(J, compute_uv=False)[:5], [1839, 565, 60.6, 17.0, 9.61], rtol=6e-3)
    s3 = replace(diss, tool=replace(diss.tool, use_third_marker=True))
    J3 = h_jacobian(scene.q_T_target(), ToolModel.from_scene(s3))
    assert J3.shape == (9, 6) and np.linalg.matrix_rank(J3) == 6
    assert np.linalg.svd(J3, compute_uv=False)[-1] == pytest.approx(8.80, abs=5e-3)


DOC_MARKERS = {  # docs/scene.md, "Markers": depth Z_C (m) and (u_l, u_r, v) px; the constellation's I1..I3
    "R1": (1.755, (1141.1, 1070.8, 665.4)),
    "R2": (2.091, (1111.9, 1052.9, 463.0)),
    "R3": (1.923, (831.2, 767.0, 555.3)),
    "I1": (1.832, (970.7, 903.4, 532.4)),
    "I2": (1.883, (1014.1, 948.6, 558.2)),
    "I3": (1.832, (1015.6, 948.3, 532.4)),
}


def test_marker_images_stated_in_docs_scene_md(scene):
    # Independently of IK and of StereoCamera.project: the camera pose from look_at, the tool
    # ee pose from the target (rotation [n s a], tip on the bolt head), a rectified pinhole pair.
    from vsdrake.maps import ToolModel, VisualModel, points_in_camera_visual, tool_points_in_camera

    doc = DOC_SCENE_MD.read_text()
    R_VTe = np.asarray(scene.tool.target_rotation, float)
    tip = np.asarray(scene.bolt) + [0, 0, scene.bolt_head_height]
    o_VTe = tip - R_VTe[:, 2] * scene.tool.length
    assert scene.tool.use_third_marker
    p_TeI = np.vstack([scene.tool.markers, [scene.tool.third_marker]])
    p_VI = p_TeI @ R_VTe.T + o_VTe
    # 30 mm nearer the camera (-x of V) than the tool axis at x = 2.87, 40 mm either side of it.
    assert_allclose(p_VI, [[2.84, 0.04, 0.102], [2.84, -0.04, 0.032], [2.84, -0.04, 0.102]], atol=1e-12)
    X_VC = scene.X_VC_nominal
    p_C = (np.vstack([scene.p_VR, p_VI]) - X_VC[:3, 3]) @ X_VC[:3, :3]
    X, Y, Z = p_C.T
    b, f_u, f_v = ZED2.baseline, ZED2.f_u, ZED2.f_v
    uv = np.column_stack([f_u * (X + b / 2) / Z + ZED2.c_u, f_u * (X - b / 2) / Z + ZED2.c_u, f_v * Y / Z + ZED2.c_v])
    depth_doc = np.array([v[0] for v in DOC_MARKERS.values()])
    uv_doc = np.array([v[1] for v in DOC_MARKERS.values()])
    assert_allclose(Z, depth_doc, atol=5e-4)
    assert_allclose(uv, uv_doc, atol=0.05)
    for z, f in zip(Z, uv):
        assert f"| {_fmt(z, 3)} m | ({', '.join(_fmt(x, 1) for x in f)}) |" in doc
    # The analytic maps at q-bar_V and q_T give the same points.
    assert_allclose(points_in_camera_visual(scene.q_V_nominal(), VisualModel.from_scene(scene)), p_C[:3], atol=1e-9)
    assert_allclose(tool_points_in_camera(scene.q_T_target(), ToolModel.from_scene(scene)), p_C[3:], atol=1e-9)
    # 12 mm spheres image at 5.9-7.0 px (eq. 4.60 asks for >= 5 px); all visible to the analytic model.
    assert_allclose([(f_u * 0.012 / Z).min(), (f_u * 0.012 / Z).max()], [5.9, 7.0], atol=0.05)
    assert ZED2.visible(p_C).all()


def _rendered_marker_pixels(scene):
    """Pixels of each marker in VTK label images of both lenses at the nominal poses (with I3)."""
    from pydrake.geometry import (
        ClippingRange,
        DepthRange,
        DepthRenderCamera,
        MakeRenderEngineVtk,
        RenderCameraCore,
        RenderEngineVtkParams,
    )
    from pydrake.math import RigidTransform
    from pydrake.systems.sensors import CameraInfo, RgbdSensor

    builder = DiagramBuilder()
    plant, scene_graph, handles = add_cell(builder, scene, third_marker=True)
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    info = CameraInfo(ZED2.width, ZED2.height, ZED2.f_u, ZED2.f_v, ZED2.c_u, ZED2.c_v)
    camera = DepthRenderCamera(
        RenderCameraCore("vtk", info, ClippingRange(0.05, 20.0), RigidTransform()), DepthRange(0.06, 19.0)
    )
    sensors = {}
    for lens, frame in (("left", handles.camera_left), ("right", handles.camera_right)):
        body_id = plant.GetBodyFrameIdOrThrow(frame.body().index())
        sensors[lens] = builder.AddSystem(RgbdSensor(body_id, RigidTransform(frame.GetFixedPoseInBodyFrame()), camera))
        builder.Connect(scene_graph.get_query_output_port(), sensors[lens].query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    # MultibodyPlant labels each visual geometry with its body index; every marker is its own body.
    markers = {f.name(): int(f.body().index()) for f in handles.tool_markers + handles.reference_markers_frames}
    counts = {}
    for lens, sensor in sensors.items():
        label = sensor.label_image_output_port().Eval(sensor.GetMyContextFromRoot(context)).data[:, :, 0]
        counts[lens] = {name: int((label == index).sum()) for name, index in markers.items()}
    return counts


def test_rendered_tool_markers_are_visible_but_not_on_the_flange_face(scene, dissertation_scene):
    # docs/scene.md, "The tool-marker layout": left-lens pixel counts of a 1920 x 1080 render.
    doc = {  # layout: I1, I2, I3, R1, R2, R3
        "constellation": {"I1": 37, "I2": 32, "I3": 37, "R1": 39, "R2": 30, "R3": 32},
        "dissertation": {"I1": 22, "I2": 20, "I3": 33, "R1": 39, "R2": 30, "R3": 32},
    }
    counts = _rendered_marker_pixels(scene)
    on_axis = _rendered_marker_pixels(dissertation_scene)  # with its optional I3 = (0.04, 0, 0.0635)
    literal = _rendered_marker_pixels(
        replace(dissertation_scene, tool=replace(dissertation_scene.tool, markers=[[0, 0, 0], [0, 0, 0.0635]]))
    )
    for layout, rendered in (("constellation", counts), ("dissertation", on_axis)):
        for name, n in doc[layout].items():
            assert rendered["left"][name] == pytest.approx(n, abs=3), (layout, name)
    # The analytic disc area pi (f_u D / 2 Z)^2 of each tool marker at the nominal poses.
    from vsdrake.maps import ToolModel, tool_points_in_camera

    def disc_areas(sc):
        p_C = tool_points_in_camera(sc.q_T_target(), ToolModel.from_scene(sc))
        return np.pi * (ZED2.f_u * sc.marker_diameter / 2 / p_C[:, 2]) ** 2

    disc, disc_on_axis = disc_areas(scene), disc_areas(dissertation_scene)
    for lens in ("left", "right"):
        assert min(counts[lens][k] for k in ("R1", "R2", "R3")) >= 25
        # The constellation: nothing in front of a marker, every disc rendered whole.
        for k, area in zip(("I1", "I2", "I3"), disc):
            assert 0.9 * area <= counts[lens][k] <= area + 3, (lens, k, counts[lens][k], area)
        # The dissertation's on-axis I1, I2: visible, but the shaft runs through them.
        assert min(on_axis[lens][k] for k in ("I1", "I2", "I3")) >= 15
        for k, area in zip(("I1", "I2"), disc_on_axis):
            assert on_axis[lens][k] < 0.75 * area, (lens, k, on_axis[lens][k], area)
        assert (
            abs(on_axis[lens]["I1"] - on_axis["left"]["I1"]) <= 2
            and abs(on_axis[lens]["I2"] - on_axis["left"]["I2"]) <= 2
        )
        # Section 6.1's literal layout: I1 on the flange face is hidden; its I2 is the dissertation layout's I1 point.
        assert literal[lens]["I1"] == 0
        assert literal[lens]["I2"] == pytest.approx(on_axis[lens]["I1"], abs=2)
