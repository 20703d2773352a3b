"""Section 4.3: operational-space geometry and the realistic node set."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.kinematics import JOINT_LIMITS, forward_kinematics
from vsdrake.search.space import (
    R_VC_DOWN,
    EmptyOperationalSpaceError,
    build_operational_space,
    geometry,
    in_ideal_space,
    x_range,
    y_range,
    z_range,
)


def test_formula_radii_differ_from_printed_by_8_mm():
    g = geometry()
    # eqs. 4.51/4.52 with Table A.1: the text prints 1.716 / 1.606 m
    assert_allclose(g.r_V, 1.7238, atol=1e-4)
    assert_allclose(g.r_T, 1.6138, atol=1e-4)
    assert_allclose(g.r_V - 1.716, 0.0078, atol=1e-4)
    assert_allclose(g.r_Vr, 2.0448, atol=1e-4)  # eq. 4.55: 2.044 printed
    assert_allclose(g.r_Tr, 2.1378, atol=1e-4)  # eq. 4.56: 2.138 printed
    assert_allclose(g.L_VT_min, 4.1826, atol=1e-4)  # eq. 4.57: 4.182
    assert_allclose(g.d, 0.0642, atol=1e-4)  # eq. 4.59: 0.064
    assert_allclose(g.Z_max, 2.467, atol=1e-3)  # eq. 4.64: 2.47
    assert_allclose(g.tan_a, 0.934, atol=1e-3)
    assert_allclose(g.tan_b, 0.525, atol=1e-3)  # printed 0.524 (beta = 55.35 deg; sensor formula 55.40)
    # angles with the formula radii
    assert_allclose(math.degrees(g.theta1), 16.69, atol=0.01)
    assert_allclose(math.degrees(g.theta2), 17.86, atol=0.01)


def test_printed_radii_reproduce_the_printed_numbers():
    g = geometry(2.829, r_V=1.716, r_T=1.606, L_VT=4.182)
    assert_allclose(math.degrees(g.theta1), 16.77, atol=0.01)  # eq. 4.53
    assert_allclose(math.degrees(g.theta2), 17.95, atol=0.01)  # eq. 4.54
    assert_allclose(g.L_M_min, 2.829, atol=1e-3)  # eq. 4.58
    assert_allclose(g.L_M_max, 2.925, atol=1e-3)  # eq. 4.70
    zlo, zhi = z_range(g)  # eq. 4.76: (1.265, 1.972) from 1.872 Z^2 - 6.061 Z + 4.670 = 0
    assert_allclose([zlo, zhi], [1.265, 1.972], atol=3e-3)
    assert_allclose(np.roots([1.872, -6.061, 4.670])[::-1], [zlo, zhi], atol=3e-3)


def test_formula_geometry_bounds():
    g = geometry(2.87, L_VT=4.2)
    assert_allclose(g.L_M_min, 2.8216 + 4.2 - 4.1826, atol=1e-3)
    assert_allclose(g.L_M_max, 2.936, atol=1e-3)  # 11 mm beyond the printed 2.925 (r_V + 7.8 mm)
    zlo, zhi = z_range(g)
    assert_allclose([zlo, zhi], [1.3428, 1.9346], atol=1e-4)
    assert zhi < g.Z_max  # the depth limit of eq. 4.64 is inactive


def test_slice_bounds_contain_every_ideal_node(space):
    g = space.geometry
    P = space.ideal_nodes
    assert in_ideal_space(g, P).all()
    zlo, zhi = z_range(g)
    assert (P[:, 2] >= zlo - 1e-9).all() and (P[:, 2] <= zhi + 1e-9).all()
    ymax = y_range(g, P[:, 2])
    assert (np.abs(P[:, 1]) <= ymax + 1e-3).all()
    xmin, xmax = x_range(g, P[:, 2], P[:, 1])
    assert (P[:, 0] >= xmin - 1e-9).all() and (P[:, 0] <= xmax + 1e-9).all()


def test_node_counts(space):
    # resolution 25 mm, L_M = 2.87 m (the reference scene's bolt)
    assert space.counts == {"ideal": 419, "realistic": 401, "removed_by_joint_limits": 18}
    assert build_operational_space(resolution=0.05).counts["realistic"] == 51


def test_every_realistic_node_has_a_valid_ik(space):
    X = forward_kinematics(space.q)
    assert_allclose(X, space.X_VE, atol=1e-9)
    lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
    assert ((space.q >= lo - 1e-9) & (space.q <= hi + 1e-9)).all()
    # camera looking down, baseline along +X: ee rotation = R_VC_DOWN, camera 17 mm below the ee
    assert_allclose(X[:, :3, :3], np.broadcast_to(R_VC_DOWN, X[:, :3, :3].shape), atol=1e-9)
    assert_allclose(X[:, :3, 3] - [0, 0, 0.017], space.nodes, atol=1e-9)


def test_marker_too_far_gives_an_empty_space():
    with pytest.raises(EmptyOperationalSpaceError, match="marker too far"):
        build_operational_space(geometry(3.0))
    with pytest.raises(ValueError, match="resolution"):
        build_operational_space(resolution=0.0)
