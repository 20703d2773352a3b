"""The vision LeafSystems: ImageNoise, ImageAverager, FeaturesFromImages (ports, values, flags)."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource
from pydrake.systems.sensors import ImageRgba8U

from vsdrake.camera import ZED2
from vsdrake.maps import ToolModel, VisualModel, h_map, psi
from vsdrake.models.scene import load_scene
from vsdrake.systems import CameraAndToolMap, CameraOnRobotMap
from vsdrake.systems.vision import FeaturesFromImages, ImageAverager, ImageNoise
from vsdrake.vision import TOOL_MARKERS, NoiseField

SMALL = ZED2.scaled(192, 108)
SCENE = load_scene()


def rgba(array):
    img = ImageRgba8U(array.shape[1], array.shape[0])
    img.mutable_data[:, :, :3] = array
    img.mutable_data[:, :, 3] = 255
    return img


def draw_disc(img, u, v, r, colour, ss=8):
    offs = (np.arange(ss) + 0.5) / ss - 0.5
    ys, xs = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    cover = sum(((xs + dx - u) ** 2 + (ys + dy - v) ** 2 <= r * r) for dy in offs for dx in offs) / ss**2
    img[:] = np.rint(img * (1 - cover[..., None]) + np.asarray(colour) * cover[..., None]).astype(np.uint8)


def test_image_noise_system():
    field = NoiseField(base_sigma=10.0, wells=[{"center": (1.0, 0.0, 1.0), "depth": 6.0, "width": 0.2}])
    dut = ImageNoise(field, SMALL, seed=5)
    context = dut.CreateDefaultContext()
    flat = np.full((SMALL.height, SMALL.width, 3), 100, np.uint8)
    dut.GetInputPort("rgb_image").FixValue(context, rgba(flat))
    # camera_position not connected: the default position (origin, far from the well).
    assert dut.GetOutputPort("noise_sigma").Eval(context)[0] == pytest.approx(field.sigma([0, 0, 0]))
    dut.GetInputPort("camera_position").FixValue(context, [1.0, 0.0, 1.0])
    assert dut.GetOutputPort("noise_sigma").Eval(context)[0] == pytest.approx(4.0)
    a = dut.GetOutputPort("rgb_image").Eval(context).data.copy()
    assert a[..., 3].min() == 255
    assert (a[..., :3].astype(float) - 100).std() == pytest.approx(np.sqrt(16 + 1 / 12), rel=0.05)
    # Deterministic for a seed and time; a new time is a new frame; another seed another realisation.
    assert np.array_equal(dut.GetOutputPort("rgb_image").Eval(context).data, a)
    context.SetTime(0.1)
    b = dut.GetOutputPort("rgb_image").Eval(context).data.copy()
    assert not np.array_equal(a, b)
    other = ImageNoise(field, SMALL, seed=6)
    c2 = other.CreateDefaultContext()
    other.GetInputPort("rgb_image").FixValue(c2, rgba(flat))
    other.GetInputPort("camera_position").FixValue(c2, [1.0, 0.0, 1.0])
    assert not np.array_equal(other.GetOutputPort("rgb_image").Eval(c2).data, a)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        ImageNoise(1.0, SMALL, seed=-1)


def _averaging_diagram(n, sigma=8.0):
    builder = DiagramBuilder()
    truth = np.tile(np.linspace(30, 220, SMALL.width).astype(np.uint8)[None, :, None], (SMALL.height, 1, 3))
    source = builder.AddSystem(ConstantValueSource(AbstractValue.Make(rgba(truth))))  # a camera held still
    noise = builder.AddSystem(ImageNoise(sigma, SMALL, seed=1))
    dut = builder.AddSystem(ImageAverager(n, 0.05, SMALL))
    builder.Connect(source.get_output_port(), noise.GetInputPort("rgb_image"))
    builder.Connect(noise.GetOutputPort("rgb_image"), dut.GetInputPort("rgb_image"))
    return builder.Build(), dut, truth.astype(float)


def test_image_averager_residual_falls_as_one_over_sqrt_n():
    sigma = 8.0
    measured = {}
    for n in (1, 4, 16):
        diagram, dut, truth = _averaging_diagram(n, sigma)
        simulator = Simulator(diagram)
        simulator.AdvanceTo(0.05 * (n - 1) + 0.01)  # frames at t = 0, 0.05, ...: exactly N taken
        context = dut.GetMyContextFromRoot(simulator.get_context())
        assert dut.GetOutputPort("frames_averaged").Eval(context)[0] == n
        out = dut.GetOutputPort("rgb_image").Eval(context).data[..., :3].astype(float)
        measured[n] = float((out - truth).std())
    print("\nImageAverager residual sigma:", measured)
    for n, s in measured.items():
        # eq. (1.5) plus the 8-bit rounding of the noisy frames (1/12 each) and of the output (1/12).
        assert s == pytest.approx(np.sqrt((sigma**2 + 1 / 12) / n + 1 / 12), rel=0.05)


def test_image_averager_shows_the_running_mean_first_and_validates():
    diagram, dut, truth = _averaging_diagram(4)
    context = diagram.CreateDefaultContext()
    assert dut.GetOutputPort("frames_averaged").Eval(dut.GetMyContextFromRoot(context))[0] == 0
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.06)  # two frames of four
    assert dut.GetOutputPort("frames_averaged").Eval(dut.GetMyContextFromRoot(simulator.get_context()))[0] == 2
    with pytest.raises(ValueError, match="num_frames must be an integer >= 1"):
        ImageAverager(0, 0.1, SMALL)
    with pytest.raises(ValueError, match="period must be > 0 s"):
        ImageAverager(2, 0.0, SMALL)


def _tool_images(features, camera):
    left = np.full((camera.height, camera.width, 3), 150, np.uint8)
    right = left.copy()
    r = camera.f_u * SCENE.marker_diameter / 2 / 1.9
    for ul, ur, v in np.asarray(features).reshape(-1, 3):
        draw_disc(left, ul, v, r, (0, 220, 0))
        draw_disc(right, ur, v, r, (0, 220, 0))
    return rgba(left), rgba(right)


@pytest.mark.parametrize("layout, n", [("constellation", 3), ("dissertation", 2)])
def test_features_from_images_has_the_map_system_ports_and_values(layout, n):
    # The reference scene's three tool markers, and section 6.1's two (scene.TOOL_LAYOUTS).
    scene = replace(SCENE, tool=SCENE.tool.with_layout(layout))
    cam = ZED2.scaled(960, 540)  # markers ~3 px across
    dut = FeaturesFromImages.for_tool(scene, cam)
    model_system = CameraAndToolMap(ToolModel.from_scene(scene, camera=cam))
    for name in ("image_features", "features_valid"):
        assert dut.GetOutputPort(name).size() == model_system.GetOutputPort(name).size()
    assert dut.GetOutputPort("image_features").size() == 3 * n
    assert [dut.get_input_port(i).get_name() for i in range(dut.num_input_ports())] == [
        "left_rgb_image",
        "right_rgb_image",
        "predicted_features",
        "left_full_rgb_image",  # optional: the full frames behind windowed renders (WindowedStereoRender)
        "right_full_rgb_image",
    ]
    assert dut.markers == TOOL_MARKERS[:n]
    truth = h_map(scene.q_T_target(), ToolModel.from_scene(scene, camera=cam))
    context = dut.CreateDefaultContext()
    left, right = _tool_images(truth + [2.0, 2.0, -1.0] * n, cam)  # the tool moved a little
    dut.GetInputPort("left_rgb_image").FixValue(context, left)
    dut.GetInputPort("right_rgb_image").FixValue(context, right)
    assert_allclose(dut.GetOutputPort("image_features").Eval(context), truth + [2.0, 2.0, -1.0] * n, atol=0.15)
    assert_allclose(dut.GetOutputPort("features_valid").Eval(context), np.ones(n))
    # A prediction with I2 unknown: I2 is not reported (NaN, valid 0).
    pred = truth.copy()
    pred[3:6] = np.nan
    dut.GetInputPort("predicted_features").FixValue(context, pred)
    expected_valid = np.ones(n)
    expected_valid[1] = 0
    assert_allclose(dut.GetOutputPort("features_valid").Eval(context), expected_valid)
    features = dut.GetOutputPort("image_features").Eval(context)
    assert np.all(np.isnan(features[3:6])) and np.all(np.isfinite(np.delete(features, np.s_[3:6])))


def test_features_from_images_flags_missing_markers_and_bad_images():
    cam = ZED2.scaled(480, 270)
    dut = FeaturesFromImages.for_reference(SCENE, cam, roi=True)
    assert (
        dut.GetOutputPort("image_features").size()
        == CameraOnRobotMap(VisualModel.from_scene(SCENE)).GetOutputPort("image_features").size()
    )
    context = dut.CreateDefaultContext()
    empty = rgba(np.full((cam.height, cam.width, 3), 150, np.uint8))
    dut.GetInputPort("left_rgb_image").FixValue(context, empty)
    dut.GetInputPort("right_rgb_image").FixValue(context, empty)
    assert_allclose(dut.GetOutputPort("features_valid").Eval(context), [0, 0, 0])
    assert np.all(np.isnan(dut.GetOutputPort("image_features").Eval(context)))
    wrong = FeaturesFromImages.for_reference(SCENE, ZED2)  # expects 1920 x 1080
    c2 = wrong.CreateDefaultContext()
    wrong.GetInputPort("left_rgb_image").FixValue(c2, empty)
    wrong.GetInputPort("right_rgb_image").FixValue(c2, empty)
    with pytest.raises(ValueError, match="image is 480 x 270 but the camera is 1920 x 1080"):
        wrong.GetOutputPort("image_features").Eval(c2)
    with pytest.raises(ValueError, match="nominal_features must have 9 entries"):
        FeaturesFromImages(FeaturesFromImages.for_reference(SCENE, cam).markers, np.zeros(6), cam)
    truth = psi(SCENE.q_V_nominal(), VisualModel.from_scene(SCENE, camera=cam))
    assert truth.shape == (9,)
