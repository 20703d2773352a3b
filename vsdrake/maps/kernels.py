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
def hbar_kernel(f, q_prev, has_prev, X_TC, markers, cam, geo, limits):
    """hbar without refinement for three or more non-collinear markers: triangulate (eqs. 3.28-3.30),
    register rigidly against the markers (Kabsch), Table 3.2 IK. Returns (q, status): 0 ok, or
    kk.IK_UNREACHABLE / kk.IK_INVALID_POSE / HBAR_BAD_DISPARITY."""
    if has_prev and not kk.finite_pose(q_prev):
        return np.zeros(6), kk.IK_INVALID_POSE
    f_u, f_v, c_u, c_v, b = cam[0], cam[1], cam[2], cam[3], cam[4]
    k = markers.shape[0]
    p_T = np.empty((k, 3))
    for n in range(k):
        u_l, u_r, v = f[3 * n], f[3 * n + 1], f[3 * n + 2]
        disparity = u_l - u_r
        if not (disparity > 0 and math.isfinite(u_l + u_r + v)):
            return np.zeros(6), HBAR_BAD_DISPARITY
        Z = f_u * b / disparity
        X = (u_l + u_r - 2 * c_u) * Z / (2 * f_u)
        Y = (v - c_v) * Z / f_v
        for i in range(3):
            p_T[n, i] = X_TC[i, 0] * X + X_TC[i, 1] * Y + X_TC[i, 2] * Z + X_TC[i, 3]
    # Kabsch (maps.mimo.rigid_registration): R = U diag(1, 1, det) V^T of the cross-covariance
    cA = np.zeros(3)
    cB = np.zeros(3)
    for n in range(k):
        cA += p_T[n]
        cB += markers[n]
    cA /= k
    cB /= k
    H = (p_T - cA).T @ (markers - cB)
    U, _, V = kk.svd_kernel(H)
    # Three markers span a plane: sigma_3 = 0 and u_3 is any unit normal. With u_3 = u_1 x u_2 (det U = 1)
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
    X_TE = np.zeros((4, 4))
    X_TE[:3, :3] = R
    X_TE[:3, 3] = cA - R @ cB
    X_TE[3, 3] = 1.0
    return kk.ik_kernel(X_TE, q_prev, has_prev, geo, limits)
