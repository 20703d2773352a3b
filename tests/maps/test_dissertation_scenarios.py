"""The printed chapter-7 visual scenarios, evaluated literally with the analytic models (ERRATA)."""

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.maps import VisualModel, points_in_camera_visual
from vsdrake.models.scene import translation

# Section 7.2.1: the three "virtual points" in the visual system's inertial frame.
P_VR_CH7 = np.array([[-0.5, 0.0, 0.0], [0.0, 0.0, 0.5], [2.0, -2.0, 0.0]])
TABLE_7_2 = {
    "scenario 1 initial": [0, 0, 0, 0, 0, 0],
    "scenario 1 final": [0.48, 2.21, 2.05, -82.68, 9.46, 77.47],
    "scenario 2 initial": [42.40, 21.20, 4.58, -2.86, 66.46, -42.40],
    "scenario 2 final": [45, 18.59, 4.35, 0, 67.06, -45],
}


@pytest.mark.parametrize("name", list(TABLE_7_2))
@pytest.mark.parametrize("L_CE", [0.0, 0.017])
def test_table_7_2_reference_points_are_never_visible(name, L_CE):
    # At every printed camera pose each reference point is behind the camera or hundreds of
    # pixels outside a 1920 x 1080 image: the dissertation's simulation never rendered one.
    model = VisualModel(p_VR=P_VR_CH7, X_EC=translation([0, 0, L_CE]))
    p_C = points_in_camera_visual(np.deg2rad(TABLE_7_2[name]), model)
    assert not ZED2.visible(p_C).any()
    f = ZED2.project(p_C, allow_behind=True)
    behind = p_C[:, 2] <= 0
    outside_px = np.maximum.reduce(
        [np.abs(f[:, :2] - ZED2.c_u).max(axis=1) - ZED2.width / 2, np.abs(f[:, 2] - ZED2.c_v) - ZED2.height / 2]
    )
    assert np.all(behind | (outside_px > 100))
