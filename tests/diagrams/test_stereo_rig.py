"""The RgbdSensor stereo rig: ports, sensor poses, the pixel convention of its renders, and the
features="model" / features="rendered" switch."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.geometry import Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from vsdrake.camera import ZED2
from vsdrake.diagrams.scene import add_cell
from vsdrake.diagrams.stereo_rig import (
    LENSES,
    VTK_PRINCIPAL_POINT_SHIFT,
    add_feature_source,
    add_stereo_rig,
    build_stereo_rig,
    camera_info,
    stereo_images,
)
from vsdrake.models.scene import load_scene


@pytest.fixture(scope="module")
def rig():
    diagram = build_stereo_rig(load_scene(), export_label_images=True)
    return diagram, diagram.CreateDefaultContext()


def test_ports_sensors_and_image_size(rig):
    diagram, context = rig
    outputs = [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]
    assert outputs == [
        "camera_robot.state",
        "tool_robot.state",
        "camera_left.rgb_image",
        "camera_left.label_image",
        "camera_right.rgb_image",
        "camera_right.label_image",
    ]
    assert diagram.get_name() == "stereo_rig"
    plant = diagram.GetSubsystemByName("plant")
    for lens in LENSES:
        sensor = diagram.GetSubsystemByName(lens)
        frame = plant.GetFrameByName(lens)
        # The sensor sits on the lens frame with the identity (RgbdSensor and vsdrake share +x right, +y down, +z forward).
        assert sensor.default_parent_frame_id() == plant.GetBodyFrameIdOrThrow(frame.body().index())
        assert_allclose(
            sensor.default_X_PB().GetAsMatrix4(), frame.GetFixedPoseInBodyFrame().GetAsMatrix4(), atol=1e-12
        )
        info = sensor.default_color_render_camera().core().intrinsics()
        assert (info.width(), info.height()) == (1920, 1080)
        assert info.focal_x() == pytest.approx(ZED2.f_u) and info.focal_y() == pytest.approx(ZED2.f_v)
        assert info.center_x() == pytest.approx(ZED2.c_u + 0.5) and info.center_y() == pytest.approx(ZED2.c_v + 0.5)
    left, right = stereo_images(diagram, context)
    assert left.shape == right.shape == (1080, 1920, 3) and left.dtype == np.uint8
    # The lenses are 120 mm apart: the two images differ.
    assert np.abs(left.astype(int) - right.astype(int)).mean() > 1.0


def test_half_resolution_rig():
    cam = ZED2.scaled(960, 540)
    diagram = build_stereo_rig(load_scene(), camera=cam)
    left, right = stereo_images(diagram, diagram.CreateDefaultContext())
    assert left.shape == (540, 960, 3)


def _sphere_centroid(camera, p_C, radius):
    """Render one red sphere at p_C in front of a sensor made with camera_info(camera)."""
    from pydrake.geometry import (
        ClippingRange,
        ColorRenderCamera,
        DepthRange,
        DepthRenderCamera,
        MakeRenderEngineVtk,
        RenderCameraCore,
        RenderEngineVtkParams,
        SceneGraph,
    )
    from pydrake.systems.sensors import RgbdSensor

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    body = plant.AddRigidBody("ball", SpatialInertia.SolidSphereWithMass(1.0, radius))
    plant.RegisterVisualGeometry(body, RigidTransform(), Sphere(radius), "ball", [1.0, 0.0, 0.0, 1.0])
    plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform(p_C))
    plant.Finalize()
    scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams()))
    core = RenderCameraCore("vtk", camera_info(camera), ClippingRange(0.05, 10.0), RigidTransform())
    sensor = builder.AddSystem(
        RgbdSensor(
            SceneGraph.world_frame_id(),
            RigidTransform(),
            ColorRenderCamera(core, False),
            DepthRenderCamera(core, DepthRange(0.06, 9.9)),
        )
    )
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    img = sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(context)).data[..., :3].astype(float)
    coverage = 1.0 - img[..., 1] / img[..., 1].max()  # the green channel comes only from the background
    ys, xs = np.indices(coverage.shape)
    return (coverage * xs).sum() / coverage.sum(), (coverage * ys).sum() / coverage.sum()


@pytest.mark.parametrize("camera", [ZED2, ZED2.scaled(960, 540)], ids=["1920x1080", "960x540"])
def test_rendered_pixels_follow_the_vsdrake_convention(camera):
    # errata V1: with the rig's CameraInfo a sphere on the optical axis renders centred on
    # (c_u, c_v) = (W/2 - 1/2, H/2 - 1/2); with Drake's plain CameraInfo it lands half a pixel off.
    u, v = _sphere_centroid(camera, [0.0, 0.0, 1.0], 0.05)
    assert u == pytest.approx(camera.c_u, abs=0.01) and v == pytest.approx(camera.c_v, abs=0.01)
    # Off axis, a small sphere's image centre is StereoCamera.project of its centre (the sensor
    # plays the left lens: a point at x in the sensor frame is at x - b/2 in C). The tolerance
    # covers the perspective ellipse (its centre lies ~0.03 px outward here) and the VTK sphere
    # mesh; the half-pixel error of errata V1 would be 0.5 px.
    p = np.array([0.25, -0.15, 1.0])
    u, v = _sphere_centroid(camera, p, 0.01)
    expected = camera.project(p - [camera.baseline / 2, 0, 0])
    assert u == pytest.approx(expected[0], abs=0.1) and v == pytest.approx(expected[2], abs=0.1)
    assert VTK_PRINCIPAL_POINT_SHIFT == 0.5


def _feature_diagram(features, markers, scene):
    builder = DiagramBuilder()
    plant, scene_graph, _ = add_cell(builder, scene, time_step=0.0)
    system = add_feature_source(builder, plant, scene_graph, scene, markers=markers, features=features)
    builder.ExportOutput(system.GetOutputPort("image_features"), "image_features")
    builder.ExportOutput(system.GetOutputPort("features_valid"), "features_valid")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return diagram.GetOutputPort("image_features").Eval(context), diagram.GetOutputPort("features_valid").Eval(context)


@pytest.mark.parametrize(
    "markers, layout, n", [("tool", "constellation", 3), ("tool", "dissertation", 2), ("reference", "constellation", 3)]
)
def test_model_and_rendered_features_agree(markers, layout, n):
    # The reference scene (constellation tool markers), and section 6.1's on-axis markers.
    scene = load_scene()
    scene = replace(scene, tool=scene.tool.with_layout(layout))
    f_model, v_model = _feature_diagram("model", markers, scene)
    f_rendered, v_rendered = _feature_diagram("rendered", markers, scene)
    assert f_model.shape == f_rendered.shape == (3 * n,)
    assert_allclose(v_model, np.ones(n))
    assert_allclose(v_rendered, np.ones(n))
    print(f"\n{markers} ({layout}): rendered - model = {np.round(f_rendered - f_model, 3)} px")
    assert_allclose(f_rendered, f_model, atol=0.35)


def test_bad_options_and_reuse():
    scene = load_scene()
    builder = DiagramBuilder()
    plant, scene_graph, handles = add_cell(builder, scene, time_step=0.0)
    with pytest.raises(ValueError, match=r"features must be one of \['model', 'rendered'\]"):
        add_feature_source(builder, plant, scene_graph, scene, features="analytic")
    with pytest.raises(ValueError, match=r"markers must be one of \['reference', 'tool'\]"):
        add_feature_source(builder, plant, scene_graph, scene, markers="bolt")
    with pytest.raises(TypeError, match="camera must be a vsdrake StereoCamera"):
        add_stereo_rig(builder, plant, scene_graph, camera="zed2")
    with pytest.raises(ValueError, match=r"lens_frames must be \(left, right\)"):
        add_stereo_rig(builder, plant, scene_graph, lens_frames=(handles.camera_left,))
    first = add_stereo_rig(builder, plant, scene_graph, export=False)
    assert first.exported == () and scene_graph.HasRenderer("vtk")
    with pytest.raises(ValueError, match="rig.camera differs from camera"):
        add_feature_source(
            builder, plant, scene_graph, scene, features="rendered", rig=first, camera=ZED2.scaled(960, 540)
        )
