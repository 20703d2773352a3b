"""The adaptive MIMO Youla controller (chapter 6): gain x filter == SVD -> per-channel Youla -> (6.16)-(6.19)."""

from dataclasses import replace

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.control.adaptive import (
    AdaptiveYoulaLaw,
    direct_controller_response,
    dls_inverse,
    gain_filter_response,
    outer_loop_filter,
    smooth_damping,
)
from vsdrake.maps.mimo import ToolModel, VisualModel, h_jacobian, h_map, psi, psi_jacobian
from vsdrake.models.scene import load_scene

DESIGN = dict(zeta=1.5, omega_n=10.0, tau_in=0.01)
S_POINTS = np.r_[1j * np.logspace(-2, 3, 11), -1.0 + 3j, 0.5]  # avoid the filter's integrator pole at 0


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def dissertation_scene(scene):
    """The reference scene with section 6.1's two on-axis tool markers (rank-5 J_H; docs/errata.md M3)."""
    return replace(scene, tool=scene.tool.with_layout("dissertation"))


@pytest.fixture(scope="module")
def J_H(dissertation_scene):
    """J_H of the dissertation's layout (6 x 6, rank 5) at the target."""
    model = ToolModel.from_scene(dissertation_scene)
    return h_jacobian(dissertation_scene.q_T_target(), model)


@pytest.fixture(scope="module")
def J_H6(scene):
    """J_H of the reference scene's constellation layout (9 x 6, rank 6) at the target."""
    assert scene.tool.layout == "constellation"
    return h_jacobian(scene.q_T_target(), ToolModel.from_scene(scene))


@pytest.fixture(scope="module")
def J_Psi(scene):
    return psi_jacobian(scene.q_V_nominal(), VisualModel.from_scene(scene))


def _with_sigma_min(J, sigma_hat):
    """J with its smallest (of the first 5) singular values set to sigma_hat * sigma_1."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    s = s.copy()
    s[4] = sigma_hat * s[0]
    s[1:4] = np.maximum(s[1:4], s[4])  # keep the order
    return U @ np.diag(s) @ Vt


def test_smooth_damping_eq_6_34():
    kw = dict(lambda_max=0.01, delta=0.01, sigma_th=0.001)
    assert smooth_damping(0.05, **kw) == 0.0
    assert smooth_damping(0.011, **kw) == pytest.approx(0.0, abs=1e-15)  # sigma_th + delta: undamped
    assert smooth_damping(0.001, **kw) == 0.01
    assert smooth_damping(0.0, **kw) == 0.01
    assert_allclose(smooth_damping(0.006, **kw), 0.005, rtol=1e-12)
    # continuous at both ends of the band
    assert_allclose(smooth_damping(0.011 - 1e-12, **kw), 0.0, atol=1e-11)
    assert_allclose(smooth_damping(0.001 + 1e-12, **kw), 0.01, atol=1e-11)
    with pytest.raises(ValueError, match="delta"):
        smooth_damping(0.1, delta=0.0)


def test_tool_jacobian_rank_5_and_joint_6_gets_no_feedback(J_H):
    inv = dls_inverse(J_H, rank=5)
    s = inv.singular_values
    assert s[5] / s[0] < 1e-12  # the structural zero (both markers on joint 6's axis)
    # joint 6 is the unobserved direction; its row of the inverse is zero
    assert_allclose(np.abs(inv.unobserved_directions[:, 0]), [0, 0, 0, 0, 0, 1], atol=1e-9)
    assert_allclose(inv.J_pinv[5], 0.0, atol=1e-12)
    # Without the structural rank the zero singular value would put sigma_min below sigma_th (always damped).
    assert dls_inverse(J_H).lam == 0.01
    print(f"dissertation layout, target: sigma/sigma_1 = {np.round(s / s[0], 5)}; lambda = {inv.lam:.5f}")


def test_constellation_tool_jacobian_has_rank_6_and_every_joint_gets_feedback(J_H6):
    inv = dls_inverse(J_H6)
    s = inv.singular_values
    assert J_H6.shape == (9, 6) and inv.rank == 6
    assert s[5] / s[0] > 1e-3  # no structural zero
    assert inv.unobserved_directions.shape == (6, 0)
    assert np.abs(inv.J_pinv[5]).max() > 1e-3  # joint 6 is corrected from the image
    print(f"constellation layout, target: sigma/sigma_1 = {np.round(s / s[0], 5)}; lambda = {inv.lam:.5f}")


def test_undamped_inverse_is_the_pseudo_inverse(J_Psi):
    inv = dls_inverse(J_Psi * 1.0, sigma_th=0.0, delta=1e-9)  # force lambda = 0
    assert inv.lam == 0.0
    assert_allclose(inv.J_pinv, np.linalg.pinv(J_Psi), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "case", ["tool_target", "tool_in_band", "tool_undamped", "tool6_target", "visual_nominal", "visual_in_band"]
)
def test_gain_filter_equals_direct_svd_youla(case, J_H, J_H6, J_Psi):
    if case == "tool6_target":  # the constellation layout: rank 6, no structural zero
        J, rank = J_H6, 6
    elif case.startswith("tool"):
        J, rank = J_H, 5
        if case == "tool_in_band":
            J = _with_sigma_min(J_H, 0.007)
        elif case == "tool_undamped":
            J = _with_sigma_min(J_H, 0.05)
    else:
        J, rank = J_Psi, 6
        if case == "visual_in_band":
            U, s, Vt = np.linalg.svd(J_Psi, full_matrices=False)
            s = s.copy()
            s[5] = 0.004 * s[0]
            J = U @ np.diag(s) @ Vt
    inv = dls_inverse(J, rank=rank)
    a = gain_filter_response(J, S_POINTS, rank=rank, **DESIGN)
    b = direct_controller_response(J, S_POINTS, rank=rank, damping="control_law", **DESIGN)
    rel = np.abs(a - b).max() / np.abs(a).max()
    assert rel < 1e-9, rel
    if inv.lam == 0.0:
        # Then the literal reading of (6.15)-(6.19) (DLS inside M_Y) is the same controller.
        c = direct_controller_response(J, S_POINTS, rank=rank, damping="youla", **DESIGN)
        assert np.abs(a - c).max() / np.abs(a).max() < 1e-9
    else:
        assert 0.001 < inv.sigma_min <= 0.011  # inside the transition band of eq. (6.34)
    print(f"{case}: sigma_min/sigma_1 = {inv.sigma_min:.5f}, lambda = {inv.lam:.5f}, rel. diff = {rel:.2e}")


def test_damping_inside_m_y_removes_the_integrator(J_H):
    """Literal (6.15)-(6.19) with the DLS inside M_Y: the damped channel loses its integral action."""
    J = _with_sigma_min(J_H, 0.007)
    inv = dls_inverse(J, rank=5)
    assert 0 < inv.lam and inv.rho[4] < 1
    s_low = np.array([1e-6j])
    a = gain_filter_response(J, s_low, rank=5, **DESIGN)[0]
    c = direct_controller_response(J, s_low, rank=5, damping="youla", **DESIGN)[0]
    U, Vt = inv.U, inv.Vt
    ch_a = Vt[4] @ a @ U[:, 4]
    ch_c = Vt[4] @ c @ U[:, 4]
    assert abs(ch_a) > 1e3 * abs(ch_c)  # integrator (|.| ~ 1/omega) vs finite DC gain
    # The literal damped channel's DC gain: g / (1 - rho) * T2/T_in at 0 = g / (1 - rho)
    assert_allclose(abs(ch_c), inv.gains[4] / (1 - inv.rho[4]), rtol=1e-4)


def test_filter_is_the_chapter_5_model_linearisation_controller():
    from vsdrake.control.youla import model_linearization_design

    C = outer_loop_filter(**DESIGN)
    Gc = model_linearization_design(1.5, 1.0, tau_in=0.01, omega_n=10.0).Gc
    for s in S_POINTS:
        assert_allclose(complex(C(s)), complex(Gc(s)), rtol=1e-10)


@pytest.mark.parametrize("layout", ["dissertation", "constellation"])
def test_discrete_law_step_and_zoh_filter(layout, J_H, J_H6):
    J, rank = (J_H, 5) if layout == "dissertation" else (J_H6, 6)
    law = AdaptiveYoulaLaw(period=0.002, **DESIGN)
    # ZOH discretisation of C(s) for one channel
    A, B, C, D = law.filter_siso
    Cd = control.c2d(outer_loop_filter(**DESIGN), 0.002, method="zoh")
    z = np.exp(1j * 2.0 * 0.002)
    H = (C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0]
    assert_allclose(H, complex(Cd(z)), rtol=1e-8)
    assert np.any(np.isclose(np.linalg.eigvals(A), 1.0, atol=1e-12))  # the integrator
    rng = np.random.default_rng(1)
    x = rng.normal(size=law.n_states)
    e = rng.normal(size=J.shape[0])
    x1, y, inv = law.step(x, J, e, rank=rank)
    u = inv.J_pinv @ e
    assert_allclose(y, law.C @ x + law.D @ u, rtol=1e-12)
    assert_allclose(x1, law.A @ x + law.B @ u, rtol=1e-12)


@pytest.mark.parametrize("layout", ["dissertation", "constellation"])
def test_near_wrist_singularity_bounded_and_continuous(layout, scene, dissertation_scene):
    """q5 -> 0 and through it: no NaN, bounded gain, the correction changes smoothly."""
    sc, rank = (dissertation_scene, 5) if layout == "dissertation" else (scene, 6)
    model = ToolModel.from_scene(sc)
    q = sc.q_T_target().copy()
    law = AdaptiveYoulaLaw(period=0.002, **DESIGN)
    e = np.full(3 * model.n_points, 1.0)  # 1 px on every feature
    prev = None
    max_jump = 0.0
    max_norm = 0.0
    lam_max = 0.0
    for q5 in np.deg2rad(np.linspace(3.0, -3.0, 601)):
        q[4] = q5
        inv = law.gain(h_jacobian(q, model), rank=rank)
        u = inv.J_pinv @ e
        assert np.all(np.isfinite(u))
        max_norm = max(max_norm, np.abs(u).max())
        lam_max = max(lam_max, inv.lam)
        if prev is not None:
            max_jump = max(max_jump, np.abs(u - prev).max())
        prev = u
    print(
        f"{layout}, q5 in [-3, 3] deg: max |J+ e| = {max_norm:.3g} rad/px-sum, max change per 0.01 deg = {max_jump:.3g}, "
        f"lambda_max reached = {lam_max:.4f}"
    )
    assert lam_max == 0.01  # the damping is fully on at the singularity
    assert max_norm < 0.01  # rad of correction input per px: bounded through q5 = 0
    assert max_jump < 1e-4  # per 0.01 deg of q5: continuous (the DLS blend has no switch)


def test_bad_inputs():
    with pytest.raises(ValueError, match="slower than the inner"):
        AdaptiveYoulaLaw(zeta=1.5, omega_n=200.0, tau_in=0.01, period=1e-4)
    with pytest.raises(ValueError, match="too long"):
        AdaptiveYoulaLaw(period=0.05)
    with pytest.raises(ValueError, match="n_out >= n_in"):
        dls_inverse(np.ones((3, 6)))
    with pytest.raises(ValueError, match="non-finite"):
        dls_inverse(np.full((6, 6), np.nan))
    with pytest.raises(ValueError, match="damping must be"):
        direct_controller_response(np.eye(6), [1j], damping="foo", **DESIGN)


def test_models_used_above_are_consistent(scene):
    """Sanity: the Jacobians are those of the maps the controller regulates."""
    model = ToolModel.from_scene(scene)
    q = scene.q_T_target()
    dq = np.deg2rad([0.01, -0.02, 0.01, 0.02, 0.01, 0.3])
    assert_allclose(h_map(q + dq, model) - h_map(q, model), h_jacobian(q, model) @ dq, atol=2e-3)
    vm = VisualModel.from_scene(scene)
    qv = scene.q_V_nominal()
    assert_allclose(psi(qv + dq, vm) - psi(qv, vm), psi_jacobian(qv, vm) @ dq, atol=2e-2)


def test_a_degenerate_view_is_damped_even_when_the_arm_is_far_from_a_singularity():
    """With lambda from the arm's measure (``damping_sigma``, errata X4), J's own sigma_min / sigma_1 still
    damps below FEATURE_GUARD (a view that is degenerate for a camera reason); at the reference scene's
    working conditioning (0.0052 and up) it does not."""
    from vsdrake.control.adaptive import FEATURE_GUARD

    rng = np.random.default_rng(0)
    U, _ = np.linalg.qr(rng.normal(size=(9, 9)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))

    def J(ratio):
        s = np.array([1000.0, 300.0, 40.0, 12.0, 10.0, 1000.0 * ratio])
        return U[:, :6] @ np.diag(s) @ V.T

    arm = 0.12  # undamped by eq. 6.34
    assert dls_inverse(J(0.0052), damping_sigma=arm).lam == 0.0
    assert dls_inverse(J(2e-3), damping_sigma=arm).lam == 0.0
    guard_th, guard_delta = FEATURE_GUARD
    assert dls_inverse(J(guard_th / 2), damping_sigma=arm).lam == pytest.approx(0.01)  # lambda_max
    mid = dls_inverse(J(guard_th + guard_delta / 2), damping_sigma=arm)
    assert mid.lam == pytest.approx(0.005, rel=1e-9)
    assert mid.damping_sigma == arm and mid.sigma_min == pytest.approx(guard_th + guard_delta / 2)
    # without damping_sigma: eq. 6.34 on J itself, as before
    assert dls_inverse(J(0.0052)).lam == pytest.approx(0.01 * (1 - (0.0052 - 0.001) / 0.01))
