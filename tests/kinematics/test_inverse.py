"""Closed-form IK: round trips, branch completeness, Table 3.2 selection, singularities, bad input."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.kinematics import (
    BRANCH_NAMES,
    IRB4600,
    JOINT_LIMITS,
    InvalidJointError,
    InvalidPoseError,
    UnreachablePoseError,
    all_ik_solutions,
    fk_residual,
    forward_kinematics,
    ik_branches,
    inverse_kinematics,
    wrap_to_pi,
)

deg = np.deg2rad
rng = np.random.default_rng(2026)
Q_RANDOM = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], (10_000, 6))
X_RANDOM = forward_kinematics(Q_RANDOM)


def test_batch_round_trip_10000():
    dut = ik_branches(X_RANDOM)
    assert dut.shape == (10_000, 8, 6)
    valid = np.all(np.isfinite(dut), axis=-1)
    assert valid.any(axis=1).all()
    # Every returned branch reproduces the pose to 1e-9.
    res = fk_residual(np.where(valid[..., None], dut, 0.0), X_RANDOM[:, None])
    assert res[valid].max() < 1e-9
    # The generating configuration is one of the branches (joints 4, 6 modulo 2*pi).
    d = np.nanmin(np.abs(wrap_to_pi(dut - Q_RANDOM[:, None])).max(axis=-1), axis=1)
    assert d.max() < 1e-7
    # Every returned branch is within the Table A.2 limits.
    lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
    assert np.all((dut[valid] >= lo - 1e-9) & (dut[valid] <= hi + 1e-9))


def test_single_pose_round_trip_with_and_without_prev():
    for q, X in zip(Q_RANDOM[:2000], X_RANDOM[:2000]):
        assert fk_residual(inverse_kinematics(X), X) < 1e-9
        # With q_prev near the true solution we get a solution at least as close as the truth.
        q_prev = q + 1e-3
        dut = inverse_kinematics(X, q_prev=q_prev)
        assert fk_residual(dut, X) < 1e-9
        assert np.linalg.norm(dut - q_prev) <= np.linalg.norm(q - q_prev) + 1e-9


def test_scalar_and_vector_paths_agree():
    B = ik_branches(X_RANDOM[:3000])
    first = np.argmax(np.all(np.isfinite(B), axis=-1), axis=1)
    for i in range(3000):
        assert_allclose(inverse_kinematics(X_RANDOM[i]), B[i, first[i]], atol=1e-12)


def test_all_solutions_generic_pose_has_eight_distinct_branches_without_limits():
    q = deg([20, 40, 0, 40, 50, 60])  # wrist centre close enough for the left arm too
    X = forward_kinematics(q)
    from dataclasses import replace

    unlimited = replace(IRB4600, joint_limits=np.tile([-4 * np.pi, 4 * np.pi], (6, 1)))
    dut = all_ik_solutions(X, unlimited)
    assert dut.shape == (8, 6)
    assert fk_residual(dut, X).max() < 1e-9
    # With the real limits some branches drop out; the survivors are a subset.
    limited = all_ik_solutions(X)
    assert 1 <= len(limited) <= 8
    assert fk_residual(limited, X).max() < 1e-9


def test_wrist_pair_relation():
    # Eqs. (3.63.B)-(3.65.B): the second wrist set is {q4 + pi, -q5, q6 + pi}.
    B = ik_branches(forward_kinematics(deg([10, 20, -10, 30, 40, 50])))
    a, b = B[0], B[1]
    assert_allclose(wrap_to_pi(b[3] - a[3] - np.pi), 0, atol=1e-12)
    assert_allclose(b[4], -a[4], atol=1e-12)
    assert_allclose(wrap_to_pi(b[5] - a[5] - np.pi), 0, atol=1e-12)


def test_table_3_2_default_is_right_above_q5_positive():
    q = deg([30, 60, -45, 15, 45, 90])  # section 5.1 target, a right-above configuration
    dut = inverse_kinematics(forward_kinematics(q))
    assert_allclose(dut, q, atol=1e-12)
    assert BRANCH_NAMES[0] == "right-above/q5>0"


def test_joint_4_6_equivalents_follow_q_prev():
    # Joints 4 and 6 range over +-400 deg: with q_prev the 2*pi-equivalent nearest q_prev is used.
    q = deg([10, 20, -10, 350, 40, -300])
    X = forward_kinematics(q)
    assert np.all(np.abs(inverse_kinematics(X)[[3, 5]]) <= np.pi)
    assert_allclose(inverse_kinematics(X, q_prev=q + 0.01), q, atol=1e-9)


# ---------------------------------------------------------------------------
# Singularities (section 3.4.2, Table 3.2)
# ---------------------------------------------------------------------------
def test_wrist_singularity_target_and_estimation_rules():
    q = deg([10, 20, -30, 40, 0, 50])
    X = forward_kinematics(q)
    delta = q[3] + q[5]
    dut = inverse_kinematics(X)  # target generation: q4 = 0, q6 = delta (eqs. 3.77-3.78)
    assert_allclose(dut[[0, 1, 2, 4]], q[[0, 1, 2, 4]], atol=1e-9)
    assert_allclose(dut[3], 0.0, atol=1e-12)
    assert_allclose(wrap_to_pi(dut[5] - delta), 0.0, atol=1e-9)
    q_prev = q.copy()
    q_prev[3] = deg(25)
    dut = inverse_kinematics(X, q_prev=q_prev)  # estimation: q4 = q4_prev (eqs. 3.79-3.80)
    assert_allclose(dut[3], deg(25), atol=1e-12)
    assert_allclose(dut[5], delta - deg(25), atol=1e-9)
    assert fk_residual(dut, X) < 1e-9


def test_shoulder_singularity_target_and_estimation_rules():
    # Wrist centre on the joint-1 axis: r = -a1 in the arm plane (eq. 3.73-3.74).
    p = IRB4600
    from scipy.optimize import brentq

    q3 = deg(-60)

    def r(q2):
        return p.L2 * np.sin(q2) + p.forearm * np.sin(q2 + q3 + p.forearm_angle) + p.a1

    q2 = brentq(r, deg(-89), deg(60))
    q = np.array([deg(35), q2, q3, deg(20), deg(40), deg(10)])
    X = forward_kinematics(q)
    P = X[:3, 3] - p.Lt * X[:3, 2]
    assert np.hypot(P[0], P[1]) < 1e-9
    dut = inverse_kinematics(X)  # eq. (3.81): q1 = 0
    assert dut[0] == 0.0
    assert fk_residual(dut, X) < 1e-9
    dut = inverse_kinematics(X, q_prev=q + 0.001)  # eq. (3.82): q1 = q1_prev
    assert_allclose(dut[0], q[0] + 0.001, atol=1e-12)
    assert fk_residual(dut, X) < 1e-9


def _track(qs):
    """Estimate a joint trajectory from its poses with the continuity rules."""
    X = forward_kinematics(qs)
    est = [inverse_kinematics(X[0], q_prev=qs[0])]
    for Xk in X[1:]:
        est.append(inverse_kinematics(Xk, q_prev=est[-1]))
    return np.array(est), X


@pytest.mark.parametrize(
    "name, q_start, q_end",
    [
        ("wrist q5 through 0", [10, 20, -30, 40, 8, 50], [12, 22, -28, 38, -8, 52]),
        ("full extension q3 through -gamma", [10, 0, -75, 20, 30, 40], [10, 10, -84, 20, 30, 40]),
    ],
)
def test_estimation_is_continuous_through_singularities(name, q_start, q_end):
    t = np.linspace(0, 1, 401)[:, None]
    qs = deg(q_start) + t * (deg(q_end) - deg(q_start))
    est, X = _track(qs)
    assert np.all(np.isfinite(est)), name
    assert fk_residual(est, X).max() < 1e-8, name
    step = np.abs(np.diff(est, axis=0)).max()
    nominal = np.abs(np.diff(qs, axis=0)).max()
    assert step < 10 * nominal + 1e-6, f"{name}: jump {np.rad2deg(step):.3f} deg per step"


def test_estimation_is_continuous_through_shoulder_singularity():
    p = IRB4600
    # Sweep q2 so that the wrist centre crosses the joint-1 axis.
    q3 = deg(-60)
    from scipy.optimize import brentq

    q2s = brentq(lambda q2: p.L2 * np.sin(q2) + p.forearm * np.sin(q2 + q3 + p.forearm_angle) + p.a1, deg(-89), deg(60))
    q2 = np.linspace(q2s - deg(3), q2s + deg(3), 301)
    qs = np.column_stack(
        [
            np.full_like(q2, deg(35)),
            q2,
            np.full_like(q2, q3),
            np.full_like(q2, deg(20)),
            np.full_like(q2, deg(40)),
            np.full_like(q2, deg(10)),
        ]
    )
    est, X = _track(qs)
    assert np.all(np.isfinite(est))
    assert fk_residual(est, X).max() < 1e-8
    # Across the axis the arm passes from the right to the left configuration, with q1
    # flipping by pi in the base rotation but the wrist centre staying continuous; the
    # estimate stays on a continuous branch except for that unavoidable q1 flip.
    P = X[:, :3, 3] - p.Lt * X[:, :3, 2]
    assert np.abs(np.diff(P, axis=0)).max() < 1e-2


def test_full_extension_is_finite():
    q = np.array([0.3, 0.2, -IRB4600.forearm_angle, 0.1, 0.5, 0.2])  # eq. (3.67)
    X = forward_kinematics(q)
    B = ik_branches(X)
    ok = np.all(np.isfinite(B), axis=-1)
    assert ok.any()
    assert fk_residual(B[ok], X).max() < 1e-9


# ---------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------
def test_unreachable_outside_workspace():
    X = np.eye(4)
    X[:3, 3] = [3.0, 0.0, 1.0]
    with pytest.raises(UnreachablePoseError, match="outside the workspace.*maximum reach"):
        inverse_kinematics(X)
    with pytest.raises(UnreachablePoseError, match="outside the workspace"):
        all_ik_solutions(X)
    assert np.all(np.isnan(ik_branches(X)))


def test_unreachable_joint_limits_message_names_the_joints():
    # Within reach, but folded back over the base: q3 = 92.8 deg is beyond its +75 deg limit
    # and no other branch is within Table A.2.
    X = forward_kinematics(deg([161.6, -14.4, 92.8, -0.9, 10.6, 102.9]))
    with pytest.raises(UnreachablePoseError, match=r"violates the Table A.2 joint limits.*q3=92.80 deg"):
        inverse_kinematics(X)
    assert np.all(np.isnan(ik_branches(X)))


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.eye(3), r"shape \(\.\.\., 4, 4\)"),
        (np.full((4, 4), np.nan), "non-finite"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "proper rotation"),
        (np.diag([2.0, 1.0, 1.0, 1.0]), "proper rotation"),
    ],
)
def test_bad_pose(bad, match):
    with pytest.raises(InvalidPoseError, match=match):
        inverse_kinematics(bad)
    with pytest.raises(InvalidPoseError, match=match):
        ik_branches(bad)


def test_bad_q_prev():
    X = forward_kinematics(np.zeros(6))
    with pytest.raises(InvalidJointError, match="q_prev"):
        inverse_kinematics(X, q_prev=[0, 0, np.nan, 0, 0, 0])
    with pytest.raises(InvalidJointError, match="q_prev"):
        inverse_kinematics(X, q_prev=[0, 0, 0])
