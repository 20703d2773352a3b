"""Compiled single-pose kinematics: FK, geometric Jacobian, singularity measure, Table 3.2 IK (issue 17).

The same equations as the scalar paths of :mod:`vsdrake.kinematics.dh` and :mod:`vsdrake.kinematics.ik`,
written for numba (:func:`vsdrake.jit.njit`; without numba they are plain Python and the callers use the
NumPy reference paths instead). Inputs are validated by the callers; the kernels return a status code
instead of raising, and a caller that gets a non-zero status re-runs the reference path, which raises
the specific error.

Robot geometry is passed as ``geo = [a1, L1, L2, L3, L4, Lt]`` (Table A.1), the D-H rows as
``dh = [[a, cos alpha, sin alpha, d, theta offset]] * 6`` (Table 3.1) and the limits as (6, 2) radians.
"""

from __future__ import annotations

import math

import numpy as np

from vsdrake.jit import njit

__all__ = [
    "IK_OK",
    "IK_UNREACHABLE",
    "IK_INVALID_POSE",
    "robot_arrays",
    "finite_pose",
    "fk_kernel",
    "jacobian_kernel",
    "svd_kernel",
    "singularity_measure_kernel",
    "ik_kernel",
]

IK_OK, IK_UNREACHABLE, IK_INVALID_POSE = 0, 1, 2

_TWO_PI = 2.0 * math.pi
# the tolerances of vsdrake.kinematics.ik (repeated: that module imports this one)
_WRIST_TOL = 1e-9
_SHOULDER_TOL = 1e-9
_ELBOW_TOL = 1e-12
_LIMIT_TOL = 1e-9
_BOTTOM_TOL = 1e-9

_ARRAYS: dict = {}


def robot_arrays(params):
    """(geo, dh, limits) float arrays of ``params``, cached per parameter object (read-only)."""
    hit = _ARRAYS.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    from_table = [(float(a), math.cos(al), math.sin(al), float(d), float(off)) for a, al, d, off in _dh(params)]
    arrays = (
        np.array([params.a1, params.L1, params.L2, params.L3, params.L4, params.Lt], float),
        np.array(from_table, float),
        np.ascontiguousarray(params.joint_limits, dtype=float),
    )
    for a in arrays:
        a.flags.writeable = False
    _ARRAYS[id(params)] = (params, arrays)
    return arrays


def _dh(params):
    p = params
    return (
        (p.a1, -math.pi / 2, p.L1, 0.0),
        (p.L2, 0.0, 0.0, -math.pi / 2),
        (p.L3, -math.pi / 2, 0.0, 0.0),
        (0.0, math.pi / 2, p.L4, 0.0),
        (0.0, -math.pi / 2, 0.0, 0.0),
        (0.0, 0.0, p.Lt, math.pi),
    )


@njit
def finite_pose(q):
    """All six joint angles finite."""
    for i in range(6):
        if not math.isfinite(q[i]):
            return False
    return True


@njit
def fk_kernel(q, geo):
    """X_0E of one pose, eqs. (3.49)-(3.52) (the formulas of ``dh._forward_kinematics_single``)."""
    L1, L2, L3, L4, Lt, a1 = geo[1], geo[2], geo[3], geo[4], geo[5], geo[0]
    c1, s1, c2, s2 = math.cos(q[0]), math.sin(q[0]), math.cos(q[1]), math.sin(q[1])
    c4, s4, c5, s5 = math.cos(q[3]), math.sin(q[3]), math.cos(q[4]), math.sin(q[4])
    c6, s6 = math.cos(q[5]), math.sin(q[5])
    c23, s23 = math.cos(q[1] + q[2]), math.sin(q[1] + q[2])
    u, w = -c4 * s5, -s4 * s5
    ax = c1 * s23 * u + s1 * w + c1 * c23 * c5
    ay = s1 * s23 * u - c1 * w + s1 * c23 * c5
    az = c23 * u - s23 * c5
    m00 = -(c4 * c5 * c6 - s4 * s6)
    m10 = -(s4 * c5 * c6 + c4 * s6)
    m20 = -(s5 * c6)
    m01 = -(-c4 * c5 * s6 - s4 * c6)
    m11 = -(-s4 * c5 * s6 + c4 * c6)
    m21 = s5 * s6
    X = np.zeros((4, 4))
    X[0, 0] = c1 * s23 * m00 + s1 * m10 + c1 * c23 * m20
    X[1, 0] = s1 * s23 * m00 - c1 * m10 + s1 * c23 * m20
    X[2, 0] = c23 * m00 - s23 * m20
    X[0, 1] = c1 * s23 * m01 + s1 * m11 + c1 * c23 * m21
    X[1, 1] = s1 * s23 * m01 - c1 * m11 + s1 * c23 * m21
    X[2, 1] = c23 * m01 - s23 * m21
    X[0, 2], X[1, 2], X[2, 2] = ax, ay, az
    reach = L4 * c23 + L3 * s23 + L2 * s2 + a1
    X[0, 3] = Lt * ax + c1 * reach
    X[1, 3] = Lt * ay + s1 * reach
    X[2, 3] = Lt * az - L4 * s23 + L3 * c23 + L2 * c2 + L1
    X[3, 3] = 1.0
    return X


@njit
def jacobian_kernel(q, dh):
    """Geometric Jacobian J_0^6 (eq. 3.87), rows [v; w], from the frames X_0i = X_0,i-1 A_i (eq. 3.35)."""
    z = np.empty((7, 3))
    o = np.empty((7, 3))
    xx, xy, xz, yx, yy, yz, zx, zy, zz = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    ox = oy = oz = 0.0
    z[0, 0], z[0, 1], z[0, 2] = zx, zy, zz
    o[0, 0], o[0, 1], o[0, 2] = ox, oy, oz
    for i in range(6):
        a, ca, sa, d, offset = dh[i, 0], dh[i, 1], dh[i, 2], dh[i, 3], dh[i, 4]
        ct, st = math.cos(q[i] + offset), math.sin(q[i] + offset)
        x1x, x1y, x1z = ct * xx + st * yx, ct * xy + st * yy, ct * xz + st * yz
        y0x, y0y, y0z = ct * yx - st * xx, ct * yy - st * xy, ct * yz - st * xz
        ox, oy, oz = ox + a * x1x + d * zx, oy + a * x1y + d * zy, oz + a * x1z + d * zz
        yx, yy, yz, zx, zy, zz = (
            ca * y0x + sa * zx,
            ca * y0y + sa * zy,
            ca * y0z + sa * zz,
            ca * zx - sa * y0x,
            ca * zy - sa * y0y,
            ca * zz - sa * y0z,
        )
        xx, xy, xz = x1x, x1y, x1z
        z[i + 1, 0], z[i + 1, 1], z[i + 1, 2] = zx, zy, zz
        o[i + 1, 0], o[i + 1, 1], o[i + 1, 2] = ox, oy, oz
    J = np.empty((6, 6))
    ex, ey, ez = o[6, 0], o[6, 1], o[6, 2]
    for i in range(6):
        zx, zy, zz = z[i, 0], z[i, 1], z[i, 2]
        rx, ry, rz = ex - o[i, 0], ey - o[i, 1], ez - o[i, 2]
        J[0, i] = zy * rz - zz * ry
        J[1, i] = zz * rx - zx * rz
        J[2, i] = zx * ry - zy * rx
        J[3, i], J[4, i], J[5, i] = zx, zy, zz
    return J


@njit
def svd_kernel(M):
    """Thin SVD M = U diag(s) V^T of an (m, n) matrix, m >= n, s descending, by one-sided Jacobi rotations.

    A small matrix (6 x 6, 9 x 6, 3 x 3 in the controller) takes a few sweeps; LAPACK's call overhead
    would cost several times as much. One-sided Jacobi is accurate to a few ulps in every singular value
    (also the small ones); columns of U for zero singular values are 0. tests/kinematics/test_kernels.py
    compares it with numpy.linalg.svd.
    """
    m, n = M.shape
    A = M.copy()
    V = np.eye(n)
    for _ in range(60):
        rotated = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                alpha = beta = gamma = 0.0
                for k in range(m):
                    alpha += A[k, i] * A[k, i]
                    beta += A[k, j] * A[k, j]
                    gamma += A[k, i] * A[k, j]
                if gamma == 0.0 or abs(gamma) <= 1e-16 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                if abs(zeta) > 1e150:
                    t = 0.5 / zeta
                else:
                    t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                sn = c * t
                for k in range(m):
                    ai, aj = A[k, i], A[k, j]
                    A[k, i] = c * ai - sn * aj
                    A[k, j] = sn * ai + c * aj
                for k in range(n):
                    vi, vj = V[k, i], V[k, j]
                    V[k, i] = c * vi - sn * vj
                    V[k, j] = sn * vi + c * vj
        if not rotated:
            break
    norms = np.empty(n)
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += A[k, i] * A[k, i]
        norms[i] = math.sqrt(acc)
    order = np.argsort(-norms, kind="mergesort")
    U = np.zeros((m, n))
    s = np.empty(n)
    Vs = np.empty((n, n))
    for c in range(n):
        o = order[c]
        s[c] = norms[o]
        for k in range(n):
            Vs[k, c] = V[k, o]
        if norms[o] > 0:
            for k in range(m):
                U[k, c] = A[k, o] / norms[o]
    return U, s, Vs


@njit
def singularity_measure_kernel(q, dh, length):
    """sigma_min / sigma_1 of J_0^6 with its translational rows divided by ``length`` (dh.singularity_measure)."""
    J = jacobian_kernel(q, dh)
    J[:3, :] /= length
    s = svd_kernel(J)[1]
    return s[5] / s[0]


@njit
def _wrap(x):
    y = np.fmod(x + math.pi, _TWO_PI)  # C fmod, as math.fmod (numba has no math.fmod)
    if y <= 0.0:
        y += _TWO_PI
    return y - math.pi


@njit
def _pose_ok(X):
    """The checks of ``ik._check_pose_scalar``: finite, bottom row [0 0 0 1], a proper rotation to 1e-6."""
    for i in range(3):
        for j in range(4):
            if not math.isfinite(X[i, j]):
                return False
    if not (
        abs(X[3, 0]) <= _BOTTOM_TOL
        and abs(X[3, 1]) <= _BOTTOM_TOL
        and abs(X[3, 2]) <= _BOTTOM_TOL
        and abs(X[3, 3] - 1.0) <= _BOTTOM_TOL
    ):
        return False
    r00, r01, r02 = X[0, 0], X[0, 1], X[0, 2]
    r10, r11, r12 = X[1, 0], X[1, 1], X[1, 2]
    r20, r21, r22 = X[2, 0], X[2, 1], X[2, 2]
    e = max(
        abs(r10 * r21 - r20 * r11 - r02),
        abs(r20 * r01 - r00 * r21 - r12),
        abs(r00 * r11 - r10 * r01 - r22),
        abs(r00 * r00 + r10 * r10 + r20 * r20 - 1.0),
        abs(r01 * r01 + r11 * r11 + r21 * r21 - 1.0),
        abs(r00 * r01 + r10 * r11 + r20 * r21),
    )
    return e <= 1e-6


@njit
def _branches(X, geo, q4_singular, q1_fixed, use_q1_fixed, qs, reach):
    """The eight branches (eqs. 3.57-3.66, ``ik._branches_scalar``) into qs (8, 6), reach (8,);
    returns whether the shoulder is singular (eq. 3.74)."""
    a1, L1, L2, L3, L4, Lt = geo[0], geo[1], geo[2], geo[3], geo[4], geo[5]
    r00, r01, r02 = X[0, 0], X[0, 1], X[0, 2]
    r10, r11, r12 = X[1, 0], X[1, 1], X[1, 2]
    r20, r21, r22 = X[2, 0], X[2, 1], X[2, 2]
    Px, Py, Pz = X[0, 3] - Lt * r02, X[1, 3] - Lt * r12, X[2, 3] - Lt * r22
    rho = math.hypot(Px, Py)
    if use_q1_fixed:
        q1r = q1_fixed
    elif rho < _SHOULDER_TOL:
        q1r = 0.0
    else:
        q1r = math.atan2(Py, Px)
    q1l = _wrap(q1r - math.pi)
    rho_s = math.cos(q1r) * Px + math.sin(q1r) * Py
    Z = Pz - L1
    ell = math.hypot(L3, L4)
    gamma = math.atan2(L4, L3)
    k = 0
    for side in range(2):
        q1 = q1r if side == 0 else q1l
        r = rho_s - a1 if side == 0 else -rho_s - a1
        c = (r * r + Z * Z - L2 * L2 - ell * ell) / (2 * L2 * ell)
        ok = abs(c) <= 1 + _ELBOW_TOL
        phi_abs = math.acos(min(1.0, max(-1.0, c)))
        c1, s1 = math.cos(q1), math.sin(q1)
        base = math.atan2(r, Z)
        for elbow in range(2):
            phi = phi_abs if elbow == 0 else -phi_abs
            q3 = phi - gamma
            q2 = base - math.atan2(ell * math.sin(phi), L2 + ell * math.cos(phi))
            q23 = q2 + q3
            c23, s23 = math.cos(q23), math.sin(q23)
            a0, a1_, a2 = c1 * s23, s1 * s23, c23
            b0, b1 = s1, -c1
            g0, g1, g2 = c1 * c23, s1 * c23, -s23
            m02 = a0 * r02 + a1_ * r12 + a2 * r22
            m12 = b0 * r02 + b1 * r12
            m22 = g0 * r02 + g1 * r12 + g2 * r22
            m20 = g0 * r00 + g1 * r10 + g2 * r20
            m21 = g0 * r01 + g1 * r11 + g2 * r21
            s5 = math.hypot(m02, m12)
            if s5 < _WRIST_TOL:  # eqs. (3.76)-(3.80)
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
            qs[k, 0], qs[k, 1], qs[k, 2], qs[k, 3], qs[k, 4], qs[k, 5] = q1, q2w, q3w, q4a, q5a, q6a
            qs[k + 1, 0], qs[k + 1, 1], qs[k + 1, 2] = q1, q2w, q3w
            qs[k + 1, 3], qs[k + 1, 4], qs[k + 1, 5] = q4b, q5b, q6b
            reach[k] = reach[k + 1] = ok
            k += 2
    return rho < _SHOULDER_TOL


@njit
def _fold(q, limits):
    """``ik._fold_scalar``: joints 1, 2, 3, 5 to their in-limit 2*pi-equivalent; True if all within limits."""
    for j in (0, 1, 2, 4):
        if q[j] > limits[j, 1] + _LIMIT_TOL and q[j] - _TWO_PI >= limits[j, 0] - _LIMIT_TOL:
            q[j] -= _TWO_PI
    for j in range(6):
        if not (limits[j, 0] - _LIMIT_TOL <= q[j] <= limits[j, 1] + _LIMIT_TOL):
            return False
    return True


@njit
def _nearest_equivalent(value, prev, lo, hi):
    """``ik._nearest_equivalent_scalar``."""
    cand = value + round((prev - value) / _TWO_PI) * _TWO_PI
    if lo - _LIMIT_TOL <= cand <= hi + _LIMIT_TOL:
        return cand
    best, best_d = value, math.inf
    for dk in (-1.0, 1.0):
        c = cand + dk * _TWO_PI
        if lo - _LIMIT_TOL <= c <= hi + _LIMIT_TOL and abs(c - prev) < best_d:
            best, best_d = c, abs(c - prev)
    return best


@njit
def ik_kernel(X, q_prev, has_prev, geo, limits):
    """Table 3.2 IK of one pose (``ik.inverse_kinematics``): (q (6,), status IK_OK / IK_UNREACHABLE /
    IK_INVALID_POSE). ``q_prev`` is read only if ``has_prev`` (then it must be finite)."""
    out = np.zeros(6)
    if not _pose_ok(X):
        return out, IK_INVALID_POSE
    qs = np.empty((8, 6))
    reach = np.empty(8, np.bool_)
    if not has_prev:
        _branches(X, geo, 0.0, 0.0, False, qs, reach)
        for k in range(8):
            if reach[k] and _fold(qs[k], limits):
                out[:] = qs[k]
                return out, IK_OK
        return out, IK_UNREACHABLE
    # wrist singularity: q4 = q4_prev (eqs. 3.79-3.80); shoulder: q1 = q1_prev (eq. 3.82)
    if _branches(X, geo, q_prev[3], 0.0, False, qs, reach):
        _branches(X, geo, q_prev[3], _wrap(q_prev[0]), True, qs, reach)
    best, best_d = -1, math.inf
    for k in range(8):
        if not reach[k]:
            continue
        for j in (3, 5):
            qs[k, j] = _nearest_equivalent(qs[k, j], q_prev[j], limits[j, 0], limits[j, 1])
        if not _fold(qs[k], limits):
            continue
        d = 0.0
        for j in range(6):
            d += (qs[k, j] - q_prev[j]) ** 2
        if d < best_d:
            best, best_d = k, d
    if best < 0:
        return out, IK_UNREACHABLE
    out[:] = qs[best]
    return out, IK_OK
