"""The reference-tied tool target (issue 11, item 3): the camera pose from R1..R3, and the target through it.

Independent checks: the true camera's own projection (ToolModel with the mount error applied) and the
rotation/translation of the mount error itself.
"""

from dataclasses import replace

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.config import ConfigError
from vsdrake.maps.mimo import FeatureError, ToolModel, VisualModel, camera_pose_from_features, h_map, psi
from vsdrake.maps.references import (
    MountErrorError,
    camera_pose_from_references,
    mount_error_transform,
    reference_tied_features,
    target_markers_in_base,
)
from vsdrake.models.scene import load_scene

MOUNT = [2.0, 0.0, 0.0, 0.0, 0.2, 0.0]


@pytest.fixture(scope="module")
def cell():
    scene = load_scene()
    return scene, scene.q_V_nominal(), scene.q_T_target()


def test_mount_error_transform_is_the_stated_rigid_motion():
    E = mount_error_transform([1.0, -2.0, 3.0, 0.0, 0.0, 0.3])
    assert np.allclose(E[:3, 3], [0.001, -0.002, 0.003], atol=1e-15)
    angle = np.degrees(np.arccos((np.trace(E[:3, :3]) - 1) / 2))
    assert angle == pytest.approx(0.3, abs=1e-9)  # arccos near 1 loses digits
    assert np.allclose(E[:3, :3] @ E[:3, :3].T, np.eye(3), atol=1e-15)
    assert np.array_equal(mount_error_transform(None), np.eye(4))
    for bad in ([1, 2, 3], [0, 0, 0, 0, 0, np.nan], "2 mm"):
        with pytest.raises(MountErrorError, match=r"6 finite numbers \[dx, dy, dz \(mm\), rx, ry, rz \(deg\)\]"):
            mount_error_transform(bad)
    assert issubclass(MountErrorError, ConfigError)


def test_reference_tied_target_is_the_true_cameras_target(cell):
    scene, q_V, q_T = cell
    E = mount_error_transform(MOUNT)
    visual = VisualModel.from_scene(scene)
    true_visual = replace(visual, X_EC=visual.X_EC @ E)
    tool = ToolModel.from_scene(scene, q_V=q_V)
    true_tool = replace(tool, X_VC=tool.X_VC @ E)
    p_I = target_markers_in_base(scene.X_VT @ scene.X_TTe_target, tool.markers)
    f, X_VC, rms = reference_tied_features(psi(q_V, true_visual), scene.p_VR, p_I, ZED2)
    assert rms < 1e-9
    assert np.abs(X_VC - true_tool.X_VC).max() < 1e-9
    assert np.abs(f - h_map(q_T, true_tool)).max() < 1e-8
    # ... and the model's own target is 4.7 px off the true camera's: 0.2 deg at ~1.3 px per mrad
    assert np.abs(h_map(q_T, tool) - h_map(q_T, true_tool)).max() == pytest.approx(4.7, abs=0.1)


def test_image_residual_refinement_beats_triangulation_under_noise(cell):
    """With 0.05 px of pixel noise the ML pose (image residuals) puts the target closer than Kabsch alone."""
    scene, q_V, q_T = cell
    visual = VisualModel.from_scene(scene)
    tool = ToolModel.from_scene(scene, q_V=q_V)
    p_I = target_markers_in_base(scene.X_VT @ scene.X_TTe_target, tool.markers)
    exact = h_map(q_T, tool)
    rng = np.random.default_rng(7)
    err_ml, err_kabsch = [], []
    for _ in range(100):
        f_R = psi(q_V, visual) + rng.normal(0, 0.05, 9)
        f, _, _ = reference_tied_features(f_R, scene.p_VR, p_I, ZED2)
        X0, _ = camera_pose_from_features(f_R, visual)
        f0 = ZED2.project((p_I - X0[:3, 3]) @ X0[:3, :3]).ravel()
        err_ml.append(np.sqrt(np.mean((f - exact) ** 2)))
        err_kabsch.append(np.sqrt(np.mean((f0 - exact) ** 2)))
    assert np.mean(err_ml) < 0.5 * np.mean(err_kabsch)


def test_missing_reference_marker_is_an_error(cell):
    scene, q_V, _ = cell
    f = psi(q_V, VisualModel.from_scene(scene))
    f[4] = np.nan
    with pytest.raises(FeatureError, match="expected 9 finite reference features"):
        camera_pose_from_references(f, scene.p_VR, ZED2)
