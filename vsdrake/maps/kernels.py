"""Compiled single-pose camera-and-tool maps: H, J_H and hbar (eqs. 3.146-3.164; issue 17).

The equations of :func:`vsdrake.maps.mimo.h_map`, :func:`~vsdrake.maps.mimo.h_jacobian` and
:func:`~vsdrake.maps.mimo.hbar` (``refine=False``, three non-collinear markers) for one pose, written
for numba (:func:`vsdrake.jit.njit`). The callers validate the inputs and fall back to the NumPy
reference paths (which raise the specific errors) whenever a kernel reports a non-zero status.

``cam = [f_u, f_v, c_u, c_v, baseline, width, height, min_depth, max_depth]`` (:func:`camera_array`).
"""

from __future__ import annotations

import math

import numpy as np

from vsdrake.jit import njit
from vsdrake.kinematics import kernels as kk

__all__ = [
    "camera_array",
    "tool_points_kernel",
    "project_kernel",
    "view_margin_kernel",
    "tool_features_kernel",
    "tool_view_margin_kernel",
    "h_jacobian_kernel",
    "hbar_kernel",
    "kabsch3_kernel",
    "triangulate_kernel",
    "visual_points_kernel",
    "psi_kernel",
    "psi_jacobian_kernel",
    "phi_kernel",
    "HBAR_BAD_DISPARITY",
]

#: hbar_kernel status: a disparity u_l - u_r <= 0 or a non-finite feature (the others: kinematics.kernels.IK_*)
HBAR_BAD_DISPARITY = 3


def camera_array(camera) -> np.ndarray:
    """The :class:`~vsdrake.camera.StereoCamera` constants the kernels read, as a read-only array."""
    c = camera
    a = np.array([c.f_u, c.f_v, c.c_u, c.c_v, c.baseline, c.width, c.height, c.min_depth, c.max_depth], dtype=float)
    a.flags.writeable = False
    return a


@njit
def tool_points_kernel(q, geo, X_CT, markers):
    """P_I^{Vc} of eqs. (3.146)-(3.149): the markers in the camera frame, X_CE = X_CT X_TE(q), (k, 3), and
    whether q is finite (else the caller's reference path raises)."""
    finite = kk.finite_pose(q)
    X_TE = kk.fk_kernel(q, geo)
    X_CE = X_CT @ X_TE
    k = markers.shape[0]
    p = np.empty((k, 3))
    for n in range(k):
        for i in range(3):
            p[n, i] = X_CE[i, 0] * markers[n, 0] + X_CE[i, 1] * markers[n, 1] + X_CE[i, 2] * markers[n, 2] + X_CE[i, 3]
    return p, finite


@njit
def project_kernel(p_C, cam):
    """Stereo projection [u_l, u_r, v] (eqs. 3.21-3.25), stacked (3k,); a point with Z <= 0 gives NaN."""
    f_u, f_v, c_u, c_v, half_b = cam[0], cam[1], cam[2], cam[3], 0.5 * cam[4]
    k = p_C.shape[0]
    out = np.empty(3 * k)
    for n in range(k):
        X, Y, Z = p_C[n, 0], p_C[n, 1], p_C[n, 2]
        inv_z = 1.0 / Z if Z > 0 else np.nan
        out[3 * n] = f_u * (X + half_b) * inv_z + c_u
        out[3 * n + 1] = f_u * (X - half_b) * inv_z + c_u
        out[3 * n + 2] = f_v * Y * inv_z + c_v
    return out


@njit
def tool_features_kernel(q, geo, X_CT, markers, cam):
    """H(q) with markers behind the camera as NaN (``h_map(..., allow_behind=True)``): tool_points_kernel then
    project_kernel in one call. Returns (features (3k,), whether q is finite)."""
    p_C, finite = tool_points_kernel(q, geo, X_CT, markers)
    return project_kernel(p_C, cam), finite


@njit
def tool_view_margin_kernel(q, geo, X_CT, markers, cam):
    """:func:`view_margin_kernel` of the tool markers at q in one call; (margin, whether q is finite)."""
    p_C, finite = tool_points_kernel(q, geo, X_CT, markers)
    return view_margin_kernel(p_C, cam), finite


@njit
def view_margin_kernel(p_C, cam):
    """:meth:`StereoCamera.view_margin` (px to the nearest image border or depth limit, -1e6 if behind)."""
    f_u, f_v, c_u, c_v, half_b = cam[0], cam[1], cam[2], cam[3], 0.5 * cam[4]
    hi_u, hi_v, z_min, z_max = cam[5] - 0.5, cam[6] - 0.5, cam[7], cam[8]
    m = math.inf
    for n in range(p_C.shape[0]):
        X, Y, Z = p_C[n, 0], p_C[n, 1], p_C[n, 2]
        if not Z > 0:
            return -1e6
        u_l = f_u * (X + half_b) / Z + c_u
        u_r = f_u * (X - half_b) / Z + c_u
        v = f_v * Y / Z + c_v
        m = min(m, u_r + 0.5, hi_u - u_l, v + 0.5, hi_v - v, f_u * (Z - z_min), f_u * (z_max - Z))
    return m if math.isfinite(m) else -1e6


@njit
def h_jacobian_kernel(q, geo, dh, X_CT, markers, cam):
    """J_H = dH/dq (3k, 6): dp_I/dq = Jv - [r]x Jw in T (v_I = v_E + w x r), rotated to C, times the
    projection Jacobian. Returns (J_H, ok); ok is False if q is not finite or a marker has Z <= 0."""
    ok = kk.finite_pose(q)
    X_TE = kk.fk_kernel(q, geo)
    J = kk.jacobian_kernel(q, dh)
    f_u, f_v, half_b = cam[0], cam[1], 0.5 * cam[4]
    k = markers.shape[0]
    out = np.zeros((3 * k, 6))
    r = np.empty(3)
    dp_T = np.empty((3, 6))
    for n in range(k):
        for i in range(3):
            r[i] = X_TE[i, 0] * markers[n, 0] + X_TE[i, 1] * markers[n, 1] + X_TE[i, 2] * markers[n, 2]
        # [r]x Jw, row by row
        for c in range(6):
            wx, wy, wz = J[3, c], J[4, c], J[5, c]
            dp_T[0, c] = J[0, c] - (-r[2] * wy + r[1] * wz)
            dp_T[1, c] = J[1, c] - (r[2] * wx - r[0] * wz)
            dp_T[2, c] = J[2, c] - (-r[1] * wx + r[0] * wy)
        p = np.empty(3)
        for i in range(3):
            p[i] = (
                X_CT[i, 0] * (r[0] + X_TE[0, 3])
                + X_CT[i, 1] * (r[1] + X_TE[1, 3])
                + X_CT[i, 2] * (r[2] + X_TE[2, 3])
                + X_CT[i, 3]
            )
        X, Y, Z = p[0], p[1], p[2]
        if not Z > 0:
            ok = False
        for c in range(6):
            dx = X_CT[0, 0] * dp_T[0, c] + X_CT[0, 1] * dp_T[1, c] + X_CT[0, 2] * dp_T[2, c]
            dy = X_CT[1, 0] * dp_T[0, c] + X_CT[1, 1] * dp_T[1, c] + X_CT[1, 2] * dp_T[2, c]
            dz = X_CT[2, 0] * dp_T[0, c] + X_CT[2, 1] * dp_T[1, c] + X_CT[2, 2] * dp_T[2, c]
            out[3 * n, c] = f_u / Z * dx - f_u * (X + half_b) / Z**2 * dz
            out[3 * n + 1, c] = f_u / Z * dx - f_u * (X - half_b) / Z**2 * dz
            out[3 * n + 2, c] = f_v / Z * dy - f_v * Y / Z**2 * dz
    return out, ok


@njit
def kabsch3_kernel(p_A, p_B):
    """X_AB minimising sum |p_A - X_AB p_B|^2 for three points (maps.mimo.rigid_registration; Kabsch:
    R = U diag(1, 1, det) V^T of the cross-covariance)."""
    k = p_A.shape[0]
    cA = np.zeros(3)
    cB = np.zeros(3)
    for n in range(k):
        cA += p_A[n]
        cB += p_B[n]
    cA /= k
    cB /= k
    H = (p_A - cA).T @ (p_B - cB)
    U, _, V = kk.svd_kernel(H)
    # Three points span a plane: sigma_3 = 0 and u_3 is any unit normal. With u_3 = u_1 x u_2 (det U = 1)
    # the rotation U diag(1, 1, det(U V^T)) V^T of the reference is U diag(1, 1, det V) V^T, the same R.
    U[0, 2] = U[1, 0] * U[2, 1] - U[2, 0] * U[1, 1]
    U[1, 2] = U[2, 0] * U[0, 1] - U[0, 0] * U[2, 1]
    U[2, 2] = U[0, 0] * U[1, 1] - U[1, 0] * U[0, 1]
    det_V = (
        V[0, 0] * (V[1, 1] * V[2, 2] - V[1, 2] * V[2, 1])
        - V[0, 1] * (V[1, 0] * V[2, 2] - V[1, 2] * V[2, 0])
        + V[0, 2] * (V[1, 0] * V[2, 1] - V[1, 1] * V[2, 0])
    )
    d = 1.0 if det_V > 0 else -1.0
    R = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            R[i, j] = U[i, 0] * V[j, 0] + U[i, 1] * V[j, 1] + d * U[i, 2] * V[j, 2]
    X = np.zeros((4, 4))
    X[:3, :3] = R
    X[:3, 3] = cA - R @ cB
    X[3, 3] = 1.0
    return X


@njit
def triangulate_kernel(f, cam):
    """M^-1 (eqs. 3.28-3.30) of stacked features (3k,) -> p_C (k, 3), and False if a disparity u_l - u_r <= 0 or
    a feature is not finite (the caller's reference path then raises)."""
    f_u, f_v, c_u, c_v, b = cam[0], cam[1], cam[2], cam[3], cam[4]
    k = f.shape[0] // 3
    p = np.empty((k, 3))
    for n in range(k):
        u_l, u_r, v = f[3 * n], f[3 * n + 1], f[3 * n + 2]
        disparity = u_l - u_r
        if not (disparity > 0 and math.isfinite(u_l + u_r + v)):
            return p, False
        Z = f_u * b / disparity
        p[n, 0] = (u_l + u_r - 2 * c_u) * Z / (2 * f_u)
        p[n, 1] = (v - c_v) * Z / f_v
        p[n, 2] = Z
    return p, True


@njit
def visual_points_kernel(q, geo, X_EC, p_VR):
    """P_R^{Vc} of eqs. (3.121)-(3.123): R1..R3 in the camera at q_V, p_C = R_VC^T p + (-R_VC^T o_C) with
    X_VC = X_VE(q) X_EC, (n, 3); and whether q is finite."""
    finite = kk.finite_pose(q)
    X_VC = kk.fk_kernel(q, geo) @ X_EC
    t = np.empty(3)
    for i in range(3):
        t[i] = -(X_VC[0, i] * X_VC[0, 3] + X_VC[1, i] * X_VC[1, 3] + X_VC[2, i] * X_VC[2, 3])
    n = p_VR.shape[0]
    p = np.empty((n, 3))
    for k in range(n):
        for i in range(3):
            p[k, i] = X_VC[0, i] * p_VR[k, 0] + X_VC[1, i] * p_VR[k, 1] + X_VC[2, i] * p_VR[k, 2] + t[i]
    return p, finite


@njit
def psi_kernel(q, geo, X_EC, p_VR, cam):
    """Psi(q_V) (eqs. 3.125-3.129), markers behind the camera as NaN: (features (3n,), whether q is finite)."""
    p_C, finite = visual_points_kernel(q, geo, X_EC, p_VR)
    return project_kernel(p_C, cam), finite


@njit
def psi_jacobian_kernel(q, geo, dh, X_EC, p_VR, cam):
    """J_Psi = dPsi/dq_V (3n, 6): a fixed point seen from a moving camera, dp_C/dq = R_CV ([p - o_C]x Jw - Jv_C)
    with Jv_C = Jv - [r_EC]x Jw, times the projection Jacobian. Returns (J_Psi, ok); ok is False if q is not
    finite or a marker has Z <= 0."""
    ok = kk.finite_pose(q)
    X_VE = kk.fk_kernel(q, geo)
    J = kk.jacobian_kernel(q, dh)
    X_VC = X_VE @ X_EC
    r = np.empty(3)
    for i in range(3):
        r[i] = X_VC[i, 3] - X_VE[i, 3]
    Jv_C = np.empty((3, 6))
    for c in range(6):
        wx, wy, wz = J[3, c], J[4, c], J[5, c]
        Jv_C[0, c] = J[0, c] - (r[1] * wz - r[2] * wy)
        Jv_C[1, c] = J[1, c] - (r[2] * wx - r[0] * wz)
        Jv_C[2, c] = J[2, c] - (r[0] * wy - r[1] * wx)
    f_u, f_v, half_b = cam[0], cam[1], 0.5 * cam[4]
    n = p_VR.shape[0]
    out = np.zeros((3 * n, 6))
    rel = np.empty(3)
    d = np.empty(3)
    for k in range(n):
        for i in range(3):
            rel[i] = p_VR[k, i] - X_VC[i, 3]
        X = X_VC[0, 0] * rel[0] + X_VC[1, 0] * rel[1] + X_VC[2, 0] * rel[2]
        Y = X_VC[0, 1] * rel[0] + X_VC[1, 1] * rel[1] + X_VC[2, 1] * rel[2]
        Z = X_VC[0, 2] * rel[0] + X_VC[1, 2] * rel[1] + X_VC[2, 2] * rel[2]
        if not Z > 0:
            ok = False
        for c in range(6):
            wx, wy, wz = J[3, c], J[4, c], J[5, c]
            d[0] = (rel[1] * wz - rel[2] * wy) - Jv_C[0, c]
            d[1] = (rel[2] * wx - rel[0] * wz) - Jv_C[1, c]
            d[2] = (rel[0] * wy - rel[1] * wx) - Jv_C[2, c]
            dx = X_VC[0, 0] * d[0] + X_VC[1, 0] * d[1] + X_VC[2, 0] * d[2]
            dy = X_VC[0, 1] * d[0] + X_VC[1, 1] * d[1] + X_VC[2, 1] * d[2]
            dz = X_VC[0, 2] * d[0] + X_VC[1, 2] * d[1] + X_VC[2, 2] * d[2]
            out[3 * k, c] = f_u / Z * dx - f_u * (X + half_b) / Z**2 * dz
            out[3 * k + 1, c] = f_u / Z * dx - f_u * (X - half_b) / Z**2 * dz
            out[3 * k + 2, c] = f_v / Z * dy - f_v * Y / Z**2 * dz
    return out, ok


@njit
def phi_kernel(f, q_prev, has_prev, X_CE, p_VR, cam, geo, limits):
    """phi without refinement (eqs. 3.134-3.140): triangulate R1..R3, register them against P_R^V (Kabsch),
    X_VE = X_VC X_CE, Table 3.2 IK. Returns (q, status): 0 ok, or kk.IK_UNREACHABLE / kk.IK_INVALID_POSE /
    HBAR_BAD_DISPARITY."""
    if has_prev and not kk.finite_pose(q_prev):
        return np.zeros(6), kk.IK_INVALID_POSE
    p_C, good = triangulate_kernel(f, cam)
    if not good:
        return np.zeros(6), HBAR_BAD_DISPARITY
    X_VE = kabsch3_kernel(p_VR, p_C) @ X_CE
    return kk.ik_kernel(X_VE, q_prev, has_prev, geo, limits)


@njit
def hbar_kernel(f, q_prev, has_prev, X_TC, markers, cam, geo, limits):
    """hbar without refinement for three or more non-collinear markers: triangulate (eqs. 3.28-3.30),
    register rigidly against the markers (Kabsch), Table 3.2 IK. Returns (q, status): 0 ok, or
    kk.IK_UNREACHABLE / kk.IK_INVALID_POSE / HBAR_BAD_DISPARITY."""
    if has_prev and not kk.finite_pose(q_prev):
        return np.zeros(6), kk.IK_INVALID_POSE
    p_C, good = triangulate_kernel(f, cam)
    if not good:
        return np.zeros(6), HBAR_BAD_DISPARITY
    k = markers.shape[0]
    p_T = np.empty((k, 3))
    for n in range(k):
        X, Y, Z = p_C[n, 0], p_C[n, 1], p_C[n, 2]
        for i in range(3):
            p_T[n, i] = X_TC[i, 0] * X + X_TC[i, 1] * Y + X_TC[i, 2] * Z + X_TC[i, 3]
    X_TE = kabsch3_kernel(p_T, markers)
    return kk.ik_kernel(X_TE, q_prev, has_prev, geo, limits)
