"""Compiled per-update algebra of the adaptive controller: SVD + smooth DLS, and the filter step (issue 17).

The equations of :func:`vsdrake.control.adaptive.dls_inverse` (eqs. 6.30-6.35) and of
:meth:`~vsdrake.control.adaptive.AdaptiveYoulaLaw.step`, written for numba (:func:`vsdrake.jit.njit`).
The law validates its options once; a kernel reports a non-zero status where the reference path would
raise, and the caller then runs the reference path.
"""

from __future__ import annotations

import math

import numpy as np

from vsdrake.jit import njit
from vsdrake.kinematics import kernels as kk
from vsdrake.maps import kernels as mk

__all__ = [
    "smooth_damping_kernel",
    "dls_gain_kernel",
    "filter_step_kernel",
    "features_lost_kernel",
    "controller_update_kernel",
]


@njit
def smooth_damping_kernel(s, lambda_max, delta, sigma_th):
    """Eq. (6.34): 0 above sigma_th + delta, lambda_max below sigma_th, linear in between."""
    if s > sigma_th + delta:
        return 0.0
    if s <= sigma_th:
        return lambda_max
    return lambda_max * (1.0 - (s - sigma_th) / delta)


@njit
def dls_gain_kernel(J, rank, lambda_max, delta, sigma_th, sigma_scale, has_measure, damping_sigma, guard):
    """(J_pinv, sigma_min, damping_sigma used, lambda, ok) of eqs. (6.30)-(6.34), as ``dls_inverse``.

    ``sigma_scale`` <= 0: sigma_1 of J. ``has_measure``: eq. (6.34) at ``damping_sigma`` (the arm's
    measure), with the camera-side guard ``guard = (sigma_th, delta)`` on J's own sigma_min / sigma_1.
    """
    n_out, n_in = J.shape
    J_pinv = np.zeros((n_in, n_out))
    for i in range(n_out):
        for j in range(n_in):
            if not math.isfinite(J[i, j]):
                return J_pinv, 0.0, 0.0, 0.0, False
    U, s, V = kk.svd_kernel(J)  # eq. (6.30), thin: only the first ``rank`` columns are used
    scale = s[0] if sigma_scale <= 0 else sigma_scale
    if scale == 0:
        return J_pinv, 0.0, 0.0, 0.0, False
    sigma_min = s[rank - 1] / scale
    measure = damping_sigma if has_measure else sigma_min
    if not (math.isfinite(measure) and measure >= 0):
        return J_pinv, sigma_min, measure, 0.0, False
    lam = smooth_damping_kernel(measure, lambda_max, delta, sigma_th)
    if has_measure:
        lam = max(lam, smooth_damping_kernel(sigma_min, lambda_max, guard[1], guard[0]))
    lam_abs = lam * scale
    for k in range(rank):  # eq. (6.32): g_k = sigma_k / (sigma_k^2 + lambda^2), 0/0 -> 0
        g = s[k] / (s[k] ** 2 + lam_abs**2) if s[k] > 0 else 0.0
        for i in range(n_in):
            vg = V[i, k] * g
            for j in range(n_out):
                J_pinv[i, j] += vg * U[j, k]
    return J_pinv, sigma_min, measure, lam, True


@njit
def filter_step_kernel(A, B, C, D, x, J_pinv, error, lost, correction, has_correction):
    """One update of q_fb = C_d(z)[J_DLS^+ e]: u = J_pinv e (0 if ``lost``), y = C x + D u,
    x+ = A x + B (u + D^-1 correction). Returns (y, x+)."""
    n = D.shape[0]
    u = np.zeros(n) if lost else J_pinv @ error
    y = C @ x + D @ u
    if has_correction:
        v = u.copy()
        for i in range(n):
            v[i] += correction[i] / D[i, i]
    else:
        v = u
    return y, A @ x + B @ v


@njit
def features_lost_kernel(features, valid):
    """Any ``valid`` entry < 0.5 or any feature not finite: the update has no measurement."""
    for v in valid:
        if v < 0.5:
            return True
    for v in features:
        if not math.isfinite(v):
            return True
    return False


@njit
def controller_update_kernel(
    visual,
    f,
    valid,
    desired,
    q_prev,
    x,
    X_estimate,
    X_jacobian,
    points,
    cam,
    geo,
    dh,
    limits,
    weights,
    rank,
    kinematic,
    length,
    lambda_max,
    delta,
    sigma_th,
    sigma_scale,
    guard,
    A,
    B,
    C,
    D,
    correction,
    has_correction,
):
    """One whole update of the adaptive controller (Figs. 6.3 / 6.7) in one call: the kernels above and in
    :mod:`vsdrake.maps.kernels`, in the order ``AdaptiveYoulaController`` calls them one by one.

    The estimate without refinement: hbar (eqs. 3.158-3.164; ``X_estimate`` = X_TC, ``points`` the tool markers)
    or, with ``visual``, phi (eqs. 3.134-3.140; X_CE, R1..R3); the Jacobian J_H (``X_jacobian`` = X_CT) or J_Psi
    (X_EC), its rows times ``weights`` (the fed-back markers); eq. (6.34)'s measure (the arm's singularity measure
    if ``kinematic``, else J's own); SVD + DLS (eqs. 6.30-6.34) and the filter step. Returns (q_estimate,
    q_feedback, x+, lost, sigma_min, measure, lambda, status); status 0: done, else the caller runs the
    step-by-step path (which raises or counts the failed estimate exactly as before). With ``lost`` the estimate
    is kept and the filter gets zero input.
    """
    n = D.shape[0]
    if features_lost_kernel(f, valid):
        y, x_next = filter_step_kernel(A, B, C, D, x, np.zeros((n, 1)), np.zeros(1), True, correction, has_correction)
        return q_prev.copy(), y, x_next, True, 0.0, 0.0, 0.0, 0
    if visual:
        q_est, status = mk.phi_kernel(f, q_prev, True, X_estimate, points, cam, geo, limits)
    else:
        q_est, status = mk.hbar_kernel(f, q_prev, True, X_estimate, points, cam, geo, limits)
    if status != 0:
        return q_prev.copy(), np.zeros(n), x.copy(), False, 0.0, 0.0, 0.0, 1
    if visual:
        J, ok = mk.psi_jacobian_kernel(q_est, geo, dh, X_jacobian, points, cam)
    else:
        J, ok = mk.h_jacobian_kernel(q_est, geo, dh, X_jacobian, points, cam)
    if not ok:
        return q_prev.copy(), np.zeros(n), x.copy(), False, 0.0, 0.0, 0.0, 2
    for i in range(J.shape[0]):
        for j in range(J.shape[1]):
            J[i, j] = weights[i] * J[i, j]
    measure = kk.singularity_measure_kernel(q_est, dh, length) if kinematic else 0.0
    J_pinv, sigma_min, measure, lam, ok = dls_gain_kernel(
        J, rank, lambda_max, delta, sigma_th, sigma_scale, kinematic, measure, guard
    )
    if not ok:
        return q_prev.copy(), np.zeros(n), x.copy(), False, 0.0, 0.0, 0.0, 3
    error = desired - f
    y, x_next = filter_step_kernel(A, B, C, D, x, J_pinv, error, False, correction, has_correction)
    return q_est, y, x_next, False, sigma_min, measure, lam, 0
