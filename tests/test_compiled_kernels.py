"""The compiled per-update kernels (vsdrake/jit.py, issue 17) against the NumPy reference paths, to 1e-9.

Each public function keeps its NumPy path (used without numba, with VSDRAKE_NO_NUMBA=1, and to raise
the specific errors); ``jit.ENABLED = False`` selects it here. Seeded poses, no timing.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from vsdrake import jit
from vsdrake.camera.stereo import PointBehindCameraError
from vsdrake.control.adaptive import AdaptiveYoulaLaw, dls_inverse, features_lost
from vsdrake.kinematics import (
    IRB4600,
    JOINT_LIMITS,
    UnreachablePoseError,
    forward_kinematics,
    inverse_kinematics,
    singularity_measure,
)
from vsdrake.kinematics import kernels as kk
from vsdrake.kinematics.ik import _inverse_kinematics_reference
from vsdrake.maps.mimo import (
    ToolModel,
    VisualModel,
    h_jacobian,
    h_map,
    hbar,
    phi,
    points_in_camera_visual,
    psi,
    psi_jacobian,
    tool_points_in_camera,
    tool_view_margin,
)
from vsdrake.models.scene import load_scene
from vsdrake.systems.adaptive import AdaptiveYoulaController

pytestmark = pytest.mark.skipif(not jit.ENABLED, reason="numba is not installed: the reference paths are used")

TOL = 1e-9


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def tool_model(scene):
    return ToolModel.from_scene(scene)


@pytest.fixture(scope="module")
def visual_model(scene):
    return VisualModel.from_scene(scene)


def _reference(fn, *args, **kwargs):
    saved = jit.ENABLED
    jit.ENABLED = False
    try:
        return fn(*args, **kwargs)
    finally:
        jit.ENABLED = saved


def _outcome(fn, *args):
    try:
        return fn(*args)
    except UnreachablePoseError:
        return "unreachable"


def test_single_pose_ik_matches_the_reference_on_random_and_singular_poses():
    rng = np.random.default_rng(17)
    q = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(400, 6))
    q[:40, 4] = 0.0  # wrist singular (Table 3.2, eqs. 3.77-3.80)
    q[40:60, 1], q[40:60, 2] = 0.3, np.pi / 2 - np.arctan2(IRB4600.L4, IRB4600.L3)  # elbow geometry varied
    X = forward_kinematics(q)
    # shoulder singular: the wrist centre on the joint-1 axis (eqs. 3.81-3.82)
    ell = np.hypot(IRB4600.L3, IRB4600.L4)  # q2 = 0 and L4 c3 + L3 s3 = -a1 puts the wrist centre on the axis
    q3 = np.arctan2(IRB4600.L3, IRB4600.L4) - np.arccos(-IRB4600.a1 / ell)
    X_s = forward_kinematics(np.array([0.0, 0.0, q3, 0.3, 0.5, 0.2]))
    assert np.hypot(*(X_s[:2, 3] - IRB4600.Lt * X_s[:2, 2])) < 1e-9
    X_far = np.eye(4)
    X_far[:3, 3] = [5.0, 0.0, 1.0]  # out of reach: both paths raise
    poses = list(X) + [X_s, X_far]
    assert not isinstance(_outcome(inverse_kinematics, X_s, None), str)
    n_checked = 0
    for i, Xi in enumerate(poses):
        q_prev = (q[i] if i < len(q) else np.zeros(6)) + rng.normal(0, 0.05, 6)
        for prev in (None, q_prev):
            fast = _outcome(inverse_kinematics, Xi, prev)
            ref = _outcome(_inverse_kinematics_reference, Xi, prev)
            if isinstance(ref, str) or isinstance(fast, str):
                assert fast == ref
                continue
            np.testing.assert_allclose(fast, ref, atol=TOL, rtol=0)
            n_checked += 1
    assert n_checked >= 800


def test_jacobi_svd_matches_numpy():
    rng = np.random.default_rng(3)
    cases = [rng.normal(size=(6, 6)), rng.normal(size=(9, 6)) * 1e3, rng.normal(size=(3, 3))]
    zero_col = rng.normal(size=(9, 6))
    zero_col[:, 5] = 0.0  # rank 5 (J_H of the two on-axis markers)
    plane = rng.normal(size=(3, 2)) @ rng.normal(size=(2, 3))  # rank 2 (Kabsch of three markers)
    graded = rng.normal(size=(6, 6)) @ np.diag([1.0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5]) @ rng.normal(size=(6, 6))
    for M in cases + [zero_col, plane, graded]:
        U, s, V = kk.svd_kernel(M)
        s_ref = np.linalg.svd(M, compute_uv=False)
        np.testing.assert_allclose(s, s_ref, atol=1e-13 * s_ref[0], rtol=0)
        np.testing.assert_allclose((U * s) @ V.T, M, atol=1e-13 * s_ref[0], rtol=0)
        np.testing.assert_allclose(V.T @ V, np.eye(M.shape[1]), atol=1e-13)
        keep = s > 1e-12 * s[0]
        np.testing.assert_allclose(U[:, keep].T @ U[:, keep], np.eye(int(keep.sum())), atol=1e-12)


def test_forward_maps_and_jacobians_match_the_reference(tool_model, scene):
    rng = np.random.default_rng(5)
    q_target = scene.q_T_target()
    for _ in range(50):
        q = q_target + rng.normal(0, 0.2, 6)
        for fn, kw in (
            (h_map, {"allow_behind": True}),
            (h_jacobian, {}),
            (tool_points_in_camera, {}),
            (tool_view_margin, {}),
        ):
            np.testing.assert_allclose(fn(q, tool_model, **kw), _reference(fn, q, tool_model, **kw), atol=TOL, rtol=0)
        np.testing.assert_allclose(singularity_measure(q), _reference(singularity_measure, q), atol=1e-12, rtol=0)


def test_hbar_matches_the_reference_and_inverts_h(tool_model, scene):
    rng = np.random.default_rng(7)
    q_target = scene.q_T_target()
    for _ in range(50):
        q = q_target + rng.normal(0, 0.05, 6)
        f = h_map(q, tool_model)
        for prior in (None, q + rng.normal(0, 0.02, 6)):
            fast = hbar(f, tool_model, prior, refine=False)
            np.testing.assert_allclose(fast, _reference(hbar, f, tool_model, prior, refine=False), atol=TOL, rtol=0)
            if prior is not None:
                np.testing.assert_allclose(fast, q, atol=1e-8)


def test_visual_maps_and_phi_match_the_reference(visual_model, scene):
    assert visual_model.compiled
    rng = np.random.default_rng(11)
    q_V = scene.q_V_nominal()
    for _ in range(50):
        q = q_V + rng.normal(0, 0.1, 6)
        for fn, kw in (
            (psi, {"allow_behind": True}),
            (psi_jacobian, {}),
            (points_in_camera_visual, {}),
        ):
            np.testing.assert_allclose(
                fn(q, visual_model, **kw), _reference(fn, q, visual_model, **kw), atol=TOL, rtol=0
            )
        f = psi(q, visual_model)
        for prior in (None, q + rng.normal(0, 0.02, 6)):
            fast = phi(f, visual_model, prior, refine=False)
            np.testing.assert_allclose(fast, _reference(phi, f, visual_model, prior, refine=False), atol=TOL, rtol=0)
            if prior is not None:
                np.testing.assert_allclose(fast, q, atol=1e-8)  # phi inverts Psi


def test_visual_bad_inputs_still_raise_the_specific_errors(visual_model, scene):
    q_V = scene.q_V_nominal()
    f = psi(q_V, visual_model)
    bad = f.copy()
    bad[1] = bad[0] + 1.0  # negative disparity
    with pytest.raises(ValueError, match="disparity"):
        phi(bad, visual_model, q_V, refine=False)
    away = q_V + np.array([np.pi, 0, 0, 0, 0, 0])  # the camera turned away from R1..R3
    assert np.isnan(psi(away, visual_model, allow_behind=True)).any()
    with pytest.raises(PointBehindCameraError):
        psi(away, visual_model)
    with pytest.raises(PointBehindCameraError):
        psi_jacobian(away, visual_model)


def test_bad_inputs_still_raise_the_specific_errors(tool_model, scene):
    f = h_map(scene.q_T_target(), tool_model)
    bad = f.copy()
    bad[1] = bad[0] + 1.0  # negative disparity
    with pytest.raises(ValueError, match="disparity"):
        hbar(bad, tool_model, scene.q_T_target(), refine=False)
    with pytest.raises(ValueError, match="non-finite"):
        h_map(np.full(6, np.nan), tool_model)
    with pytest.raises(ValueError, match="q_prior"):
        hbar(f, tool_model, np.full(6, np.nan), refine=False)


@pytest.mark.parametrize("damping_sigma", [None, 0.12, 0.004, 0.0])
@pytest.mark.parametrize("rank", [5, 6])
def test_dls_gain_and_filter_step_match_the_reference(tool_model, scene, rank, damping_sigma):
    law = AdaptiveYoulaLaw()
    rng = np.random.default_rng(11)
    J = h_jacobian(scene.q_T_target(), tool_model)
    J_weak = J @ np.diag([1, 1, 1, 1, 1, 1e-3])  # a weak direction inside eq. (6.34)'s band
    for M in (J, J_weak):
        J_pinv, sigma_min, measure, lam = law.gain_terms(M, rank, damping_sigma)
        inv = dls_inverse(M, rank=rank, damping_sigma=damping_sigma, **law.dls_options)
        np.testing.assert_allclose(J_pinv, inv.J_pinv, atol=TOL * np.abs(inv.J_pinv).max(), rtol=0)
        assert (sigma_min, measure, lam) == pytest.approx((inv.sigma_min, inv.damping_sigma, inv.lam), abs=1e-12)
        x = rng.normal(size=law.n_states)
        e = rng.normal(size=M.shape[0])
        corr = rng.normal(size=6)
        for correction in (None, corr):
            y, x_next = law.advance(x, J_pinv, e, correction)
            x_ref, y_ref, _ = law.step(x, M, e, rank=rank, damping_sigma=damping_sigma, correction=correction)
            np.testing.assert_allclose(y, y_ref, atol=TOL, rtol=0)
            np.testing.assert_allclose(x_next, x_ref, atol=TOL, rtol=0)
        y0, x0 = law.advance(x, None, None)
        np.testing.assert_allclose(y0, law.C @ x, atol=TOL, rtol=0)
        np.testing.assert_allclose(x0, law.A @ x, atol=TOL, rtol=0)


def test_controller_updates_match_with_the_kernels_off(tool_model, scene):
    q_target = scene.q_T_target()
    q = q_target + np.deg2rad([1.0, -0.5, 0.5, 1.0, 0.5, 3.0])
    runs = []
    for enabled in (True, False):
        saved = jit.ENABLED
        jit.ENABLED = enabled
        try:
            dut = AdaptiveYoulaController(tool_model, q_initial=q_target)
            ctx = dut.CreateDefaultContext()
            dut.GetInputPort("desired_features").FixValue(ctx, h_map(q_target, tool_model))
            dut.GetInputPort("features_valid").FixValue(ctx, np.ones(tool_model.n_points))
            state = dut.AllocateDiscreteVariables()
            rows = []
            for k in range(20):  # the tool moving toward the target
                dut.GetInputPort("image_features").FixValue(ctx, h_map(q + (q_target - q) * k / 20, tool_model))
                dut.CalcForcedDiscreteVariableUpdate(ctx, state)
                ctx.SetDiscreteState(state)
                rows.append(np.concatenate([state.get_vector(i).value() for i in range(state.num_groups())]))
            runs.append(np.array(rows))
        finally:
            jit.ENABLED = saved
    np.testing.assert_allclose(runs[0], runs[1], atol=TOL, rtol=0)


@pytest.mark.parametrize("which", ["tool", "visual"])
@pytest.mark.parametrize(
    "options",
    [{}, {"feedback_points": (0, 1)}, {"dls_measure": "features"}, {"limited": True}],
    ids=["default", "two-markers-fed-back", "features-measure", "limited"],
)
def test_one_call_update_equals_the_step_by_step_update(tool_model, visual_model, scene, options, which):
    """controller_update_kernel (one compiled call per update) gives the same bits as the step-by-step compiled path,
    including updates with a lost marker and with features that cannot be estimated (counted, estimate kept)."""
    model, fmap = (tool_model, h_map) if which == "tool" else (visual_model, psi)
    q_target = scene.q_T_target() if which == "tool" else scene.q_V_nominal()
    q = q_target + np.deg2rad([1.0, -0.5, 0.5, 1.0, 0.5, 3.0])
    bad = fmap(q, model)
    bad[1] = bad[0] + 5.0  # u_r > u_l: a negative disparity, the estimate raises
    runs, failures = [], []
    for fused in (True, False):
        dut = AdaptiveYoulaController(model, q_initial=q_target, **options)
        assert dut._fused is not None
        if not fused:
            dut._fused = None
        ctx = dut.CreateDefaultContext()
        dut.GetInputPort("desired_features").FixValue(ctx, fmap(q_target, model))
        if options.get("limited"):
            dut.GetInputPort("reference_correction").FixValue(ctx, np.deg2rad([0.1, -0.2, 0.0, 0.05, 0.0, 0.3]))
        state = dut.AllocateDiscreteVariables()
        rows = []
        for k in range(12):  # the tool moving toward the target; a lost marker at 4, bad features at 7
            valid = np.array([1.0, 0.0 if k == 4 else 1.0, 1.0])
            f = bad if k == 7 else fmap(q + (q_target - q) * k / 12, model)
            dut.GetInputPort("features_valid").FixValue(ctx, valid)
            dut.GetInputPort("image_features").FixValue(ctx, f)
            ctx.SetTime(0.002 * k)
            dut.CalcForcedDiscreteVariableUpdate(ctx, state)
            ctx.SetDiscreteState(state)
            rows.append(np.concatenate([state.get_vector(i).value() for i in range(state.num_groups())]))
        runs.append(np.array(rows))
        failures.append(dut.estimation_failures)
    np.testing.assert_array_equal(runs[0], runs[1])
    assert failures == [1, 1]


def test_no_numba_environment_variable_selects_the_reference_paths():
    env = dict(os.environ, VSDRAKE_NO_NUMBA="1")
    out = subprocess.run(
        [sys.executable, "-c", "import vsdrake.jit as j; print(j.ENABLED)"], env=env, capture_output=True, text=True
    )
    assert out.stdout.strip() == "False", out.stderr


def test_features_lost_matches_the_reference():
    f, valid = np.arange(9.0), np.ones(3)
    for ff, vv in ((f, valid), (np.r_[f[:8], np.nan], valid), (f, np.array([1.0, 0.2, 1.0])), (f, np.full(3, np.nan))):
        assert features_lost(ff, vv) == _reference(features_lost, ff, vv)
