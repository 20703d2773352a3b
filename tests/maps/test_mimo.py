"""Camera-on-robot Psi/phi and camera-and-tool H/hbar: Jacobians, round trips, noise, bad input."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.camera import InvalidDisparityError
from vsdrake.kinematics import UnreachablePoseError, forward_kinematics
from vsdrake.maps import (
    FeatureError,
    ToolModel,
    VisualModel,
    camera_pose,
    h_jacobian,
    h_map,
    hbar,
    phi,
    points_in_camera_visual,
    psi,
    psi_jacobian,
    rigid_registration,
    tool_points_in_camera,
)
from vsdrake.models.scene import load_scene

SCENE = load_scene()  # the reference scene: the "constellation" tool markers (rank 6)
#: The same cell with section 6.1's two on-axis tool markers (scene.TOOL_LAYOUTS["dissertation"]):
#: J_H has rank 5 and q6 is unobservable (docs/errata.md M3). The rank-5 tests below use it.
DISSERTATION = dataclasses.replace(SCENE, tool=SCENE.tool.with_layout("dissertation"))
VM = VisualModel.from_scene(SCENE)
TM = ToolModel.from_scene(DISSERTATION)  # two on-axis markers, rank 5
TM6 = ToolModel.from_scene(SCENE)  # the reference scene's three off-axis markers, rank 6
Q_V = SCENE.q_V_nominal()
Q_T = SCENE.q_T_target()
rng = np.random.default_rng(7)


def _near(q, scale_deg, n):
    return q + np.deg2rad(scale_deg) * rng.standard_normal((n, 6))


def _fd(f, q, eps=1e-6):
    return np.stack([(f(q + eps * e) - f(q - eps * e)) / (2 * eps) for e in np.eye(6)], axis=-1)


def _rot_err_deg(R_a, R_b):
    c = (np.trace(R_a.T @ R_b) - 1) / 2
    return np.rad2deg(np.arccos(np.clip(c, -1, 1)))


def test_reference_scene_markers_are_in_view():
    assert VM.camera.visible(points_in_camera_visual(Q_V, VM)).all()
    assert TM6.camera.visible(tool_points_in_camera(Q_T, TM6)).all()
    assert TM.camera.visible(tool_points_in_camera(Q_T, TM)).all()


def test_psi_is_projection_of_transformed_points():
    # Eqs. (3.121)-(3.127) computed independently with homogeneous matrices.
    X_CV = np.linalg.inv(forward_kinematics(Q_V) @ SCENE.X_EC)
    p_C = (X_CV @ np.c_[SCENE.p_VR, np.ones(3)].T).T[:, :3]
    assert_allclose(psi(Q_V, VM), VM.camera.project(p_C).ravel(), atol=1e-9)


def test_psi_jacobian_matches_finite_differences():
    for q in _near(Q_V, 5, 5):
        assert_allclose(psi_jacobian(q, VM), _fd(lambda x: psi(x, VM), q), atol=1e-5 * 1e3, rtol=1e-6)
    assert psi_jacobian(_near(Q_V, 1, 4), VM).shape == (4, 9, 6)


def test_h_jacobian_matches_finite_differences_and_has_rank_5():
    for q in _near(Q_T, 5, 5):
        J = h_jacobian(q, TM)
        assert_allclose(J, _fd(lambda x: h_map(x, TM), q), atol=1e-5 * 1e3, rtol=1e-6)
        # Both markers lie on the joint-6 axis: its column is zero (docs/errata.md, observability).
        assert np.abs(J[:, 5]).max() < 1e-9
        assert np.linalg.matrix_rank(J, tol=1e-6 * np.abs(J).max()) == 5
    assert TM.observable_rank == 5 and TM.markers_on_joint6_axis


def test_constellation_h_jacobian_matches_finite_differences_and_has_rank_6():
    for q in _near(Q_T, 5, 5):
        J = h_jacobian(q, TM6)
        assert J.shape == (9, 6)
        assert_allclose(J, _fd(lambda x: h_map(x, TM6), q), atol=1e-5 * 1e3, rtol=1e-6)
        assert np.linalg.matrix_rank(J, tol=1e-6 * np.abs(J).max()) == 6
    assert TM6.observable_rank == 6 and not TM6.markers_on_joint6_axis


def test_third_marker_restores_rank_6():
    # The dissertation's two on-axis markers plus the optional off-axis I3 = (0.04, 0, 0.0635).
    scene = dataclasses.replace(DISSERTATION, tool=dataclasses.replace(DISSERTATION.tool, use_third_marker=True))
    dut = ToolModel.from_scene(scene)
    J = h_jacobian(Q_T, dut)
    assert J.shape == (9, 6)
    assert dut.observable_rank == 6
    s = np.linalg.svd(J, compute_uv=False)
    assert s[-1] / s[0] > 1e-4


def test_phi_round_trip_noise_free():
    for q in _near(Q_V, 3, 50):
        f = psi(q, VM)
        assert_allclose(phi(f, VM, q_prev=q), q, atol=1e-8)
    assert_allclose(phi(psi(Q_V, VM), VM), Q_V, atol=1e-9)  # Table 3.2 target rule, no prior


def test_hbar_round_trip_noise_free_keeps_q6_from_prior():
    for q in _near(Q_T, 3, 50):
        prior = q + np.deg2rad([0.5, -0.5, 0.3, 0.2, -0.4, 7.0])
        dut = hbar(h_map(q, TM), TM, q_prior=prior)
        assert_allclose(dut[:5], q[:5], atol=1e-8)
        assert dut[5] == prior[5]  # unobservable joint kept from the prior
        assert_allclose(h_map(dut, TM), h_map(q, TM), atol=1e-6)  # same image


def test_hbar_with_third_marker_recovers_all_six():
    scene = dataclasses.replace(DISSERTATION, tool=dataclasses.replace(DISSERTATION.tool, use_third_marker=True))
    dut_model = ToolModel.from_scene(scene)
    for q in _near(Q_T, 3, 20):
        assert_allclose(hbar(h_map(q, dut_model), dut_model, q_prior=q + 0.01), q, atol=1e-8)


def test_hbar_constellation_recovers_all_six_whatever_the_q6_prior():
    for q in _near(Q_T, 3, 20):
        prior = q + np.deg2rad([0.5, -0.5, 0.3, 0.2, -0.4, 7.0])
        assert_allclose(hbar(h_map(q, TM6), TM6, q_prior=prior), q, atol=1e-8)


def _noisy_estimates(n, noise_px, refine=True, seed=0, tool_model=TM):
    """Estimates from n noisy feature draws; without refinement, draws whose registered
    pose is out of reach are dropped (and counted). The tool markers default to the
    dissertation's two on-axis ones (TM)."""
    g = np.random.default_rng(seed)
    qv, qt, dropped = [], [], 0
    for _ in range(n):
        fv = psi(Q_V, VM) + noise_px * g.standard_normal(9)
        ft = h_map(Q_T, tool_model) + noise_px * g.standard_normal(3 * tool_model.n_points)
        try:
            qv.append(phi(fv, VM, q_prev=Q_V, refine=refine))
            qt.append(hbar(ft, tool_model, q_prior=Q_T, refine=refine))
        except UnreachablePoseError:
            assert not refine
            dropped += 1
            qv = qv[: len(qt)]
    return np.array(qv), np.array(qt), dropped


def _pose_error_rms(qv, qt):
    """RMS camera position (mm) / rotation (deg) and tool position (mm) / axis (deg) errors."""
    X_VC_true, X_TE_true = camera_pose(Q_V, VM), forward_kinematics(Q_T)
    X = camera_pose(qv, VM)
    Xt = forward_kinematics(qt)
    cam_mm = 1e3 * np.linalg.norm(X[:, :3, 3] - X_VC_true[:3, 3], axis=1)
    cam_deg = [_rot_err_deg(R, X_VC_true[:3, :3]) for R in X[:, :3, :3]]
    tool_mm = 1e3 * np.linalg.norm(Xt[:, :3, 3] - X_TE_true[:3, 3], axis=1)
    tool_deg = np.rad2deg(np.arccos(np.clip(Xt[:, :3, 2] @ X_TE_true[:3, 2], -1, 1)))
    rms = lambda a: float(np.sqrt(np.mean(np.square(a))))  # noqa: E731
    return rms(cam_mm), rms(cam_deg), rms(tool_mm), rms(tool_deg)


@pytest.mark.slow
def test_round_trip_with_half_pixel_noise(record_property):
    sigma = 0.5
    qv, qt, _ = _noisy_estimates(300, sigma)
    errors = _pose_error_rms(qv, qt)
    qv_k, qt_k, dropped = _noisy_estimates(300, sigma, refine=False)
    kabsch = _pose_error_rms(qv_k, qt_k)
    record_property("kabsch_only_unreachable_draws", dropped)
    print(f"triangulation + Kabsch alone: {dropped}/300 noisy draws give an unreachable camera pose")
    for tag, e in (("refined", errors), ("kabsch_only", kabsch)):
        for k, v in zip(("camera_mm", "camera_deg", "tool_mm", "tool_axis_deg"), e):
            record_property(f"{tag}_{k}", v)
        print(f"0.5 px, {tag}: camera {e[0]:.1f} mm / {e[1]:.3f} deg; tool {e[2]:.2f} mm / axis {e[3]:.3f} deg")
    # Refinement (maximum likelihood) beats triangulation + registration for the camera pose.
    assert errors[0] < 0.5 * kabsch[0] and errors[1] < 0.5 * kabsch[1]
    # The tool's two on-axis markers are ~5 cm apart at ~1.8 m, and each marker's stereo depth
    # noise is sigma_Z = Z^2 sigma_d / (f b) ~ 19 mm: the tool axis is poorly observed. The
    # median axis error follows the first-order prediction (axis covariance J_a Sigma_q J_a^T with
    # Sigma_q = sigma^2 (J_H^T J_H)^-1 over the five observable joints; median ~ 0.83 RMS for a
    # two-dimensional error); a minority of draws flips the axis (the noisy depths reverse which
    # marker is nearer), which dominates the RMS.
    X_true = forward_kinematics(Q_T)
    J = h_jacobian(Q_T, TM)[:, :5]
    Sigma_q = sigma**2 * np.linalg.inv(J.T @ J)
    J_a = _fd(lambda x: forward_kinematics(x)[..., :3, 2], Q_T)[:, :5]
    predicted_median_deg = 0.83 * np.rad2deg(np.sqrt(np.trace(J_a @ Sigma_q @ J_a.T)))
    axis_deg = np.rad2deg(np.arccos(np.clip(forward_kinematics(qt)[:, :3, 2] @ X_true[:3, 2], -1, 1)))
    flipped = float(np.mean(axis_deg > 20))
    record_property("tool_axis_median_deg", float(np.median(axis_deg)))
    record_property("tool_axis_flipped_fraction", flipped)
    print(
        f"tool axis: median {np.median(axis_deg):.2f} deg (first-order {predicted_median_deg:.2f}), {100 * flipped:.0f}% > 20 deg"
    )
    assert 0.7 * predicted_median_deg < np.median(axis_deg) < 1.4 * predicted_median_deg
    assert flipped < 0.15
    # Every estimate fits the noisy image at least as well as the true joints (no local minima).
    g = np.random.default_rng(0)
    for _ in range(100):
        f = h_map(Q_T, TM) + sigma * g.standard_normal(6)
        r_est, r_true = f - h_map(hbar(f, TM, q_prior=Q_T), TM), f - h_map(Q_T, TM)
        assert r_est @ r_est <= r_true @ r_true + 1e-9


def test_noise_free_estimates_are_exact_and_q6_stays_at_prior():
    qv, qt, _ = _noisy_estimates(2, 0.0)
    assert max(_pose_error_rms(qv, qt)) < 1e-6
    qv, qt, _ = _noisy_estimates(20, 0.5, seed=5)
    assert np.all(qt[:, 5] == Q_T[5])  # the unobservable joint stays at the prior
    # The constellation measures q6: noise-free it is exact, with noise it moves off the prior.
    qv, qt, _ = _noisy_estimates(2, 0.0, tool_model=TM6)
    assert max(_pose_error_rms(qv, qt)) < 1e-6 and np.abs(qt - Q_T).max() < 1e-8
    _, qt, _ = _noisy_estimates(20, 0.5, seed=5, tool_model=TM6)
    assert np.all(qt[:, 5] != Q_T[5])


@pytest.mark.slow
def test_noise_spread_matches_cramer_rao_in_the_linear_regime():
    # Independent check: at small noise the first-order covariance sigma^2 (J^T J)^-1 of the
    # maximum-likelihood estimate predicts the Monte-Carlo spread joint by joint (within the
    # +-25% sampling error of 300 draws).
    sigma = 0.05
    qv, qt, _ = _noisy_estimates(300, sigma, seed=3)
    for q_est, q_true, J in ((qv, Q_V, psi_jacobian(Q_V, VM)), (qt[:, :5], Q_T[:5], h_jacobian(Q_T, TM)[:, :5])):
        predicted = sigma * np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
        measured = np.sqrt(np.mean((q_est - q_true) ** 2, axis=0))
        assert np.all((measured > 0.75 * predicted) & (measured < 1.33 * predicted)), (measured, predicted)
    # The constellation: all six tool joints, same bound.
    _, qt6, _ = _noisy_estimates(300, sigma, seed=3, tool_model=TM6)
    J = h_jacobian(Q_T, TM6)
    predicted = sigma * np.sqrt(np.diag(np.linalg.inv(J.T @ J)))
    measured = np.sqrt(np.mean((qt6 - Q_T) ** 2, axis=0))
    print(
        f"constellation, sigma = {sigma} px: tool joints RMS {np.rad2deg(measured)} deg, "
        f"first-order {np.rad2deg(predicted)} deg"
    )
    assert np.all((measured > 0.75 * predicted) & (measured < 1.33 * predicted)), (measured, predicted)


def test_rigid_registration_returns_a_rotation():
    R_true = forward_kinematics(np.deg2rad([10, 20, 30, 40, 50, 60]))
    p_B = rng.uniform(-1, 1, (4, 3))
    p_A = p_B @ R_true[:3, :3].T + R_true[:3, 3]
    X, rms = rigid_registration(p_A, p_B)
    assert_allclose(X, R_true, atol=1e-12)
    assert rms < 1e-12
    assert_allclose(X[:3, :3].T @ X[:3, :3], np.eye(3), atol=1e-12)


@pytest.mark.parametrize(
    "features, error, match",
    [
        (np.zeros(8), FeatureError, "expected 9 image features"),
        (np.r_[np.nan, np.zeros(8)], FeatureError, "non-finite"),
        (np.tile([500.0, 500.0, 300.0], 3), InvalidDisparityError, "disparity"),
    ],
)
def test_phi_bad_features(features, error, match):
    with pytest.raises(error, match=match):
        phi(features, VM)


def test_hbar_bad_features():
    with pytest.raises(FeatureError, match="expected 6 image features"):
        hbar(np.zeros(9), TM)
    with pytest.raises(FeatureError, match="expected 9 image features"):
        hbar(np.zeros(6), TM6)


def test_phi_unreachable_camera_pose():
    # Features of the references seen from a camera 10 m away cannot come from the robot.
    X_VC = camera_pose(Q_V, VM).copy()
    X_VC[:3, 3] -= 10 * X_VC[:3, 2]
    X_CV = np.linalg.inv(X_VC)
    p_C = SCENE.p_VR @ X_CV[:3, :3].T + X_CV[:3, 3]
    with pytest.raises(UnreachablePoseError, match="outside the workspace"):
        phi(VM.camera.project(p_C).ravel(), VM)


def test_min_rotation_is_the_smallest_rotation():
    from vsdrake.maps.mimo import _min_rotation

    g = np.random.default_rng(11)
    for _ in range(20):
        a, b = g.normal(size=(2, 3))
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        R = _min_rotation(a, b)
        assert_allclose(R @ a, b, atol=1e-12)
        assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)) == pytest.approx(np.arccos(a @ b), abs=1e-9)
    assert_allclose(_min_rotation([0, 0, 1.0], [0, 0, -1.0]) @ [0, 0, 1.0], [0, 0, -1.0], atol=1e-12)


def test_rigid_registration_equals_scipy_align_vectors_on_noisy_points():
    """The explicit Kabsch SVD against scipy's Rotation.align_vectors (independent implementation):
    same rotation on noisy 3-point sets, including near-degenerate (almost collinear) ones."""
    from scipy.spatial.transform import Rotation

    gen = np.random.default_rng(7)
    for k in range(200):
        p_B = gen.uniform(-1, 1, (3, 3))
        if k % 10 == 0:
            p_B[2] = 0.5 * (p_B[0] + p_B[1]) + 1e-3 * gen.normal(size=3)  # nearly collinear
        R = Rotation.random(random_state=k).as_matrix()
        p_A = p_B @ R.T + gen.normal(0, 0.01, (3, 3))
        X, _ = rigid_registration(p_A, p_B)
        R_ref, _ = Rotation.align_vectors(p_A - p_A.mean(0), p_B - p_B.mean(0))
        assert_allclose(X[:3, :3], R_ref.as_matrix(), atol=1e-9)
        assert np.linalg.det(X[:3, :3]) == pytest.approx(1.0)
