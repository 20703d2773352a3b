"""Denavit-Hartenberg model of the ABB IRB 4600-45/2.05 (dissertation section 3.3).

All functions are pure numpy, take radians, and broadcast over leading batch
dimensions: ``q`` has shape ``(..., 6)``; poses have shape ``(..., 4, 4)``.

Frames (monogram notation):

- ``0``: D-H base frame on the floor, z up along joint 1 (the dissertation's
  inertial frame V-bar or T-bar).
- ``E``: D-H frame 6 of Table 3.1, i.e. the flange frame offset by ``L_t``
  along the approach axis ``a``; this is the model's ``ee`` frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

import vsdrake.jit as jit
from vsdrake.errors import InvalidArgumentError, VsdrakeError
from vsdrake.kinematics.kernels import finite_pose, robot_arrays, singularity_measure_kernel

__all__ = [
    "RobotParameters",
    "IRB4600",
    "JOINT_LIMITS",
    "InvalidJointError",
    "validate_q",
    "float_array",
    "dh_table",
    "link_transforms",
    "forward_kinematics",
    "geometric_jacobian",
    "wrist_center",
    "singularity_measure",
]


class InvalidJointError(VsdrakeError, ValueError):
    """Raised for a joint vector of the wrong shape or with non-finite entries."""


#: Table A.2 axis working ranges (radians), rows are joints 1..6, columns
#: (lower, upper).
JOINT_LIMITS = np.deg2rad(
    np.array(
        [
            [-180.0, 180.0],
            [-90.0, 150.0],
            [-180.0, 75.0],
            [-400.0, 400.0],
            [-125.0, 120.0],
            [-400.0, 400.0],
        ]
    )
)


@dataclass(frozen=True)
class RobotParameters:
    """Geometric parameters P_a_robot of Table A.1 (metres).

    Attributes
    ----------
    a1, L1, L2, L3, L4, Lt : float
        D-H lengths of Table 3.1 with the values of Table A.1.
    joint_limits : ndarray (6, 2)
        Table A.2 limits in radians.
    """

    a1: float = 0.175
    L1: float = 0.495
    L2: float = 0.9
    L3: float = 0.175
    L4: float = 0.96
    Lt: float = 0.135
    joint_limits: np.ndarray = field(default_factory=lambda: JOINT_LIMITS.copy(), compare=False)

    def scaled(self, **factors: float) -> "RobotParameters":
        """Return a copy with lengths multiplied, e.g. ``scaled(L2=1.1)``."""
        valid = {"a1", "L1", "L2", "L3", "L4", "Lt"}
        unknown = set(factors) - valid
        if unknown:
            raise InvalidArgumentError(f"unknown length(s) {sorted(unknown)}; valid names are {sorted(valid)}")
        return replace(self, **{k: getattr(self, k) * v for k, v in factors.items()})

    @property
    def forearm(self) -> float:
        """Distance elbow -> wrist centre, sqrt(L3^2 + L4^2)."""
        return float(np.hypot(self.L3, self.L4))

    @property
    def forearm_angle(self) -> float:
        """gamma = atan(L4/L3), the constant angle in eqs. (3.61)-(3.62)."""
        return float(np.arctan2(self.L4, self.L3))

    @property
    def max_reach(self) -> float:
        """Radius of W_o(H), eq. (4.48): L2 + sqrt(L3^2 + L4^2)."""
        return self.L2 + self.forearm


IRB4600 = RobotParameters()


def float_array(value, error: type, what: str) -> np.ndarray:
    """``value`` as a float array, or ``error`` saying that numpy cannot read it as numbers (strings, ragged
    nesting, None inside)."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise error(
            f"{what} must be an array of numbers; got a {type(value).__name__} that numpy cannot read as one "
            f"({str(e).split('.')[0]})"
        ) from None


def validate_q(q, name: str = "q") -> np.ndarray:
    """Return ``q`` as a float array of shape (..., 6), or raise InvalidJointError."""
    q = float_array(q, InvalidJointError, f"{name} (six joint angles in radians, shape (..., 6))")
    if q.ndim == 0 or q.shape[-1] != 6:
        raise InvalidJointError(f"{name} must have shape (..., 6) (six joint angles in radians); got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        bad = np.argwhere(~np.isfinite(q))
        raise InvalidJointError(
            f"{name} contains {len(bad)} non-finite value(s) (NaN or inf), first at index "
            f"{tuple(int(i) for i in bad[0])}; all joint angles must be finite radians"
        )
    return q


def dh_table(params: RobotParameters = IRB4600) -> np.ndarray:
    """Table 3.1 as rows (a_i, alpha_i, d_i, theta_offset_i)."""
    p = params
    return np.array(
        [
            [p.a1, -np.pi / 2, p.L1, 0.0],
            [p.L2, 0.0, 0.0, -np.pi / 2],
            [p.L3, -np.pi / 2, 0.0, 0.0],
            [0.0, np.pi / 2, p.L4, 0.0],
            [0.0, -np.pi / 2, 0.0, 0.0],
            [0.0, 0.0, p.Lt, np.pi],
        ]
    )


def _dh_matrix(theta, a, alpha, d) -> np.ndarray:
    """Eq. (3.35): A = Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha), batched in theta."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    A = np.zeros(theta.shape + (4, 4))
    A[..., 0, 0] = ct
    A[..., 0, 1] = -st * ca
    A[..., 0, 2] = st * sa
    A[..., 0, 3] = a * ct
    A[..., 1, 0] = st
    A[..., 1, 1] = ct * ca
    A[..., 1, 2] = -ct * sa
    A[..., 1, 3] = a * st
    A[..., 2, 1] = sa
    A[..., 2, 2] = ca
    A[..., 2, 3] = d
    A[..., 3, 3] = 1.0
    return A


def link_transforms(q, params: RobotParameters = IRB4600) -> np.ndarray:
    """Cumulative transforms X_0i for i = 0..6, shape (..., 7, 4, 4) (eq. 3.37)."""
    q = validate_q(q)
    table = dh_table(params)
    out = np.empty(q.shape[:-1] + (7, 4, 4))
    out[..., 0, :, :] = np.eye(4)
    X = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4))
    for i in range(6):
        a, alpha, d, offset = table[i]
        X = X @ _dh_matrix(q[..., i] + offset, a, alpha, d)
        out[..., i + 1, :, :] = X
    return out


def forward_kinematics(q, params: RobotParameters = IRB4600) -> np.ndarray:
    """X_0E: pose of D-H frame 6 (the ``ee`` frame) in the base frame, eq. (3.48).

    Parameters
    ----------
    q : array_like (..., 6)
        Joint angles in radians (ABB's own sign and zero, see docs/errata.md).

    Returns
    -------
    ndarray (..., 4, 4)
        Homogeneous transform [[n s a d], [0 0 0 1]].
    """
    q = validate_q(q)
    p = params
    if q.ndim == 1:  # one pose: the same formulas on Python floats (8x faster than on 0-d arrays)
        return _forward_kinematics_single(q, p)
    c = np.cos(q)
    s = np.sin(q)
    c1, c2, c4, c5, c6 = c[..., 0], c[..., 1], c[..., 3], c[..., 4], c[..., 5]
    s1, s2, s4, s5, s6 = s[..., 0], s[..., 1], s[..., 3], s[..., 4], s[..., 5]
    c23 = np.cos(q[..., 1] + q[..., 2])
    s23 = np.sin(q[..., 1] + q[..., 2])
    # Eqs. (3.49)-(3.52), regrouped. Intermediate: R_03 columns and R_36.
    # R_03 = [[c1 s23, s1, c1 c23], [s1 s23, -c1, s1 c23], [c23, 0, -s23]]
    # R_36 = Rz(q4) Ry(-q5) Rz(q6 + pi)  (see kinematics.ik)
    # a = R_03 @ [-c4 s5, -s4 s5, c5]
    u = -c4 * s5
    w = -s4 * s5
    ax = c1 * s23 * u + s1 * w + c1 * c23 * c5
    ay = s1 * s23 * u - c1 * w + s1 * c23 * c5
    az = c23 * u - s23 * c5
    # R_36 first two columns: Rz(q4) Ry(-q5) Rz(q6+pi)[:, :2]
    # Rz(q6+pi) = -Rz(q6) in its xy block.
    m00 = -(c4 * c5 * c6 - s4 * s6)
    m10 = -(s4 * c5 * c6 + c4 * s6)
    m20 = -(s5 * c6)
    m01 = -(-c4 * c5 * s6 - s4 * c6)
    m11 = -(-s4 * c5 * s6 + c4 * c6)
    m21 = -(-s5 * s6)
    nx = c1 * s23 * m00 + s1 * m10 + c1 * c23 * m20
    ny = s1 * s23 * m00 - c1 * m10 + s1 * c23 * m20
    nz = c23 * m00 - s23 * m20
    sx = c1 * s23 * m01 + s1 * m11 + c1 * c23 * m21
    sy = s1 * s23 * m01 - c1 * m11 + s1 * c23 * m21
    sz = c23 * m01 - s23 * m21
    reach = p.L4 * c23 + p.L3 * s23 + p.L2 * s2 + p.a1
    X = np.zeros(q.shape[:-1] + (4, 4))
    X[..., 0, 0], X[..., 1, 0], X[..., 2, 0] = nx, ny, nz
    X[..., 0, 1], X[..., 1, 1], X[..., 2, 1] = sx, sy, sz
    X[..., 0, 2], X[..., 1, 2], X[..., 2, 2] = ax, ay, az
    X[..., 0, 3] = p.Lt * ax + c1 * reach
    X[..., 1, 3] = p.Lt * ay + s1 * reach
    X[..., 2, 3] = p.Lt * az - p.L4 * s23 + p.L3 * c23 + p.L2 * c2 + p.L1
    X[..., 3, 3] = 1.0
    return X


def _forward_kinematics_single(q, p: RobotParameters) -> np.ndarray:
    """:func:`forward_kinematics` of one validated pose (6,), same formulas, scalar math."""
    q1, q2, q3, q4, q5, q6 = (float(v) for v in q)
    c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
    c4, s4, c5, s5, c6, s6 = math.cos(q4), math.sin(q4), math.cos(q5), math.sin(q5), math.cos(q6), math.sin(q6)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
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
    nx = c1 * s23 * m00 + s1 * m10 + c1 * c23 * m20
    ny = s1 * s23 * m00 - c1 * m10 + s1 * c23 * m20
    nz = c23 * m00 - s23 * m20
    sx = c1 * s23 * m01 + s1 * m11 + c1 * c23 * m21
    sy = s1 * s23 * m01 - c1 * m11 + s1 * c23 * m21
    sz = c23 * m01 - s23 * m21
    reach = p.L4 * c23 + p.L3 * s23 + p.L2 * s2 + p.a1
    return np.array(
        [
            [nx, sx, ax, p.Lt * ax + c1 * reach],
            [ny, sy, ay, p.Lt * ay + s1 * reach],
            [nz, sz, az, p.Lt * az - p.L4 * s23 + p.L3 * c23 + p.L2 * c2 + p.L1],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _frames_single(q, params: RobotParameters) -> list:
    """(z_i, o_i), i = 0..6, of one validated pose: the axes and origins of the X_0i of eq. (3.37),
    as tuples of Python floats (X_0i = X_0,i-1 A_i, A_i of eq. 3.35, multiplied column by column)."""
    xx, xy, xz, yx, yy, yz, zx, zy, zz = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    ox = oy = oz = 0.0
    frames = [((zx, zy, zz), (ox, oy, oz))]
    for (a, ca, sa, d, offset), qi in zip(_dh_rows(params), q):
        ct, st = math.cos(qi + offset), math.sin(qi + offset)
        # Rot_z(theta): x' = ct x + st y, y' = -st x + ct y
        x1x, x1y, x1z = ct * xx + st * yx, ct * xy + st * yy, ct * xz + st * yz
        y0x, y0y, y0z = ct * yx - st * xx, ct * yy - st * xy, ct * yz - st * xz
        # Trans_z(d) Trans_x(a): o' = o + d z + a x'
        ox, oy, oz = ox + a * x1x + d * zx, oy + a * x1y + d * zy, oz + a * x1z + d * zz
        # Rot_x(alpha): y'' = ca y' + sa z, z' = -sa y' + ca z
        yx, yy, yz, zx, zy, zz = (
            ca * y0x + sa * zx,
            ca * y0y + sa * zy,
            ca * y0z + sa * zz,
            ca * zx - sa * y0x,
            ca * zy - sa * y0y,
            ca * zz - sa * y0z,
        )
        xx, xy, xz = x1x, x1y, x1z
        frames.append(((zx, zy, zz), (ox, oy, oz)))
    return frames


def _dh_rows(params: RobotParameters):
    """(a, cos alpha, sin alpha, d, theta offset) per joint, cached per parameter set."""
    rows = _DH_ROWS.get(params)
    if rows is None:
        rows = _DH_ROWS[params] = [
            (float(a), math.cos(al), math.sin(al), float(d), float(off)) for a, al, d, off in dh_table(params)
        ]
    return rows


_DH_ROWS: dict = {}


def wrist_center(X_0E, params: RobotParameters = IRB4600) -> np.ndarray:
    """Wrist centre P = d - L_t a, eqs. (3.57)-(3.59); shape (..., 3)."""
    X_0E = np.asarray(X_0E, dtype=float)
    return X_0E[..., :3, 3] - params.Lt * X_0E[..., :3, 2]


def geometric_jacobian(q, params: RobotParameters = IRB4600) -> np.ndarray:
    """Geometric Jacobian J_0^6 of eq. (3.87), shape (..., 6, 6).

    Rows are [v; w]: the translational velocity of the ``ee`` origin and the
    angular velocity of the ``ee`` frame, both expressed in the base frame.
    (Drake's ``CalcJacobianSpatialVelocity`` orders rows [w; v].)
    """
    q = validate_q(q)
    if q.ndim == 1:  # one pose: columns [z x (d_6 - o); z] on Python floats
        frames = _frames_single(q, params)
        ex, ey, ez = frames[-1][1]
        cols = []
        for (zx, zy, zz), (ox, oy, oz) in frames[:-1]:
            rx, ry, rz = ex - ox, ey - oy, ez - oz
            cols.append((zy * rz - zz * ry, zz * rx - zx * rz, zx * ry - zy * rx, zx, zy, zz))
        return np.array(cols).T
    X = link_transforms(q, params)
    z = X[..., :-1, :3, 2]  # z_{i-1}, (..., 6, 3)
    o = X[..., :-1, :3, 3]  # d_0^{i-1}
    d_end = X[..., -1:, :3, 3]
    Jv = np.cross(z, d_end - o)
    J = np.concatenate([Jv, z], axis=-1)  # (..., 6 cols, 6 rows)
    return np.swapaxes(J, -1, -2)


def singularity_measure(q, params: RobotParameters = IRB4600, *, length: float | None = None) -> np.ndarray:
    """How far the arm is from a kinematic singularity: sigma_min / sigma_1 of the geometric Jacobian
    (eq. 3.87) with its translational rows divided by a characteristic length, shape (...).

    0 at a singular pose (e.g. the wrist at q5 = 0), about 0.1-0.2 in the reference scene's working
    poses. Section 6.3's damping (eq. 6.34) is meant for poses "at or near a singular configuration"
    and the undamped inverse elsewhere; this is the measure vsdrake applies it to (errata X4).

    length : m, default L2 + L4 (upper arm + forearm, 1.86 m for the IRB 4600): rad and m / length
        in one matrix, so the ratio does not depend on the unit of length.
    """
    L = float(params.L2 + params.L4) if length is None else float(length)
    if not (np.isfinite(L) and L > 0):
        raise InvalidArgumentError(f"length must be a finite length > 0 m; got {length!r}")
    if jit.ENABLED and type(q) is np.ndarray and q.shape == (6,) and q.dtype == np.float64:
        if finite_pose(q):  # compiled (same equations, tests/kinematics/test_forward.py)
            return np.float64(singularity_measure_kernel(q, robot_arrays(params)[1], L))
    J = geometric_jacobian(q, params)
    J = np.concatenate([J[..., :3, :] / L, J[..., 3:, :]], axis=-2)
    s = np.linalg.svd(J, compute_uv=False)
    return s[..., -1] / s[..., 0]
