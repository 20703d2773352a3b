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


def test_eqs_4_61_4_62_and_4_65_against_independent_computations():
    """Eq. 4.61 n = 367 px/mm, eq. 4.62 d_H >= 0.0136 mm, eq. 4.65 Z_C{max} = L1 + r_V = 2.211 m <= Z_max."""
    from vsdrake.camera import ZED2
    from vsdrake.kinematics import UnreachablePoseError, inverse_kinematics
    from vsdrake.search.space import camera_poses

    # eq. 4.61: Table A.3's 1920 px over the 5.23 mm sensor width (the height gives 1080 / 2.94 = 367.3;
    # the text's "1082" would give 368.0)
    n = 1920 / 5.23
    assert_allclose(n, 367, atol=0.5)
    assert_allclose(1080 / 2.94, 367, atol=0.5)
    assert_allclose(ZED2.f_u / 2.8, n, rtol=1e-12)  # the library's f_u = F n (eq. 3.13, F = 2.8 mm)
    # eq. 4.62: the 5 px of eq. 4.60 on the sensor
    d_H = 5 / n  # mm
    assert_allclose(d_H, 0.0136, atol=5e-5)
    # eq. 4.64 in consistent units from these two: Z_max = F D_H / d_H
    assert_allclose(2.8 * 12.0 / d_H / 1000, ZED2.max_depth, rtol=1e-12)
    assert_allclose(ZED2.max_depth, 2.467, atol=1e-3)
    # eq. 4.65 as printed (r_V = 1.716) and with the formula r_V (O1): 2.211 / 2.2188 m, both below Z_max
    g_printed, g = geometry(r_V=1.716, r_T=1.606), geometry()
    assert_allclose(g_printed.L1 + g_printed.r_V, 2.211, atol=5e-4)
    assert_allclose(g.L1 + g.r_V, 2.2188, atol=1e-4)
    assert g.L1 + g.r_V < g.Z_max
    # independent: with section 4.3.3's orientation (looking down) the highest camera centre is where the
    # wrist centre is at full reach straight above the shoulder (eq. 4.48 in the IK): 1 mm above
    # L1 + r_V the wrist is out of reach, 1 mm below it is within reach (Table A.2's q5 limit then refuses it)
    for dz, message in ((1e-3, "outside the workspace"), (-1e-3, "within reach")):
        X = camera_poses([(g.a1, 0.0, g.L1 + g.r_V + dz)])[0]
        X[:3, 3] -= 0.017 * X[:3, 2]  # the flange is PC = 17 mm above C
        with pytest.raises(UnreachablePoseError, match=message):
            inverse_kinematics(X)
    # so every realistic node sees the floor (where the marker is) within the depth limit
    space = build_operational_space(resolution=0.05)
    assert space.nodes[:, 2].max() < g.L1 + g.r_V < g.Z_max
