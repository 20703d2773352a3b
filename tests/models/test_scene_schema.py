"""The reference scene: chapter-4 geometry, reachability, visibility, and YAML validation."""

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.config import ConfigError
from vsdrake.kinematics import IRB4600, fk_residual
from vsdrake.maps import ToolModel, VisualModel, points_in_camera_visual, tool_points_in_camera
from vsdrake.models.scene import Scene, load_scene

P = IRB4600
PC, PJ_TOOL, PJ_CAMERA = 0.017, 0.127, 0.034


def test_chapter_4_workspace_radii():
    # Eqs. (4.51)-(4.52) evaluated with Table A.1: 1.724 and 1.614 m; the text prints 1.716
    # and 1.606 (about 8 mm smaller, docs/errata.md).
    r_V = P.L2 + P.forearm - P.Lt - PC
    r_T = P.L2 + P.forearm - P.Lt - PJ_TOOL
    assert r_V == pytest.approx(1.724, abs=5e-4)
    assert r_T == pytest.approx(1.614, abs=5e-4)
    assert r_V - 1.716 == pytest.approx(0.008, abs=1e-3)
    # Eqs. (4.53)-(4.54) with the printed radii: 16.77 and 17.95 deg.
    assert np.rad2deg(np.arcsin(P.L1 / 1.716)) == pytest.approx(16.77, abs=0.01)
    assert np.rad2deg(np.arcsin(P.L1 / 1.606)) == pytest.approx(17.95, abs=0.01)
    # Eq. (4.56): r_Tr = 2.138 m; eq. (4.57) with the printed r_Vr = 2.044: L_VT >= 4.182 m.
    r_Tr = P.L2 + P.forearm + P.Lt + PJ_TOOL
    assert r_Tr == pytest.approx(2.138, abs=5e-4)
    assert 2.044 + r_Tr == pytest.approx(4.182, abs=5e-4)
    # Eq. (4.70) bounds from the printed radii: 2.829 <= L_M < 2.925 m.
    alpha = np.deg2rad(86.09)
    d = 0.06 / np.tan(alpha / 2)
    assert d == pytest.approx(0.064, abs=5e-4)  # eq. (4.59)
    theta2 = np.arcsin(P.L1 / 1.606)
    L_M_low = P.a1 + 4.182 - 1.606 * np.cos(theta2)
    L_M_high = 1.716 / np.cos(alpha / 2) + (P.L1 - d) * np.tan(alpha / 2) + P.a1
    assert L_M_low == pytest.approx(2.829, abs=1e-3)
    assert L_M_high == pytest.approx(2.925, abs=1e-3)


def test_reference_scene_satisfies_chapter_4():
    s = load_scene()
    # Chapter 4's L_VT is between the shoulders (sphere centres), eq. 3.145's between the bases
    # (docs/errata.md G6): for robots facing each other shoulders = bases - 2 a1.
    shoulder_distance = s.L_VT - 2 * P.a1
    assert abs(s.tool_robot_yaw_deg) == 180.0
    assert shoulder_distance >= 4.182  # eq. (4.57)
    L_M = s.bolt[0]
    theta2 = np.arcsin(P.L1 / 1.606)
    assert P.a1 + shoulder_distance - 1.606 * np.cos(theta2) <= L_M < 2.925  # eqs. (4.58), (4.70)
    # Camera centre inside the sphere (eq. 4.77) and the detectable cone (eq. 4.78).
    C = np.asarray(s.camera.position)
    r_V = P.L2 + P.forearm - P.Lt - PC
    assert (C[0] - P.a1) ** 2 + C[1] ** 2 + (C[2] - P.L1) ** 2 <= r_V**2
    ta, tb = np.tan(ZED2.fov_x / 2), np.tan(ZED2.fov_y / 2)
    d = (ZED2.baseline / 2) / ta
    assert (C[0] - L_M) ** 2 / ta**2 + C[1] ** 2 / tb**2 <= (C[2] - d) ** 2


def test_reference_scene_is_reachable_and_visible():
    s = load_scene()
    q_V, q_T = s.q_V_nominal(), s.q_T_target()
    assert fk_residual(q_V, s.X_VE_camera_nominal) < 1e-9
    assert fk_residual(q_T, s.X_TTe_target) < 1e-9
    # Every marker that must be seen is in view, 0.5 m .. Z_max from the camera.
    assert ZED2.visible(points_in_camera_visual(q_V, VisualModel.from_scene(s))).all()
    assert ZED2.visible(tool_points_in_camera(q_T, ToolModel.from_scene(s))).all()
    # Joint 1 of the tool robot is mid-range, not at its +-180 deg limit (eq. 3.145 with yaw 0).
    assert abs(np.rad2deg(q_T[0])) < 90


def test_unknown_key_lists_valid_names(tmp_path):
    f = tmp_path / "scene.yaml"
    f.write_text("L_VT: 4.2\nL_VTT: 1\n")
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['L_VTT'\]; valid keys are .*'L_VT'"):
        load_scene(f)


@pytest.mark.parametrize(
    "text, match",
    [
        ("L_VT: -1\n", "L_VT must be > 0"),
        ("L_VT: four\n", "L_VT: expected a number"),
        ("reference_markers: [[0, 0, 0], [1, 0, 0]]\n", "exactly three points"),
        ("reference_markers: [[0, 0, 0], [1, 0, 0], [2, 0, 0]]\n", "collinear"),
        ("camera: {position: [1, 2]}\n", "camera.position must be three finite numbers"),
        ("tool: {markers: [[0, 0, 0]]}\n", "exactly two points"),
        ("tool: {target_rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}\n", "proper rotation"),
        ("camera: {zoom: 2}\n", r"camera: unknown key\(s\) \['zoom'\]"),
    ],
)
def test_bad_scene_values(tmp_path, text, match):
    f = tmp_path / "scene.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_scene(f)


def test_missing_file():
    with pytest.raises(ConfigError, match="no such file"):
        load_scene("/nonexistent/scene.yaml")


def test_defaults_equal_shipped_file():
    assert load_scene() == Scene()
