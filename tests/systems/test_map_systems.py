"""The map LeafSystems: ports, values and validity flags against the pure functions."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.maps import ToolModel, VisualModel, h_map, psi
from vsdrake.models.scene import load_scene
from vsdrake.systems import CameraAndToolMap, CameraOnRobotMap

SCENE = load_scene()


def test_camera_on_robot_map_system():
    model = VisualModel.from_scene(SCENE)
    dut = CameraOnRobotMap(model)
    context = dut.CreateDefaultContext()
    q = SCENE.q_V_nominal()
    dut.GetInputPort("q").FixValue(context, q)
    assert_allclose(dut.GetOutputPort("image_features").Eval(context), psi(q, model), atol=1e-12)
    assert_allclose(dut.GetOutputPort("features_valid").Eval(context), [1, 1, 1])
    # Turn the camera away (joint 1 by 90 deg): every reference marker leaves the view.
    q_away = q + np.deg2rad([90, 0, 0, 0, 0, 0])
    dut.GetInputPort("q").FixValue(context, q_away)
    assert_allclose(dut.GetOutputPort("features_valid").Eval(context), [0, 0, 0])


@pytest.mark.parametrize("layout, n", [("constellation", 3), ("dissertation", 2)])
def test_camera_and_tool_map_system(layout, n):
    # The reference scene's three tool markers, and section 6.1's two (scene.TOOL_LAYOUTS).
    scene = replace(SCENE, tool=SCENE.tool.with_layout(layout))
    model = ToolModel.from_scene(scene)
    dut = CameraAndToolMap(model)
    context = dut.CreateDefaultContext()
    q = scene.q_T_target()
    dut.GetInputPort("q").FixValue(context, q)
    assert dut.GetOutputPort("image_features").size() == 3 * n
    assert_allclose(dut.GetOutputPort("image_features").Eval(context), h_map(q, model), atol=1e-12)
    assert_allclose(dut.GetOutputPort("features_valid").Eval(context), np.ones(n))
    # Home pose of the tool robot (q = 0): the tool points away from the camera, out of view.
    dut.GetInputPort("q").FixValue(context, np.zeros(6))
    valid = dut.GetOutputPort("features_valid").Eval(context)
    assert valid.tolist() == [0] * n
