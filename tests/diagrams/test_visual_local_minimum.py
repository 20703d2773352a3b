"""Section 7.2.1's "local minimum" of the feedback-only visual system (docs/errata.md X12).

The dissertation: with feedback only, the 9x6 loop stops with R1 and R2 matched and R3 not; with
feedforward + feedback all nine match. What these tests establish in the reference scene:

* the loop of Fig. 6.7 (q_fb = C(s)[J_DLS^+(q~) e], integrator in C(s)) can only rest where
  J^T e = 0 (the DLS does not add rest points), i.e. at critical points of V = 0.5 |e|^2;
* V has two minima over free camera poses: the target and a mirror pose 4.35 m from the
  camera robot's base, out of its reach; the saddle between them is out of reach too, and the
  only in-view critical points that joint space adds (wrist singularity, q5 = 0) are saddles;
* from every in-view start tried, the Gauss-Newton flow of the loop ends at the target or
  leaves the view, and the Drake diagram with feedback only matches all nine;
* a controller that feeds back R1 and R2 only (eq. 6.33's zero block read in output
  coordinates) reproduces the printed behaviour and Fig. 6.8, in pure math and in the diagram.
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from vsdrake.analysis import local_minima as lm
from vsdrake.control.adaptive import dls_inverse
from vsdrake.kinematics import IRB4600, UnreachablePoseError
from vsdrake.maps.mimo import VisualModel, camera_pose, psi, psi_jacobian
from vsdrake.models.scene import load_scene

#: visual-scenario-1's start (vsdrake.scenarios.mimo.VISUAL_START_OFFSET_DEG), relative to q-bar_V
SCENARIO_START_OFFSET_DEG = [10.0, -5.0, 5.0, 10.0, -10.0, 10.0]
#: The same camera pose turned 10 deg about the R1-R2 line (IK with q_prev = the scenario start,
#: rounded to 0.1 deg): a start whose R3 error is mostly a rotation that R1 and R2 do not see.
DEMO_START_OFFSET_DEG = [-1.5, -5.2, 1.4, 29.7, -3.7, -2.0]
R1R2_ONLY = np.r_[np.ones(6), np.zeros(3)]


@pytest.fixture(scope="module")
def setup():
    scene = load_scene()
    model = VisualModel.from_scene(scene)
    q_bar = scene.q_V_nominal()
    return model, q_bar, psi(q_bar, model)


def _offset(q_bar, deg):
    return q_bar + np.deg2rad(deg)


# ----------------------------------------------------------------------------- the loop's rest points
def test_dls_pinv_is_the_controller_dls_inverse():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(6, 9, 6))
    J[:3, :, 5] *= 3e-3  # sigma_min / sigma_1 inside the eq. (6.34) band
    for Jk, Pk in zip(J, lm.dls_pinv(J)):
        assert_allclose(Pk, dls_inverse(Jk).J_pinv, atol=1e-14)


def test_dls_adds_no_rest_points(setup):
    # J_DLS^+ = (J^T J + lambda^2 I)^-1 J^T: J_DLS^+ e = 0 exactly where J^T e = 0.
    model, q_bar, _ = setup
    J = psi_jacobian(q_bar, model)
    inv = dls_inverse(J)
    assert inv.lam > 0  # sigma_6 / sigma_1 = 0.0036 at q-bar_V: damped
    lam = inv.lam * inv.scale
    assert_allclose(inv.J_pinv, np.linalg.solve(J.T @ J + lam**2 * np.eye(6), J.T), rtol=1e-9, atol=1e-14)
    e_null = inv.U[:, 6:] @ np.array([3.0, -2.0, 1.0])  # a residual the robot cannot reduce
    assert np.abs(inv.J_pinv @ e_null).max() < 1e-15


def test_pose_space_has_two_minima_and_the_spurious_one_is_out_of_reach(setup):
    model, q_bar, target = setup
    minima = lm.pose_space_minima(model, target, n_starts=150, seed=0)
    assert len(minima) == 2
    assert sum(f["count"] for f in minima) >= 145  # the other starts ended behind the camera
    glob, mirror = sorted(minima, key=lambda f: f["cost_px2"])
    assert glob["cost_px2"] < 1e-12
    assert_allclose(glob["X_VC"], camera_pose(q_bar, model), atol=1e-7)
    # The mirror pose (the P3P twin of the target, on the far side of the markers).
    assert mirror["kind"] == "minimum" and mirror["gradient_norm"] < 1e-6
    assert mirror["hessian_eigenvalues"][0] > 4000.0  # positive definite: a true local minimum
    assert_allclose(mirror["X_VC"][:3, 3], [4.1541, -0.5195, 1.1994], atol=1e-3)
    assert_allclose(mirror["residual_px_per_point"], [4.497, 9.475, 1.381], atol=2e-3)
    assert_allclose(mirror["cost_px2"], 102.25, atol=0.01)
    assert mirror["visible"].all()
    # ... but no joint angles put the camera there.
    assert np.linalg.norm(mirror["X_VC"][:3, 3]) > 4.3
    with pytest.raises(UnreachablePoseError, match="beyond the maximum reach"):
        lm.camera_pose_joints(mirror["X_VC"], model)


def test_pose_space_saddle_between_the_minima_is_out_of_reach(setup):
    model, _, target = setup
    X0 = lm.look_at([3.2, 0.0, 2.0], np.asarray(model.p_VR).mean(axis=0), roll=-np.pi)
    X = lm.refine_pose_critical_point(X0, model, target)
    c = lm.classify_pose_critical_point(X, model, target)
    assert c["kind"] == "saddle" and c["gradient_norm"] < 1e-6
    assert np.sum(c["hessian_eigenvalues"] < 0) == 1
    assert_allclose(X[:3, 3], [3.2000, 0.0360, 2.0023], atol=1e-3)
    assert_allclose(c["residual_px_per_point"], [19.49, 31.48, 15.69], atol=0.01)
    with pytest.raises(UnreachablePoseError):
        lm.camera_pose_joints(X, model)


def test_wrist_singular_critical_point_is_a_saddle(setup):
    # Joint space adds critical points where J_Psi loses rank; the in-view one found by a
    # search on q5 = 0 is a saddle, and the DLS loop leaves its neighbourhood for the target.
    model, q_bar, target = setup
    q = lm.refine_critical_point(np.deg2rad([-0.0529, 4.9224, 25.8109, -71.1911, 0.0, -20.4278]), model, target)
    assert abs(q[4]) < 1e-9  # Newton stays on the singular set q5 = 0
    c = lm.classify_critical_point(q, model, target)
    assert c["kind"] == "saddle" and c["in_view"] and c["gradient_norm"] < 1e-6
    assert c["hessian_eigenvalues"][0] < -500.0
    assert_allclose(c["residual_px_per_point"], [23.20, 30.35, 9.86], atol=0.01)
    assert np.linalg.svd(psi_jacobian(q, model), compute_uv=False)[-1] < 1e-9  # rank 5
    rng = np.random.default_rng(1)
    starts = q + np.deg2rad(rng.normal(scale=1.0, size=(20, 6)))
    res = lm.gauss_newton_flow(starts, model, target, inverse="dls", t_max=200, tol_px=1e-3)
    assert np.all(res.status == "matched")


def test_feedback_flow_from_random_in_view_starts_reaches_the_target(setup):
    # 2900 pinv / 750 DLS starts in docs/errata.md X12; a 150 / 40 sample here.
    model, q_bar, target = setup
    rng = np.random.default_rng(7)
    lim = IRB4600.joint_limits
    q0 = q_bar + rng.uniform(-1, 1, (3000, 6)) * np.deg2rad(40)
    ok = np.all((q0 >= lim[:, 0]) & (q0 <= lim[:, 1]), axis=1) & lm.in_view(q0, model)
    q0 = q0[ok][:150]
    assert len(q0) == 150
    for inverse, n, tol in (("pinv", 150, 1e-6), ("dls", 40, 1e-3)):
        res = lm.gauss_newton_flow(q0[:n], model, target, inverse=inverse, t_max=150, tol_px=tol)
        assert set(res.status) <= {"matched", "left_view"}, inverse  # never an equilibrium with e != 0
        assert np.mean(res.status == "matched") > 0.85, inverse
        assert res.residual_px_per_point[res.status == "matched"].max() <= tol


def test_r1_r2_matched_states_are_not_rest_points_of_the_9x6_loop(setup):
    # Turning the camera about the R1-R2 line keeps R1 and R2 in place and moves R3 only: R3's
    # rows of J_Psi (rank 3) make J^T e != 0 there, so the 9x6 loop does not stop.
    model, q_bar, target = setup
    p = np.asarray(model.p_VR)
    axis = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    R = Rotation.from_rotvec(np.deg2rad(10.0) * axis).as_matrix()
    X = camera_pose(q_bar, model)
    X_turned = np.eye(4)
    X_turned[:3, :3] = R @ X[:3, :3]
    X_turned[:3, 3] = p[0] + R @ (X[:3, 3] - p[0])
    q = lm.camera_pose_joints(X_turned, model, q_prev=q_bar)
    e = lm.feature_residual(q, model, target).reshape(3, 3)
    assert np.abs(e[:2]).max() < 1e-6
    assert_allclose(np.abs(e[2]).max(), 32.55, atol=0.01)
    assert np.linalg.norm(lm.cost_gradient(q, model, target)) > 1e4
    res = lm.gauss_newton_flow(q, model, target)
    assert res.status == "matched"


def test_classic_ibvs_jacobian_choices_do_not_stop_short_either(setup):
    # J at the target (L(s*), classic IBVS) and J at the start only (one linearisation, section 6.2.1).
    model, q_bar, target = setup
    for offset in (SCENARIO_START_OFFSET_DEG, DEMO_START_OFFSET_DEG):
        for jacobian in ("target", "start"):
            res = lm.gauss_newton_flow(
                _offset(q_bar, offset), model, target, jacobian=jacobian, q_target=q_bar, t_max=100
            )
            assert res.status == "matched", (offset, jacobian)


def test_literal_table_7_2_geometry_has_no_local_minimum_for_the_adaptive_law():
    # The dissertation's own points and poses (Table 7.2; most points are behind the camera, so
    # the pinhole formulas are evaluated for Z < 0 as a Simulink model would). The law of Fig. 6.7
    # still reaches all nine coordinates from both printed starts.
    from vsdrake.camera import ZED2
    from vsdrake.maps.mimo import points_in_camera_visual
    from vsdrake.models.scene import translation

    model = VisualModel(p_VR=np.array([[-0.5, 0, 0], [0, 0, 0.5], [2, -2, 0.0]]), X_EC=translation([0, 0, 0.017]))

    def features(q):
        p = points_in_camera_visual(q, model)
        X, Y, Z = p[..., 0], p[..., 1], p[..., 2]
        hb = ZED2.baseline / 2
        return np.stack(
            [ZED2.f_u * (X + hb) / Z + ZED2.c_u, ZED2.f_u * (X - hb) / Z + ZED2.c_u, ZED2.f_v * Y / Z + ZED2.c_v], -1
        ).ravel()

    def jac(q, h=1e-7):
        return np.stack([(features(q + h * d) - features(q - h * d)) / (2 * h) for d in np.eye(6)], axis=1)

    for start, final in (
        ([0] * 6, [0.48, 2.21, 2.05, -82.68, 9.46, 77.47]),
        ([42.40, 21.20, 4.58, -2.86, 66.46, -42.40], [45, 18.59, 4.35, 0, 67.06, -45]),
    ):
        q, target = np.deg2rad(start), features(np.deg2rad(final))
        for _ in range(300):
            q = q + 0.1 * np.linalg.pinv(jac(q)) @ (target - features(q))
        assert np.abs(target - features(q)).max() < 1e-3
        assert_allclose(np.rad2deg(q), final, atol=1e-5)


# ----------------------------------------------------------------------------- what reproduces the text
def test_fig_6_8_matches_a_controller_without_r3_feedback(setup):
    # Fig. 6.8: T ~ 0 and S at 0 dB for R3's three outputs. The 9x6 pseudo-inverse design gives
    # the DC closed loop T(0) = U_r U_r^T: v3 is controlled almost fully (T_99 = 0.998, S_99 at
    # -54 dB). A controller designed for R1 and R2 only gives T[:, 6:] = 0, S_ii = 1 for R3.
    model, q_bar, _ = setup
    J = psi_jacobian(q_bar, model)
    T_full = J @ np.linalg.pinv(J)
    assert_allclose(np.diag(T_full)[6:], [0.392, 0.586, 0.998], atol=1e-3)
    assert 20 * np.log10(1 - T_full[8, 8]) < -50
    T_r1r2 = J @ np.linalg.pinv(R1R2_ONLY[:, None] * J, rcond=1e-10) @ np.diag(R1R2_ONLY)
    assert np.abs(T_r1r2[:, 6:]).max() < 1e-12
    assert_allclose(np.diag(np.eye(9) - T_r1r2)[6:], 1.0, atol=1e-12)
    # J_R1R2 (6x6) has rank 5 at every pose: rotation about the R1-R2 line moves neither marker.
    assert np.linalg.svd(J[:6], compute_uv=False)[-1] / np.linalg.svd(J, compute_uv=False)[0] < 1e-12


def test_r1_r2_only_feedback_reproduces_section_7_2_1(setup):
    model, q_bar, target = setup
    for offset, r3_px in ((SCENARIO_START_OFFSET_DEG, 4.605), (DEMO_START_OFFSET_DEG, 28.588)):
        q0 = _offset(q_bar, offset)
        fb = lm.gauss_newton_flow(q0, model, target, output_weights=R1R2_ONLY)
        assert fb.status == "equilibrium"
        assert fb.residual_px_per_point[:2].max() < 1e-6
        assert_allclose(fb.residual_px_per_point[2], r3_px, atol=0.005)
        # A rest point of this controller, not a local minimum of V: J^T e is far from zero.
        J = psi_jacobian(fb.q, model)
        assert np.linalg.norm(J[:6].T @ fb.residual[:6]) < 1e-2
        assert np.linalg.norm(J.T @ fb.residual) > 1e4
        ff = lm.gauss_newton_flow(q0, model, target, output_weights=R1R2_ONLY, q_target=q_bar, feedforward_tau=0.03)
        assert ff.residual_px_per_point.max() <= 0.5


# ----------------------------------------------------------------------------- Drake diagram
def _run(offset, feedforward, duration, **options):
    from vsdrake.diagrams.visual_system import VisualScenario, simulate_visual
    from vsdrake.scenarios.mimo import visual_metrics

    scenario = VisualScenario(q_start_offset_deg=list(offset), feedforward=feedforward, duration=duration, **options)
    dut, series, wall = simulate_visual(scenario)
    return visual_metrics(dut, series, scenario, wall)


@pytest.mark.slow
def test_diagram_feedback_only_matches_all_nine_from_the_demo_start():
    fb = _run(DEMO_START_OFFSET_DEG, False, 4.0)
    ff = _run(DEMO_START_OFFSET_DEG, True, 3.0)
    print(
        f"\nfeedback only (4 s): {fb['final_feature_error_px_per_point']}; "
        f"feedforward+feedback (3 s): {ff['final_feature_error_px_per_point']}"
    )
    assert fb["stable"] and ff["stable"] and fb["features_out_of_view_s"] == 0.0
    assert max(fb["final_feature_error_px_per_point"].values()) <= 0.5  # measured 0.151 / 0.137 / 0.053
    assert max(ff["final_feature_error_px_per_point"].values()) <= 0.01


@pytest.mark.slow
def test_diagram_r1_r2_only_feedback_reproduces_fig_7_6():
    # The controller of the diagram with its feedback restricted to R1 and R2 (feedback_points=[0, 1]:
    # W J_Psi, rank 5): R3's error is not fed back. Feedback only: R1 and R2 match, R3 stays ~29 px off
    # (it tends to the pure-math rest point, 28.59 px, as the DLS-damped fifth channel finishes).
    # Feedforward + feedback: all nine.
    fb = _run(DEMO_START_OFFSET_DEG, False, 4.0, feedback_points=[0, 1])
    ff = _run(DEMO_START_OFFSET_DEG, True, 3.0, feedback_points=[0, 1])
    print(
        f"\nR1/R2-only feedback (4 s): {fb['final_feature_error_px_per_point']}; "
        f"with feedforward (3 s): {ff['final_feature_error_px_per_point']}"
    )
    pp = fb["final_feature_error_px_per_point"]
    assert fb["stable"] and fb["features_out_of_view_s"] == 0.0
    assert pp["R1"] <= 0.5 and pp["R2"] <= 0.5  # measured 0.385 / 0.212
    assert 28.5 <= pp["R3"] <= 30.5  # measured 29.62 (29.79 at 3 s, 28.86 at 12 s)
    assert fb["settling_time_s"] == np.inf
    assert max(ff["final_feature_error_px_per_point"].values()) <= 0.5  # measured <= 0.002
