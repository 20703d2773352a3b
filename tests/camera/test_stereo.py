"""Stereo projection, triangulation, Jacobian, visibility and their bad-input errors."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.camera import (
    ZED2,
    InvalidDisparityError,
    InvalidPointError,
    PointBehindCameraError,
    StereoCamera,
    marker_depth_limit,
)


def test_zed2_intrinsics_from_table_a3():
    # Eqs. (3.13)-(3.14): f = F N / W = 2.8 mm * 1920 px / 5.23 mm = 1028 px.
    assert ZED2.f_u == pytest.approx(1027.9, abs=0.1)
    assert ZED2.f_v == pytest.approx(1028.6, abs=0.1)
    assert ZED2.baseline == 0.120
    # Eq. (3.175): 86.09 deg horizontal angle of view.
    assert np.rad2deg(ZED2.fov_x) == pytest.approx(86.09, abs=0.01)
    # Vertical: 2 atan(H / 2F) = 2 atan(2.94 / 5.6) = 55.40 deg; Table A.3 prints 55.35 deg
    # (0.05 deg smaller, docs/errata.md).
    assert np.rad2deg(ZED2.fov_y) == pytest.approx(np.rad2deg(2 * np.arctan(2.94 / 5.6)), abs=1e-3)
    assert np.rad2deg(ZED2.fov_y) - 55.35 == pytest.approx(0.05, abs=0.01)
    # Eq. (4.64): Z_max = f_u D_H / N_H = 2.47 m for a 12 mm marker imaged at 5 px.
    assert ZED2.max_depth == pytest.approx(2.467, abs=1e-3)
    assert marker_depth_limit(1028, 0.012, 5) == pytest.approx(2.4672)


def test_projection_convention():
    # A point on the optical axis images at the principal point shifted by +-f b / (2 Z).
    Z = 2.0
    dut = ZED2.project([0.0, 0.0, Z])
    half_disp = ZED2.f_u * ZED2.baseline / (2 * Z)
    assert_allclose(dut, [ZED2.c_u + half_disp, ZED2.c_u - half_disp, ZED2.c_v])
    # Disparity u_l - u_r = f b / Z > 0 (left lens at x = -b/2 sees the point further right).
    assert dut[0] - dut[1] == pytest.approx(ZED2.f_u * ZED2.baseline / Z)
    # Each lens is an ordinary pinhole camera translated by -+b/2.
    p = np.array([0.3, -0.2, 1.7])
    u_left = ZED2.f_u * (p[0] + 0.06) / p[2] + ZED2.c_u
    u_right = ZED2.f_u * (p[0] - 0.06) / p[2] + ZED2.c_u
    assert_allclose(ZED2.project(p)[:2], [u_left, u_right])


def test_triangulate_inverts_project_batch():
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-1, 1, 1000), rng.uniform(-0.5, 0.5, 1000), rng.uniform(0.5, 5, 1000)])
    assert_allclose(ZED2.triangulate(ZED2.project(p)), p, atol=1e-12)
    f = ZED2.project(p.reshape(10, 100, 3))
    assert f.shape == (10, 100, 3)


def test_projection_jacobian_matches_finite_differences():
    p = np.array([0.2, -0.1, 1.5])
    eps = 1e-7
    Jn = np.column_stack([(ZED2.project(p + eps * e) - ZED2.project(p - eps * e)) / (2 * eps) for e in np.eye(3)])
    assert_allclose(ZED2.projection_jacobian(p), Jn, rtol=1e-6, atol=1e-6)


def test_scaled_resolution_keeps_angles():
    dut = ZED2.scaled(960, 540)
    assert dut.f_u == pytest.approx(ZED2.f_u / 2)
    assert dut.c_u == pytest.approx(479.5)
    p = np.array([0.3, 0.2, 2.0])
    # Same ray: pixel coordinates scale about the pixel-corner origin.
    assert_allclose((dut.project(p) + 0.5) * 2, ZED2.project(p) + 0.5, atol=1e-9)


def test_visible():
    pts = np.array(
        [
            [0.0, 0.0, 1.0],  # in view
            [0.0, 0.0, 0.3],  # closer than the 0.5 m focus limit
            [0.0, 0.0, 3.0],  # beyond Z_max = 2.47 m
            [0.0, 0.0, -1.0],  # behind
            [2.0, 0.0, 1.0],  # outside the image
        ]
    )
    assert ZED2.visible(pts).tolist() == [True, False, False, False, False]


def test_zero_and_negative_disparity_raise():
    with pytest.raises(InvalidDisparityError, match="disparity u_l - u_r = 0 px"):
        ZED2.triangulate([500.0, 500.0, 300.0])
    with pytest.raises(InvalidDisparityError, match="u_l - u_r > 0"):
        ZED2.triangulate([[500.0, 510.0, 300.0]])


def test_point_behind_camera_raises():
    with pytest.raises(PointBehindCameraError, match="behind the camera"):
        ZED2.project([0.1, 0.0, -0.5])
    assert np.all(np.isnan(ZED2.project([0.1, 0.0, -0.5], allow_behind=True)))


@pytest.mark.parametrize("bad", [np.zeros(2), np.array([0.0, np.nan, 1.0])])
def test_bad_points(bad):
    with pytest.raises(InvalidPointError):
        ZED2.project(bad)


def test_bad_camera_parameters():
    with pytest.raises(ValueError, match="baseline must be a finite positive"):
        StereoCamera(baseline=0.0)
    with pytest.raises(ValueError, match="max_depth"):
        StereoCamera(min_depth=3.0)
