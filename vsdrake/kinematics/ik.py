"""Closed-form inverse kinematics of the IRB 4600 (dissertation section 3.4).

The eight branches (4 arm x 2 wrist, eqs. 3.57-3.66) are computed for a whole
batch of poses at once. Branch order along the ``8`` axis:

====  ===========  =====
index arm          wrist
====  ===========  =====
0     right-above  q5>0
1     right-above  q5<0
2     right-below  q5>0
3     right-below  q5<0
4     left-above   q5>0
5     left-above   q5<0
6     left-below   q5>0
7     left-below   q5<0
====  ===========  =====

"Right" is the dissertation's shoulder-front configuration (eq. 3.60.A:
q1 = atan2(Py, Px)); "above" is elbow-up (eq. 3.62.A: q3 = acos(c) - gamma).

Singular poses are resolved by Table 3.2: at the wrist singularity (q5 = 0)
the target-generation rule sets q4 = 0 and q6 = delta (eqs. 3.77-3.78); at the
shoulder singularity (wrist centre on the joint-1 axis) q1 = 0 (eq. 3.81). With
a previous estimate, :func:`inverse_kinematics` keeps q4 = q4_prev and
q1 = q1_prev instead (eqs. 3.79, 3.80, 3.82).
"""

from __future__ import annotations

import math

import numpy as np

import vsdrake.jit as jit
from vsdrake.errors import VsdrakeError
from vsdrake.kinematics.dh import (
    IRB4600,
    InvalidJointError,
    RobotParameters,
    float_array,
    forward_kinematics,
    validate_q,
)
from vsdrake.kinematics.kernels import IK_OK, ik_kernel, robot_arrays

__all__ = [
    "UnreachablePoseError",
    "InvalidPoseError",
    "BRANCH_NAMES",
    "WRIST_SINGULAR_TOL",
    "SHOULDER_SINGULAR_TOL",
    "ik_branches",
    "all_ik_solutions",
    "inverse_kinematics",
    "wrap_to_pi",
]

BRANCH_NAMES = tuple(
    f"{arm}/{wrist}" for arm in ("right-above", "right-below", "left-above", "left-below") for wrist in ("q5>0", "q5<0")
)

#: |sin q5| below which the wrist is treated as singular (Table 3.2, eq. 3.70).
WRIST_SINGULAR_TOL = 1e-9
#: Horizontal distance (m) of the wrist centre from the joint-1 axis below which
#: the shoulder is treated as singular (eq. 3.74).
SHOULDER_SINGULAR_TOL = 1e-9
#: Tolerance on the law-of-cosines argument at full extension (eq. 3.68).
_ELBOW_TOL = 1e-12
#: Joint-limit tolerance (rad).
_LIMIT_TOL = 1e-9


class InvalidPoseError(VsdrakeError, ValueError):
    """Raised for a pose that is not a finite homogeneous transform of shape (..., 4, 4)."""


class UnreachablePoseError(VsdrakeError, ValueError):
    """Raised when no IK branch reaches the pose within the Table A.2 joint limits."""


def wrap_to_pi(x):
    """Wrap angles into (-pi, pi]."""
    x = np.asarray(x, dtype=float)
    y = np.mod(x + np.pi, 2 * np.pi) - np.pi
    return np.where(y == -np.pi, np.pi, y)


#: How far a homogeneous transform's bottom row may be from [0, 0, 0, 1] (rounding only).
_BOTTOM_TOL = 1e-9


def _validate_pose(X) -> np.ndarray:
    X = float_array(X, InvalidPoseError, "pose (shape (..., 4, 4))")
    if X.ndim < 2 or X.shape[-2:] != (4, 4):
        raise InvalidPoseError(f"pose must have shape (..., 4, 4); got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise InvalidPoseError("pose contains non-finite values (NaN or inf)")
    bottom = X[..., 3, :]
    if np.any(np.abs(bottom - [0.0, 0.0, 0.0, 1.0]) > _BOTTOM_TOL):
        raise InvalidPoseError(
            "pose is not a homogeneous transform: its bottom row must be [0, 0, 0, 1]; got "
            f"{np.array2string(bottom.reshape(-1, 4)[np.argmax(np.abs(bottom.reshape(-1, 4) - [0, 0, 0, 1]).max(-1))])}"
        )
    R = X[..., :3, :3]
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    det = np.linalg.det(R)
    if np.any(err > 1e-6) or np.any(det < 0):
        raise InvalidPoseError(
            "pose rotation block is not a proper rotation (|R^T R - I| up to "
            f"{float(np.max(err)):.3g}, det min {float(np.min(det)):.6f}); "
            "orthonormalise it first"
        )
    return X


def _arm_solutions(P, params: RobotParameters):
    """Four (q1, q2, q3) solutions for wrist centres P (..., 3) -> (..., 4, 3), valid mask (..., 4)."""
    p = params
    rho = np.hypot(P[..., 0], P[..., 1])
    shoulder_singular = rho < SHOULDER_SINGULAR_TOL
    # Eq. (3.60): right q1 = atan2(Py, Px); at the shoulder singularity q1 = 0 (eq. 3.81).
    q1_right = np.where(shoulder_singular, 0.0, np.arctan2(P[..., 1], P[..., 0]))
    q1_left = wrap_to_pi(q1_right - np.pi)
    Z = P[..., 2] - p.L1
    ell, gamma = p.forearm, p.forearm_angle
    out = np.empty(P.shape[:-1] + (4, 3))
    ok = np.empty(P.shape[:-1] + (4,), dtype=bool)
    for side, (q1, r) in enumerate(((q1_right, rho - p.a1), (q1_left, -rho - p.a1))):
        # Law of cosines on the shoulder-elbow-wrist triangle (eqs. 3.61-3.62).
        c = (r * r + Z * Z - p.L2 * p.L2 - ell * ell) / (2 * p.L2 * ell)
        reach_ok = np.abs(c) <= 1 + _ELBOW_TOL
        phi_abs = np.arccos(np.clip(c, -1.0, 1.0))
        for elbow, phi in enumerate((phi_abs, -phi_abs)):  # above, below
            q3 = phi - gamma
            # r = L2 sin q2 + ell sin(q2 + phi), Z = L2 cos q2 + ell cos(q2 + phi)
            q2 = np.arctan2(r, Z) - np.arctan2(ell * np.sin(phi), p.L2 + ell * np.cos(phi))
            k = 2 * side + elbow
            out[..., k, 0] = q1
            out[..., k, 1] = wrap_to_pi(q2)
            out[..., k, 2] = wrap_to_pi(q3)
            ok[..., k] = reach_ok
    return out, ok


def _rot03(q123):
    """R_03 for arm solutions (..., 3) -> (..., 3, 3)."""
    c1, s1 = np.cos(q123[..., 0]), np.sin(q123[..., 0])
    q23 = q123[..., 1] + q123[..., 2]
    c23, s23 = np.cos(q23), np.sin(q23)
    R = np.zeros(q123.shape[:-1] + (3, 3))
    R[..., 0, 0] = c1 * s23
    R[..., 1, 0] = s1 * s23
    R[..., 2, 0] = c23
    R[..., 0, 1] = s1
    R[..., 1, 1] = -c1
    R[..., 0, 2] = c1 * c23
    R[..., 1, 2] = s1 * c23
    R[..., 2, 2] = -s23
    return R


def _wrist_solutions(R36, q4_singular):
    """Two (q4, q5, q6) sets from R_36 = Rz(q4) Ry(-q5) Rz(q6 + pi), eqs. (3.63)-(3.65).

    Returns (..., 2, 3) and the wrist-singular mask (...,).
    """
    c5 = np.clip(R36[..., 2, 2], -1.0, 1.0)
    s5 = np.hypot(R36[..., 0, 2], R36[..., 1, 2])
    singular = s5 < WRIST_SINGULAR_TOL
    q5 = np.arctan2(s5, c5)  # in [0, pi], eq. (3.64.A)
    q4 = np.arctan2(-R36[..., 1, 2], -R36[..., 0, 2])  # eq. (3.63.A)
    q6 = np.arctan2(-R36[..., 2, 1], R36[..., 2, 0]) - np.pi  # eq. (3.65.A)
    # Singular wrist (eqs. 3.76-3.80): R36 = Rz(q4 + q6 + pi) when q5 = 0.
    delta = np.arctan2(R36[..., 1, 0], R36[..., 0, 0]) - np.pi
    q4 = np.where(singular, q4_singular, q4)
    q6 = np.where(singular, delta - q4_singular, q6)
    q5 = np.where(singular, 0.0, q5)
    out = np.empty(R36.shape[:-2] + (2, 3))
    out[..., 0, 0] = wrap_to_pi(q4)
    out[..., 0, 1] = q5
    out[..., 0, 2] = wrap_to_pi(q6)
    # Second set (eqs. 3.63.B-3.65.B): {q4 + pi, -q5, q6 + pi}. At the
    # singularity it coincides with the first.
    out[..., 1, 0] = np.where(singular, out[..., 0, 0], wrap_to_pi(q4 + np.pi))
    out[..., 1, 1] = -q5
    out[..., 1, 2] = np.where(singular, out[..., 0, 2], wrap_to_pi(q6 + np.pi))
    return out, singular


def _within_limits(q, limits):
    lo, hi = limits[:, 0], limits[:, 1]
    return np.all((q >= lo - _LIMIT_TOL) & (q <= hi + _LIMIT_TOL), axis=-1)


def _fold_into_limits(q, limits):
    """For joints whose range spans exactly 2*pi or less, pick the 2*pi-equivalent within limits.

    Joint 1 ([-180, 180]) and joint 3 ([-180, 75]) can need -pi instead of +pi.
    """
    q = q.copy()
    for j in (0, 1, 2, 4):
        lo, hi = limits[j]
        alt = q[..., j] - 2 * np.pi
        use_alt = (q[..., j] > hi + _LIMIT_TOL) & (alt >= lo - _LIMIT_TOL)
        q[..., j] = np.where(use_alt, alt, q[..., j])
    return q


def _branches_raw(X, params, q4_singular=0.0):
    """All 8 branches without limit masking: (..., 8, 6), reach mask, wrist/shoulder masks."""
    P = X[..., :3, 3] - params.Lt * X[..., :3, 2]  # eqs. (3.57)-(3.59)
    arm, reach_ok = _arm_solutions(P, params)  # (..., 4, 3)
    R = X[..., None, :3, :3]
    R36 = np.swapaxes(_rot03(arm), -1, -2) @ R  # (..., 4, 3, 3)
    q4s = np.asarray(q4_singular, dtype=float)[..., None]
    wrist, wrist_singular = _wrist_solutions(R36, q4s)  # (..., 4, 2, 3)
    q = np.concatenate([np.repeat(arm[..., :, None, :], 2, axis=-2), wrist], axis=-1)
    q = q.reshape(X.shape[:-2] + (8, 6))
    reach8 = np.repeat(reach_ok, 2, axis=-1)
    rho = np.hypot(P[..., 0], P[..., 1])
    return q, reach8, np.repeat(wrist_singular, 2, axis=-1), rho < SHOULDER_SINGULAR_TOL


def ik_branches(X_0E, params: RobotParameters = IRB4600) -> np.ndarray:
    """All eight IK branches for a batch of poses.

    Parameters
    ----------
    X_0E : array_like (..., 4, 4)
        Poses of the ``ee`` frame (D-H frame 6) in the base frame.

    Returns
    -------
    ndarray (..., 8, 6)
        Joint angles in radians, reported in (-pi, pi] (joint 3 may be -pi);
        rows are NaN where the branch does not exist (out of reach) or violates
        the Table A.2 limits. Singular poses follow the target-generation rules
        of Table 3.2 (q4 = 0, q1 = 0).
    """
    X = _validate_pose(X_0E)
    q, reach, _, _ = _branches_raw(X, params)
    q = _fold_into_limits(q, params.joint_limits)
    ok = reach & _within_limits(q, params.joint_limits)
    return np.where(ok[..., None], q, np.nan)


def all_ik_solutions(X_0E, params: RobotParameters = IRB4600, *, unique_tol: float = 1e-9) -> np.ndarray:
    """The valid, distinct IK branches for one pose, shape (k, 6), k <= 8.

    Branches that coincide (at singular poses) are reported once. Raises
    :class:`UnreachablePoseError` if none is valid.
    """
    X = _validate_pose(X_0E)
    if X.shape != (4, 4):
        raise InvalidPoseError(f"all_ik_solutions takes one pose of shape (4, 4); got {X.shape}")
    q = ik_branches(X, params)
    q = q[np.all(np.isfinite(q), axis=-1)]
    if len(q) == 0:
        raise UnreachablePoseError(_unreachable_message(X, params))
    keep = []
    for row in q:
        if not any(np.max(np.abs(wrap_to_pi(row - k))) < unique_tol for k in keep):
            keep.append(row)
    return np.array(keep)


def _unreachable_message(X, params) -> str:
    P = X[..., :3, 3] - params.Lt * X[..., :3, 2]
    rho = float(np.hypot(P[0], P[1]))
    Z = float(P[2] - params.L1)
    dist_front = float(np.hypot(rho - params.a1, Z))
    dist_back = float(np.hypot(-rho - params.a1, Z))
    reach = params.max_reach
    inner = abs(params.L2 - params.forearm)
    if min(dist_front, dist_back) > reach + 1e-12 or max(dist_front, dist_back) < inner - 1e-12:
        return (
            f"pose is outside the workspace: wrist centre {np.round(P, 4).tolist()} m is "
            f"{min(dist_front, dist_back):.4f} m from the shoulder, beyond the maximum reach "
            f"{reach:.4f} m (eq. 4.48)"
        )
    q, reach_ok, _, _ = _branches_raw(X, params)
    q = _fold_into_limits(q, params.joint_limits)
    lines = []
    for k in range(8):
        if not reach_ok[k]:
            lines.append(f"{BRANCH_NAMES[k]}: out of reach")
            continue
        lo, hi = params.joint_limits[:, 0], params.joint_limits[:, 1]
        bad = [
            f"q{j + 1}={np.rad2deg(q[k, j]):.2f} deg not in [{np.rad2deg(lo[j]):.0f}, {np.rad2deg(hi[j]):.0f}]"
            for j in range(6)
            if not (lo[j] - _LIMIT_TOL <= q[k, j] <= hi[j] + _LIMIT_TOL)
        ]
        lines.append(f"{BRANCH_NAMES[k]}: " + "; ".join(bad))
    return "pose is within reach but every IK branch violates the Table A.2 joint limits: " + " | ".join(lines)


def _nearest_equivalent(value, prev, lo, hi):
    """The 2*pi-equivalent of ``value`` nearest ``prev`` within [lo, hi] (vectorised)."""
    k = np.round((prev - value) / (2 * np.pi))
    best = None
    best_d = None
    for dk in (-1.0, 0.0, 1.0):
        cand = value + (k + dk) * 2 * np.pi
        inside = (cand >= lo - _LIMIT_TOL) & (cand <= hi + _LIMIT_TOL)
        d = np.where(inside, np.abs(cand - prev), np.inf)
        if best is None:
            best, best_d = cand, d
        else:
            take = d < best_d
            best = np.where(take, cand, best)
            best_d = np.where(take, d, best_d)
    return best, np.isfinite(best_d)


def inverse_kinematics(X_0E, q_prev=None, params: RobotParameters = IRB4600) -> np.ndarray:
    """One IK solution selected by Table 3.2.

    Parameters
    ----------
    X_0E : array_like (4, 4)
        Target pose of the ``ee`` frame in the base frame.
    q_prev : array_like (6,), optional
        Previous joint estimate. Without it (target generation) the
        right-above branch with q5 > 0 is taken (q4 = 0 / q1 = 0 at wrist /
        shoulder singularities, eqs. 3.77-3.81); if that branch violates the
        limits, the first valid branch in :data:`BRANCH_NAMES` order is used.
        With it (estimation) the branch nearest ``q_prev`` is chosen, joints 4
        and 6 are moved to the 2*pi-equivalent nearest ``q_prev`` within
        +-400 deg, and singular joints keep their previous values
        (eqs. 3.79, 3.80, 3.82).

    Raises
    ------
    UnreachablePoseError
        If no branch exists within reach and the joint limits; the message says which.
    """
    if jit.ENABLED and type(X_0E) is np.ndarray and X_0E.shape == (4, 4) and X_0E.dtype == np.float64:
        # compiled kernel (same equations); on any failure the path below raises the specific error
        geo, _, limits = robot_arrays(params)
        if q_prev is None:
            q, status = ik_kernel(X_0E, _NO_PREV, False, geo, limits)
            if status == IK_OK:
                return q
        elif type(q_prev) is np.ndarray and q_prev.shape == (6,) and q_prev.dtype == np.float64:
            if math.isfinite(q_prev[0] + q_prev[1] + q_prev[2] + q_prev[3] + q_prev[4] + q_prev[5]):
                q, status = ik_kernel(X_0E, q_prev, True, geo, limits)
                if status == IK_OK:
                    return q
    return _inverse_kinematics_reference(X_0E, q_prev, params)


_NO_PREV = np.zeros(6)
_NO_PREV.flags.writeable = False


def _inverse_kinematics_reference(X_0E, q_prev=None, params: RobotParameters = IRB4600) -> np.ndarray:
    """:func:`inverse_kinematics` on Python floats (the path without numba, and the one that raises)."""
    X = X_0E if isinstance(X_0E, np.ndarray) else float_array(X_0E, InvalidPoseError, "pose (shape (4, 4))")
    if X.shape != (4, 4):
        _validate_pose(X)
        raise InvalidPoseError(f"inverse_kinematics takes one pose of shape (4, 4); got {X.shape}")
    rows = _check_pose_scalar(X)
    limits = params.joint_limits.tolist()
    if q_prev is None:
        branches, _ = _branches_scalar(rows, params)
        for q, reach in branches:
            if reach and _fold_scalar(q, limits):
                return np.array(q)
        raise UnreachablePoseError(_unreachable_message(np.asarray(X, dtype=float), params))

    try:
        qp = [float(v) for v in q_prev]
    except (TypeError, ValueError):
        qp = None
    if qp is None or len(qp) != 6 or not all(math.isfinite(v) for v in qp):
        q_prev = validate_q(q_prev, "q_prev")  # raises with a specific message
        raise InvalidJointError(f"q_prev must have shape (6,); got {q_prev.shape}")
    # Wrist singularity: q4 = q4_prev, q6 = delta - q4_prev (eqs. 3.79-3.80).
    branches, shoulder_singular = _branches_scalar(rows, params, q4_singular=qp[3])
    if shoulder_singular:
        # Eq. (3.82): keep q1 from the previous estimate.
        branches, _ = _branches_scalar(rows, params, q4_singular=qp[3], q1_fixed=_wrap(qp[0]))
    best, best_d = None, math.inf
    for q, reach in branches:
        if not reach:
            continue
        # 2*pi-equivalents nearest q_prev for the +-400 deg joints 4 and 6.
        for j in (3, 5):
            q[j] = _nearest_equivalent_scalar(q[j], qp[j], limits[j][0], limits[j][1])
        if not _fold_scalar(q, limits):
            continue
        d = sum((a - b) ** 2 for a, b in zip(q, qp))
        if d < best_d:
            best, best_d = q, d
    if best is None:
        raise UnreachablePoseError(_unreachable_message(np.asarray(X, dtype=float), params))
    return np.array(best)


# ---------------------------------------------------------------------------
# Scalar fast path. numpy's per-call overhead dominates for one pose (about
# 170 us for the vectorised path); the same equations on Python floats take a
# fraction of that (benchmarks/bench_ik.py). Tests check both paths agree.
# ---------------------------------------------------------------------------
_TWO_PI = 2 * math.pi


def _wrap(x: float) -> float:
    y = math.fmod(x + math.pi, _TWO_PI)
    if y <= 0.0:
        y += _TWO_PI
    return y - math.pi


def _branches_scalar(X, params: RobotParameters, q4_singular: float = 0.0, q1_fixed=None):
    """The eight branches of one pose as a list of (q list, reachable)."""
    p = params
    (r00, r01, r02, dx), (r10, r11, r12, dy), (r20, r21, r22, dz) = X[0], X[1], X[2]
    Px, Py, Pz = dx - p.Lt * r02, dy - p.Lt * r12, dz - p.Lt * r22
    rho = math.hypot(Px, Py)
    if q1_fixed is not None:
        q1r = q1_fixed
    elif rho < SHOULDER_SINGULAR_TOL:
        q1r = 0.0
    else:
        q1r = math.atan2(Py, Px)
    q1l = _wrap(q1r - math.pi)
    # Signed horizontal coordinate of the wrist centre in the arm plane of q1r.
    rho_s = math.cos(q1r) * Px + math.sin(q1r) * Py
    Z = Pz - p.L1
    ell = math.hypot(p.L3, p.L4)
    gamma = math.atan2(p.L4, p.L3)
    out = []
    for q1, r in ((q1r, rho_s - p.a1), (q1l, -rho_s - p.a1)):
        c = (r * r + Z * Z - p.L2 * p.L2 - ell * ell) / (2 * p.L2 * ell)
        reach = abs(c) <= 1 + _ELBOW_TOL
        phi_abs = math.acos(min(1.0, max(-1.0, c)))
        c1, s1 = math.cos(q1), math.sin(q1)
        base = math.atan2(r, Z)
        for phi in (phi_abs, -phi_abs):
            q3 = phi - gamma
            q2 = base - math.atan2(ell * math.sin(phi), p.L2 + ell * math.cos(phi))
            q23 = q2 + q3
            c23, s23 = math.cos(q23), math.sin(q23)
            # R_36 = R_03^T R; R_03 columns: [c1 s23, s1 s23, c23], [s1, -c1, 0], [c1 c23, s1 c23, -s23]
            a0, a1_, a2 = c1 * s23, s1 * s23, c23
            b0, b1 = s1, -c1
            g0, g1, g2 = c1 * c23, s1 * c23, -s23
            m02 = a0 * r02 + a1_ * r12 + a2 * r22
            m12 = b0 * r02 + b1 * r12
            m22 = g0 * r02 + g1 * r12 + g2 * r22
            m20 = g0 * r00 + g1 * r10 + g2 * r20
            m21 = g0 * r01 + g1 * r11 + g2 * r21
            s5 = math.hypot(m02, m12)
            if s5 < WRIST_SINGULAR_TOL:
                m00 = a0 * r00 + a1_ * r10 + a2 * r20
                m10 = b0 * r00 + b1 * r10
                delta = math.atan2(m10, m00) - math.pi
                q4a, q5a, q6a = _wrap(q4_singular), 0.0, _wrap(delta - q4_singular)
                q4b, q5b, q6b = q4a, -0.0, q6a
            else:
                q5a = math.atan2(s5, max(-1.0, min(1.0, m22)))
                q4a = math.atan2(-m12, -m02)
                q6a = _wrap(math.atan2(-m21, m20) - math.pi)
                q4b, q5b, q6b = _wrap(q4a + math.pi), -q5a, _wrap(q6a + math.pi)
            q2w, q3w = _wrap(q2), _wrap(q3)
            out.append(([q1, q2w, q3w, q4a, q5a, q6a], reach))
            out.append(([q1, q2w, q3w, q4b, q5b, q6b], reach))
    return out, rho < SHOULDER_SINGULAR_TOL


def _fold_scalar(q, limits):
    for j in (0, 1, 2, 4):
        lo, hi = limits[j]
        if q[j] > hi + _LIMIT_TOL and q[j] - _TWO_PI >= lo - _LIMIT_TOL:
            q[j] -= _TWO_PI
    return all(limits[j][0] - _LIMIT_TOL <= q[j] <= limits[j][1] + _LIMIT_TOL for j in range(6))


def _nearest_equivalent_scalar(value, prev, lo, hi):
    cand = value + round((prev - value) / _TWO_PI) * _TWO_PI
    if lo - _LIMIT_TOL <= cand <= hi + _LIMIT_TOL:
        return cand
    # The nearest equivalent is outside the limits: take the nearest one inside.
    best, best_d = value, math.inf
    for dk in (-1, 1):
        c = cand + dk * _TWO_PI
        if lo - _LIMIT_TOL <= c <= hi + _LIMIT_TOL and abs(c - prev) < best_d:
            best, best_d = c, abs(c - prev)
    return best


def _check_pose_scalar(X):
    """Cheap validity check for one pose; falls back to the full check on failure."""
    try:
        rows = X.tolist() if isinstance(X, np.ndarray) else [list(map(float, r)) for r in X]
    except (TypeError, ValueError):
        raise InvalidPoseError("pose must be a (4, 4) array of numbers")
    if len(rows) != 4 or any(len(r) != 4 for r in rows):
        _validate_pose(X)
    flat = rows[0] + rows[1] + rows[2]
    b0, b1, b2, b3 = rows[3]
    if not all(math.isfinite(v) for v in flat) or not (
        abs(b0) <= _BOTTOM_TOL and abs(b1) <= _BOTTOM_TOL and abs(b2) <= _BOTTOM_TOL and abs(b3 - 1.0) <= _BOTTOM_TOL
    ):  # NaN compares False: also caught here
        _validate_pose(X)
    (r00, r01, r02, _), (r10, r11, r12, _), (r20, r21, r22, _) = rows[0], rows[1], rows[2]
    # a = n x s to 1e-6 and unit columns imply a proper rotation.
    e = max(
        abs(r10 * r21 - r20 * r11 - r02),
        abs(r20 * r01 - r00 * r21 - r12),
        abs(r00 * r11 - r10 * r01 - r22),
        abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0),
        abs(r01 * r01 + r11 * r11 + r21 * r21 - 1.0),
        abs(r00 * r01 + r10 * r11 + r20 * r21),
    )
    if e > 1e-6:
        _validate_pose(X)
        raise InvalidPoseError("pose rotation block is not a proper rotation; orthonormalise it first")
    return rows


def fk_residual(q, X_0E, params: RobotParameters = IRB4600) -> np.ndarray:
    """Max abs entry of FK(q) - X, a convenience for tests and benchmarks."""
    return np.abs(forward_kinematics(q, params) - np.asarray(X_0E)).max(axis=(-1, -2))
