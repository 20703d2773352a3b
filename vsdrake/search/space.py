"""The camera operational space of section 4.3 (eqs. 4.47-4.83), gridded into nodes.

Frames: V-bar is the camera robot's D-H base frame (floor, z up, x toward the
marker); the dexterous sphere of the camera centre C is centred on the
shoulder O_V = (a1, 0, L1) with radius r_V (eq. 4.51); the marker M sits on the
floor at (L_M, 0, 0).

Camera orientation (section 4.3.3): the lens is parallel to the marker plane
(the floor), so the optical axis z_C points straight down, and the baseline x_C
is parallel to X-bar_V. Hence R_VC = [x_C y_C z_C] = [[1,0,0],[0,-1,0],[0,0,-1]]
(y_C = z_C x x_C = -Y-bar_V), and the wide angle of view alpha lies along X-bar_V
as in eq. (4.68). The ee frame sits L_CE = PC = 17 mm above C (X_EC of the scene).

Printed vs formula (docs/errata.md section 12): with Table A.1 the formulas
give r_V = 1.724 m, r_T = 1.614 m; the text prints 1.716 and 1.606. Eq. (4.75)'s
coefficients (1.872, 6.061, 4.670) and eq. (4.76)'s Z range (1.265, 1.972) m
reproduce with the *printed* r_V = 1.716 and L_M = 2.829 m (eq. 4.58's lower
bound). :func:`geometry` takes r_V from the formula unless told otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vsdrake.camera.stereo import ZED2, StereoCamera
from vsdrake.errors import InvalidArgumentError, VsdrakeError
from vsdrake.kinematics import IRB4600, RobotParameters, ik_branches

__all__ = [
    "EmptyOperationalSpaceError",
    "SpaceGeometry",
    "OperationalSpace",
    "geometry",
    "z_range",
    "y_range",
    "x_range",
    "in_ideal_space",
    "R_VC_DOWN",
    "camera_poses",
    "build_operational_space",
]

#: Camera orientation of section 4.3.3 in V-bar: optical axis down, baseline along +X-bar_V.
R_VC_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


class EmptyOperationalSpaceError(VsdrakeError, ValueError):
    """The detectable cone and the dexterous sphere do not overlap (eq. 4.70 violated)."""


@dataclass(frozen=True)
class SpaceGeometry:
    """Numbers of section 4.3 (metres, radians)."""

    a1: float
    L1: float
    r_V: float  # eq. 4.51
    r_T: float  # eq. 4.52
    r_Vr: float  # eq. 4.55
    r_Tr: float  # eq. 4.56
    theta1: float  # eq. 4.53
    theta2: float  # eq. 4.54
    L_VT_min: float  # eq. 4.57 (shoulder to shoulder)
    d: float  # eq. 4.59
    tan_a: float  # tan(alpha/2)
    tan_b: float  # tan(beta/2)
    Z_max: float  # eq. 4.64 (marker depth limit)
    L_M: float
    L_VT: float

    @property
    def L_M_min(self) -> float:
        """Eq. (4.58): a1 + L_VT - r_T cos(theta2)."""
        return self.a1 + self.L_VT - self.r_T * math.cos(self.theta2)

    @property
    def L_M_max(self) -> float:
        """Eq. (4.69): r_V / cos(alpha/2) + (L1 - d) tan(alpha/2) + a1 (cone tangent to the sphere)."""
        cos_a = 1.0 / math.sqrt(1.0 + self.tan_a**2)
        return self.r_V / cos_a + (self.L1 - self.d) * self.tan_a + self.a1


def geometry(
    L_M: float = 2.87,
    *,
    L_VT: float | None = None,
    params: RobotParameters = IRB4600,
    camera: StereoCamera = ZED2,
    PC: float = 0.017,
    PJ_tool: float = 0.127,
    r_V: float | None = None,
    r_T: float | None = None,
) -> SpaceGeometry:
    """Section 4.3's geometry from Tables A.1/A.3 (formulas; pass ``r_V``/``r_T`` to use printed values).

    ``L_VT`` is chapter 4's shoulder-to-shoulder distance (docs/errata.md G6); default
    r_Vr + r_Tr (eq. 4.57 at equality).
    """
    reach = params.L2 + math.hypot(params.L3, params.L4)
    rV = reach - params.Lt - PC if r_V is None else float(r_V)
    rT = reach - params.Lt - PJ_tool if r_T is None else float(r_T)
    # Eq. (4.55) uses PJ_camera; section 4.3.1 puts C in the middle of PJ, so PJ_camera = 2 PC.
    rVr = reach + params.Lt + 2 * PC
    rTr = reach + params.Lt + PJ_tool
    tan_a = math.tan(camera.fov_x / 2)
    tan_b = math.tan(camera.fov_y / 2)
    d = 0.5 * camera.baseline / tan_a
    return SpaceGeometry(
        a1=params.a1,
        L1=params.L1,
        r_V=rV,
        r_T=rT,
        r_Vr=rVr,
        r_Tr=rTr,
        theta1=math.asin(params.L1 / rV),
        theta2=math.asin(params.L1 / rT),
        L_VT_min=rVr + rTr,
        d=d,
        tan_a=tan_a,
        tan_b=tan_b,
        Z_max=camera.max_depth,
        L_M=float(L_M),
        L_VT=float(rVr + rTr if L_VT is None else L_VT),
    )


def _check_nonempty(g: SpaceGeometry) -> None:
    if not g.L_M < g.L_M_max:
        raise EmptyOperationalSpaceError(
            f"marker too far: L_M = {g.L_M:.4f} m >= {g.L_M_max:.4f} m (eq. 4.69/4.70 upper bound "
            f"r_V/cos(alpha/2) + (L1 - d) tan(alpha/2) + a1 with r_V = {g.r_V:.4f} m); the detectable "
            "cone does not reach the camera robot's dexterous sphere"
        )


def z_range(g: SpaceGeometry) -> tuple[float, float]:
    """(Z_min, Z_max) of the camera centre, eqs. (4.74)-(4.76).

    Roots of (1+t^2) Z^2 - 2(t^2 d + t(L_M - a1) + L1) Z + t^2 d^2 + 2 t (L_M - a1) d + (L_M - a1)^2
    - r_V^2 + L1^2 = 0 (t = tan(alpha/2)): where the cone's near generator in the Y = 0 plane
    crosses the sphere. Also capped by the depth limit Z_max of eq. (4.64) (inactive here).
    """
    _check_nonempty(g)
    t, x0 = g.tan_a, g.L_M - g.a1
    A = 1 + t * t
    B = -2 * (t * t * g.d + t * x0 + g.L1)
    C = t * t * g.d**2 + 2 * t * x0 * g.d + x0**2 - g.r_V**2 + g.L1**2
    disc = B * B - 4 * A * C
    if disc < 0:
        raise EmptyOperationalSpaceError(f"eq. (4.74) has no real root (discriminant {disc:.3g}): no operational space")
    r = math.sqrt(disc)
    zlo, zhi = (-B - r) / (2 * A), (-B + r) / (2 * A)
    return zlo, min(zhi, g.Z_max)


def y_range(g: SpaceGeometry, Z) -> np.ndarray:
    """Y_max(Z) >= 0 of eqs. (4.79)-(4.81) (Y_min = -Y_max); NaN where the plane misses the space.

    Solved numerically per Z: along the circle/ellipse intersection, the largest |Y|
    over the region circle ∩ ellipse (the region's extreme Y is either an intersection
    point or the top of the smaller curve).
    """
    Z = np.asarray(Z, float)
    rho2 = g.r_V**2 - (Z - g.L1) ** 2
    a = (Z - g.d) * g.tan_a
    b = (Z - g.d) * g.tan_b
    # Sample X between the two x-bounds and take the max of min(circle, ellipse) half-widths.
    xs = np.linspace(0, 1, 401)
    lo = np.maximum(g.a1 - np.sqrt(np.maximum(rho2, 0)), g.L_M - a)
    hi = np.minimum(g.a1 + np.sqrt(np.maximum(rho2, 0)), g.L_M + a)
    X = lo[..., None] + (hi - lo)[..., None] * xs
    yc = np.sqrt(np.maximum(rho2[..., None] - (X - g.a1) ** 2, 0))
    ye = b[..., None] * np.sqrt(np.maximum(1 - ((X - g.L_M) / a[..., None]) ** 2, 0))
    ymax = np.minimum(yc, ye).max(axis=-1)
    return np.where((hi > lo) & (rho2 > 0), ymax, np.nan)


def x_range(g: SpaceGeometry, Z, Y) -> tuple[np.ndarray, np.ndarray]:
    """(X_min, X_max) of eqs. (4.82)-(4.83) at given Z, Y."""
    Z, Y = np.broadcast_arrays(np.asarray(Z, float), np.asarray(Y, float))
    xmax = np.sqrt(g.r_V**2 - (Z - g.L1) ** 2 - Y**2) + g.a1
    xmin = g.L_M - np.sqrt((Z - g.d) ** 2 * g.tan_a**2 - Y**2 * g.tan_a**2 / g.tan_b**2)
    return xmin, xmax


def in_ideal_space(g: SpaceGeometry, p_VC) -> np.ndarray:
    """Boolean mask: inside the dexterous sphere (eq. 4.77) and the detectable cone (eq. 4.68), depth <= Z_max."""
    p = np.asarray(p_VC, float)
    X, Y, Z = p[..., 0], p[..., 1], p[..., 2]
    sphere = (X - g.a1) ** 2 + Y**2 + (Z - g.L1) ** 2 <= g.r_V**2
    cone = ((X - g.L_M) / g.tan_a) ** 2 + (Y / g.tan_b) ** 2 <= (Z - g.d) ** 2
    return sphere & cone & (Z > g.d) & (Z <= g.Z_max)


def camera_poses(p_VC, R_VC=R_VC_DOWN) -> np.ndarray:
    """X_VC (n, 4, 4) for camera centres p_VC (n, 3), all with orientation R_VC."""
    p = np.atleast_2d(np.asarray(p_VC, float))
    X = np.broadcast_to(np.eye(4), (len(p), 4, 4)).copy()
    X[:, :3, :3] = R_VC
    X[:, :3, 3] = p
    return X


@dataclass
class OperationalSpace:
    """Nodes of the camera operational space.

    Attributes
    ----------
    geometry : SpaceGeometry
    resolution : float
        Grid spacing (m) of the cubic lattice (aligned to the marker's X and Y = 0).
    ideal_nodes : ndarray (m_ideal, 3)
        Lattice points inside sphere ∩ cone (section 4.3.5).
    nodes : ndarray (m, 3)
        The realistic space (section 4.3.6): ideal nodes whose camera pose has an IK solution within Table A.2.
    q : ndarray (m, 6)
        One IK solution per realistic node (the branch nearest ``q_reference``; joints 4, 6
        moved to the 2 pi-equivalent nearest it), used for the energy cost.
    X_VE : ndarray (m, 4, 4)
        ee poses of the realistic nodes.
    """

    geometry: SpaceGeometry
    resolution: float
    ideal_nodes: np.ndarray
    nodes: np.ndarray
    q: np.ndarray
    X_VE: np.ndarray
    R_VC: np.ndarray = field(default_factory=lambda: R_VC_DOWN.copy())

    @property
    def counts(self) -> dict:
        return {
            "ideal": int(len(self.ideal_nodes)),
            "realistic": int(len(self.nodes)),
            "removed_by_joint_limits": int(len(self.ideal_nodes) - len(self.nodes)),
        }


def build_operational_space(
    g: SpaceGeometry | None = None,
    *,
    resolution: float = 0.05,
    L_CE: float = 0.017,
    R_VC=R_VC_DOWN,
    params: RobotParameters = IRB4600,
    q_reference=None,
) -> OperationalSpace:
    """Grid the ideal space at ``resolution`` (m) and reduce it to the realistic one (vectorised).

    Raises
    ------
    EmptyOperationalSpaceError
        When eq. (4.70) is violated (marker too far) or no lattice point falls inside.
    ValueError
        For a non-positive resolution.
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise InvalidArgumentError(f"resolution must be a positive number of metres; got {resolution!r}")
    g = g or geometry()
    zlo, zhi = z_range(g)
    ymax = float(np.nanmax(y_range(g, np.linspace(zlo, zhi, 64))))
    xlo = g.L_M - (zhi - g.d) * g.tan_a
    xhi = g.a1 + g.r_V
    h = resolution
    xs = g.L_M + h * np.arange(math.floor((xlo - g.L_M) / h), math.ceil((xhi - g.L_M) / h) + 1)
    ys = h * np.arange(-math.ceil(ymax / h), math.ceil(ymax / h) + 1)
    zs = h * np.arange(math.floor(zlo / h), math.ceil(zhi / h) + 1)
    P = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    ideal = P[in_ideal_space(g, P)]
    if len(ideal) == 0:
        raise EmptyOperationalSpaceError(f"no grid node inside the operational space at resolution {h} m")
    X_VC = camera_poses(ideal, R_VC)
    X_CE = np.eye(4)
    X_CE[2, 3] = -L_CE
    X_VE = X_VC @ X_CE
    branches = ik_branches(X_VE, params)  # (n, 8, 6), NaN rows invalid
    valid = ~np.isnan(branches).any(axis=-1)
    ok = valid.any(axis=-1)
    if not ok.any():
        raise EmptyOperationalSpaceError("no node of the ideal operational space has an IK solution within Table A.2")
    br = branches[ok]
    if q_reference is None:
        # the Table 3.2 default branch (right-above, q5 > 0) where valid, else the first valid one
        # of the node nearest the centroid of the realistic nodes
        first = np.argmax(valid[ok], axis=-1)
        c = int(np.argmin(np.linalg.norm(ideal[ok] - ideal[ok].mean(axis=0), axis=1)))
        q_reference = br[c, first[c]]
    q_reference = np.asarray(q_reference, float)
    diff = br - q_reference
    diff[..., [3, 5]] = (diff[..., [3, 5]] + np.pi) % (2 * np.pi) - np.pi
    cost = np.where(valid[ok], np.nansum(diff**2, axis=-1), np.inf)
    k = np.argmin(cost, axis=-1)
    idx = np.arange(len(br))
    q = br[idx, k].copy()
    q[:, [3, 5]] = q_reference[[3, 5]] + diff[idx, k][:, [3, 5]]
    return OperationalSpace(g, h, ideal, ideal[ok], q, X_VE[ok], np.asarray(R_VC, float))
