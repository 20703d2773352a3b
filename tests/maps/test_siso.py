"""SISO maps of section 3.7 and the corrected inverse of eq. (3.187)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.maps import (
    SisoDomainError,
    siso_bearing,
    siso_camera_and_tool,
    siso_camera_and_tool_derivative,
    siso_camera_and_tool_inverse,
    siso_camera_on_robot,
    siso_camera_on_robot_derivative,
    siso_camera_on_robot_inverse,
    siso_in_view,
)

F, L_VT, L_T = 2.8, 4.2, 0.135  # section 5.4 (mm for F; m for lengths)


def test_camera_on_robot_round_trip_and_derivative():
    phi = np.deg2rad(20)
    q = np.deg2rad(np.linspace(-40, 20, 61))
    v = siso_camera_on_robot(q, phi, F)
    assert_allclose(siso_camera_on_robot_inverse(v, phi, F), q, atol=1e-12)
    eps = 1e-7
    fd = (siso_camera_on_robot(q + eps, phi, F) - siso_camera_on_robot(q - eps, phi, F)) / (2 * eps)
    assert_allclose(siso_camera_on_robot_derivative(q, phi, F), fd, rtol=1e-6)


def test_camera_and_tool_matches_geometry():
    # Eq. (3.184) computed directly: point at (Y, Z) in the camera frame.
    qV, qT = np.deg2rad(-5), np.deg2rad(70)
    Y = (-np.sin(qV) * np.cos(qT) + np.cos(qV) * np.sin(qT)) * L_T + L_VT * np.sin(qV)
    Z = (-np.cos(qV) * np.cos(qT) - np.sin(qV) * np.sin(qT)) * L_T + L_VT * np.cos(qV)
    assert siso_camera_and_tool(qT, qV, L_VT, L_T, F) == pytest.approx(F * Y / Z, rel=1e-12)


def test_corrected_inverse_round_trip():
    qV = np.deg2rad(-5)
    q = np.deg2rad(np.linspace(-80, 80, 161))
    v = siso_camera_and_tool(q, qV, L_VT, L_T, F)
    assert_allclose(siso_camera_and_tool_inverse(v, qV, L_VT, L_T, F), q, atol=1e-10)


def test_camera_and_tool_derivative():
    qV = np.deg2rad(-65)
    q = np.deg2rad(np.linspace(0, 150, 31))
    eps = 1e-7
    fd = (siso_camera_and_tool(q + eps, qV, L_VT, L_T, F) - siso_camera_and_tool(q - eps, qV, L_VT, L_T, F)) / (2 * eps)
    assert_allclose(siso_camera_and_tool_derivative(q, qV, L_VT, L_T, F), fd, rtol=1e-5, atol=1e-9)


def test_section_5_5_view_claims_do_not_follow_from_eq_3_187():
    # ERRATA: with L_VT = 4.2, L_t = 0.135 and alpha = 120 deg, I1's bearing spans only
    # -66.8..-63.2 deg at q_V = -65 deg (never in view) and -6.8..-3.2 deg at q_V = -5 deg (always).
    q = np.deg2rad(np.linspace(-180, 180, 3601))
    alpha = np.deg2rad(120)
    b65 = np.rad2deg(siso_bearing(q, np.deg2rad(-65), L_VT, L_T))
    assert b65.min() == pytest.approx(-66.84, abs=0.01) and b65.max() == pytest.approx(-63.16, abs=0.01)
    assert not siso_in_view(np.deg2rad(b65), alpha).any()
    b5 = siso_bearing(q, np.deg2rad(-5), L_VT, L_T)
    assert siso_in_view(b5, alpha).all()


def test_inverse_domain_error():
    with pytest.raises(SisoDomainError, match=r"\|sin sigma\| <= L_t/L_VT"):
        siso_camera_and_tool_inverse(2.0, 0.0, L_VT, L_T, F)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan])
def test_bad_focal_length(bad):
    with pytest.raises(ValueError, match="F must be a finite positive"):
        siso_camera_on_robot(0.1, 0.2, bad)


def test_bad_alpha():
    with pytest.raises(ValueError, match="alpha"):
        siso_in_view(0.1, 4.0)
