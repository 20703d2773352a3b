"""Forward kinematics and Jacobian against the dissertation's printed poses and independent computations."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.kinematics import (
    IRB4600,
    JOINT_LIMITS,
    InvalidJointError,
    forward_kinematics,
    geometric_jacobian,
    link_transforms,
    singularity_measure,
)

deg = np.deg2rad


def test_home_pose_table_7_2():
    # Table 7.2 scenario 1 initial state: q = 0 -> [[0 0 1 1.27], [0 1 0 0], [-1 0 0 1.57]].
    dut = forward_kinematics(np.zeros(6))
    expected = np.array([[0, 0, 1, 1.27], [0, 1, 0, 0], [-1, 0, 0, 1.57], [0, 0, 0, 1]])
    assert_allclose(dut, expected, atol=1e-12)


def test_section_5_1_reference_pose():
    # Section 5.1: q_R = [30, 60, -45, 15, 45, 90] deg -> [1.7157, 1.0191, 0.7518] and
    # n, s, a printed as the ROWS of [n s a] (docs/errata.md).
    dut = forward_kinematics(deg([30, 60, -45, 15, 45, 90]))
    assert_allclose(dut[:3, 3], [1.7157, 1.0191, 0.7518], atol=5e-5)
    printed_rows = np.array([[-0.425, 0.87, 0.25], [0.8361, 0.2714, 0.4767], [0.3469, 0.4116, -0.8428]])
    assert_allclose(dut[:3, :3].T, printed_rows, atol=5e-4)


def test_table_7_1_scenario_1_start():
    # Printed to 2 decimals of a degree, so agreement is to ~3e-3. The printed d_z = 1.717 is a
    # typo for 1.171 (text of section 7.1.1 and FK agree; docs/errata.md).
    dut = forward_kinematics(deg([9.09, 10.43, 8.55, 9.70, 8.63, 8.79]))
    printed = np.array([[-0.489, -0.026, 0.872, 1.404], [0.243, 0.956, 0.165, 0.228], [-0.838, 0.293, -0.461, 1.171]])
    assert_allclose(dut[:3], printed, atol=3e-3)


def test_table_7_1_final_state_misses_target_by_4cm():
    # The printed final joints reproduce the target [-1, 0.2, 0.3] only to about 4 cm (ERRATA).
    dut = forward_kinematics(deg([168.69, 26.22, 48.84, 0, 16.94, 78.69]))
    err = np.linalg.norm(dut[:3, 3] - [-1, 0.2, 0.3])
    assert 0.035 < err < 0.045


def test_table_7_2_visual_poses():
    # Scenario 1 final and scenario 2 initial/final of Table 7.2. Scenario 2's printed n_z = -0.060
    # and its final [n s a] are typos (not rotation matrices); FK gives the right-handed versions.
    s1_final = forward_kinematics(deg([0.48, 2.21, 2.05, -82.68, 9.46, 77.47]))
    assert_allclose(
        s1_final[:3],
        [[-0.11, 0.14, 0.98, 1.31], [-0.09, 0.98, -0.15, -0.01], [-0.99, -0.10, -0.09, 1.49]],
        atol=1e-2,
    )
    s2_init = forward_kinematics(deg([42.40, 21.20, 4.58, -2.86, 66.46, -42.40]))
    assert_allclose(
        s2_init[:3, 1:], [[-0.998, 0.002, 1.064], [0.070, -0.060, 0.964], [-0.007, -0.998, 0.939]], atol=2e-3
    )
    assert_allclose(s2_init[:3, 0], [-0.070, -0.996, +0.060], atol=2e-3)  # printed n_z has the wrong sign
    s2_final = forward_kinematics(deg([45, 18.59, 4.35, 0, 67.06, -45]))
    assert_allclose(s2_final[:3, 3], [1, 1, 1], atol=2e-3)
    assert_allclose(s2_final[:3, :3], [[0, -1, 0], [-1, 0, 0], [0, 0, -1]], atol=2e-3)


def test_closed_form_matches_dh_product():
    rng = np.random.default_rng(0)
    q = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (2000, 6))
    assert_allclose(forward_kinematics(q), link_transforms(q)[..., -1, :, :], atol=1e-12)


def test_batch_shapes():
    q = np.zeros((4, 5, 6))
    assert forward_kinematics(q).shape == (4, 5, 4, 4)
    assert geometric_jacobian(q).shape == (4, 5, 6, 6)


def _numeric_jacobian(q, eps=1e-6):
    J = np.zeros((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        Xp, Xm = forward_kinematics(q + dq), forward_kinematics(q - dq)
        J[:3, i] = (Xp[:3, 3] - Xm[:3, 3]) / (2 * eps)
        dR = (Xp[:3, :3] - Xm[:3, :3]) / (2 * eps) @ forward_kinematics(q)[:3, :3].T
        J[3:, i] = [dR[2, 1], dR[0, 2], dR[1, 0]]
    return J


@pytest.mark.parametrize("seed", range(5))
def test_jacobian_matches_finite_differences(seed):
    q = np.random.default_rng(seed).uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1])
    assert_allclose(geometric_jacobian(q), _numeric_jacobian(q), atol=1e-8)


def test_wrist_singularity_rank():
    # q5 = 0 aligns joints 4 and 6 (section 3.4.2): the Jacobian loses rank.
    q = deg([10, 20, -30, 40, 0, 50])
    assert np.linalg.matrix_rank(geometric_jacobian(q), tol=1e-9) == 5


def test_singularity_measure_vanishes_at_the_wrist_singularity_linearly():
    """sigma_min / sigma_1 of the length-normalised geometric Jacobian: 0 at q5 = 0 (rank 5), and for small
    q5 proportional to sin q5 (the wrist's lost direction opens linearly)."""
    q = deg([10, 20, -30, 40, 0, 50])
    assert singularity_measure(q) < 1e-12
    m = [float(singularity_measure(q + [0, 0, 0, 0, e, 0])) for e in (1e-4, 2e-4, 4e-4)]
    assert m[1] / m[0] == pytest.approx(2.0, rel=1e-3) and m[2] / m[1] == pytest.approx(2.0, rel=1e-3)
    assert 0.05 < singularity_measure(deg([10, 20, -30, 40, 30, 50])) < 1.0


def test_singularity_measure_does_not_depend_on_the_unit_of_length():
    """Every D-H length x k (the same arm in other units; the default length L2 + L4 scales with it) gives
    the same measure, which a fixed length in metres would not."""
    k = 1000.0
    mm = IRB4600.scaled(**{n: k for n in ("a1", "L1", "L2", "L3", "L4", "Lt")})
    q = np.random.default_rng(3).uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(20, 6))
    assert_allclose(singularity_measure(q, mm), singularity_measure(q), rtol=1e-9)
    assert not np.allclose(singularity_measure(q, mm, length=1.0), singularity_measure(q, length=1.0), rtol=1e-3)
    assert_allclose(singularity_measure(q)[3], singularity_measure(q[3]))  # batch = one by one
    with pytest.raises(ValueError, match="length must be a finite length > 0 m"):
        singularity_measure(q[0], length=0.0)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros(5), r"shape \(\.\.\., 6\)"),
        (np.array([0, 0, np.nan, 0, 0, 0]), "non-finite"),
        (np.array([0, 0, 0, np.inf, 0, 0]), "non-finite"),
        (3.0, r"shape \(\.\.\., 6\)"),
    ],
)
def test_bad_joint_input(bad, match):
    with pytest.raises(InvalidJointError, match=match):
        forward_kinematics(bad)


def test_scaled_parameters_reject_unknown_names():
    assert IRB4600.scaled(L2=1.1).L2 == pytest.approx(0.99)
    with pytest.raises(ValueError, match="valid names"):
        IRB4600.scaled(L9=1.0)
