"""URDF generator for the ABB IRB 4600-45/2.05 (dissertation sections 3.3 and 3.5).

Pure numpy: :func:`irb4600_urdf` returns the URDF text for any
:class:`~vsdrake.kinematics.RobotParameters`, so a perturbed plant (e.g.
``IRB4600.scaled(L2=1.1)``) is a string in memory. The committed
``models/irb4600.urdf`` is this function's output for the nominal parameters
(``python -m vsdrake.models.generate``).

Frames (monogram notation, D-H frames ``i`` of Table 3.1):

- ``base_link`` is D-H frame 0 (floor, z up along joint 1).
- Body ``link{i}`` carries the frame J_i := X_{0,i-1} Rz(q_i), i.e. D-H frame
  ``i-1`` turned by the joint angle. With the D-H link transform
  X_{i-1,i}(q_i) = Rz(q_i) F_i, F_i = Rz(theta_offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
  (eq. 3.35), joint ``i`` is a revolute joint about +z of J_i whose origin in
  its parent J_{i-1} is F_{i-1} (identity for joint 1).
- Frame ``dh{i}`` is D-H frame ``i`` (F_i on ``link{i}``); ``ee`` = ``dh6`` is
  D-H frame 6 including the L_t offset, so ``X_0,ee(q)`` equals
  :func:`vsdrake.kinematics.forward_kinematics` exactly.

The joint angles are ABB's own (same sign and zero).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from vsdrake.errors import VsdrakeError
from vsdrake.kinematics import IRB4600, RobotParameters, dh_table, link_transforms
from vsdrake.models._xml import (
    Rgba,
    escape_comment,
    fmt,
    fmt_vec,
    rot_x,
    rot_y,
    rot_z,
    rpy_from_rotation,
    transform,
)

__all__ = [
    "ModelError",
    "ActuatorParameters",
    "IRB4600_ACTUATOR",
    "motor_electrics",
    "InertialParameters",
    "IRB4600_INERTIA",
    "nearest_valid_principal_moments",
    "link_frame_offsets",
    "link_spatial_inertias",
    "validate_robot_parameters",
    "scaled_parameters",
    "irb4600_urdf",
    "ABB_ORANGE",
    "IRB4600_MAX_SPEED_DEG_S",
    "LENGTH_NAMES",
]

#: Names of the D-H lengths of Table A.1 that :meth:`RobotParameters.scaled` accepts.
LENGTH_NAMES = ("a1", "L1", "L2", "L3", "L4", "Lt")

#: Maximum axis speeds (deg/s) of the IRB 4600-45/2.05 from ABB's product specification (not in the
#: dissertation, whose inner loop has no speed or torque limit); the MIMO scenarios flag runs that exceed them.
IRB4600_MAX_SPEED_DEG_S = (175.0, 175.0, 175.0, 250.0, 250.0, 360.0)

#: ABB orange (approximate), used for links 1-5.
ABB_ORANGE = Rgba(0.95, 0.45, 0.05, 1.0)
_BASE_GREY = Rgba(0.55, 0.55, 0.55, 1.0)
_DARK_GREY = Rgba(0.25, 0.25, 0.27, 1.0)
_METAL = Rgba(0.62, 0.62, 0.64, 1.0)

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")


class ModelError(VsdrakeError, ValueError):
    """Invalid input to a model generator or loader (bad length, name, inertia...)."""


# -- actuators (Table A.4, eqs. 3.104-3.112) ----------------------------------
@dataclass(frozen=True)
class ActuatorParameters:
    """DC motor and gear train of every IRB 4600 joint (Table A.4).

    Attributes
    ----------
    R : float
        Armature resistance (ohm).
    L : float
        Armature inductance (H).
    K_m : float
        Torque constant (N m / A).
    K_b : float
        Back-emf constant in SI units (V s / rad); Table A.4 prints 7 mV/rpm.
    J_a, J_g : float
        Armature and gear moments of inertia at the motor side (kg m^2).
    N : float
        Gear ratio r (motor turns per joint turn), 200:1.
    B_m : float
        Motor viscous damping (N m s / rad) at the motor side.
    effort_limit : float
        Joint torque limit written into the URDF (N m). ``inf``: the plant does
        not saturate; the controllers model saturation themselves.
    """

    R: float = 0.03
    L: float = 0.1e-3
    K_m: float = 0.0674
    K_b: float = 7e-3 * 60.0 / (2.0 * math.pi)
    J_a: float = 0.09847
    J_g: float = 0.05
    N: float = 200.0
    B_m: float = 0.06
    effort_limit: float = math.inf

    def __post_init__(self):
        for name in ("R", "L", "K_m", "K_b", "N"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ModelError(f"ActuatorParameters.{name} must be a finite positive number; got {v!r}")
        for name in ("J_a", "J_g", "B_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ModelError(f"ActuatorParameters.{name} must be finite and >= 0; got {v!r}")
        if not self.effort_limit > 0:
            raise ModelError(f"ActuatorParameters.effort_limit must be > 0 (inf allowed); got {self.effort_limit!r}")

    @property
    def J_m(self) -> float:
        """Rotor plus gear inertia J_m = J_a + J_g at the motor (eq. 3.111), kg m^2."""
        return self.J_a + self.J_g

    @property
    def B(self) -> float:
        """Motor-side damping B = B_m + K_m^2 / R (eq. 3.111), N m s / rad."""
        return self.B_m + self.K_m**2 / self.R

    @property
    def reflected_inertia(self) -> float:
        """J_m N^2: the rotor inertia seen at the joint (Drake's rotor_inertia * gear_ratio^2)."""
        return self.J_m * self.N**2

    @property
    def joint_damping(self) -> float:
        """B N^2: the motor damping seen at the joint, N m s / rad.

        Eq. (3.110) writes J_m/r and B/r because it uses theta_m = q/r; with
        theta_m = N q (a 200:1 reduction turns the motor 200 times per joint
        turn) the joint-side terms are J_m N^2 and B N^2 (docs/errata.md).
        """
        return self.B * self.N**2


IRB4600_ACTUATOR = ActuatorParameters()


def motor_electrics(u, q_dot, actuator: ActuatorParameters = IRB4600_ACTUATOR):
    """Armature voltage, current and electrical power per joint (eqs. 3.100-3.112, 4.24-4.27).

    The plant input is u = (N K_m / R) V (eq. 3.112 with the dissertation's
    r = 1/N), so V = R u / (N K_m) (eq. 4.24). With L/R = 3.3 ms neglected (as
    eq. 3.108 does), the armature current is i = (V - K_m N q_dot) / R and the
    power drawn is P = V i. The L di/dt term of eq. (3.100) is added where the current
    is a state: :func:`vsdrake.models.limits.drive_current` (the limited drives) and
    :func:`vsdrake.search.energy.move_voltage` (the closed-form move).
    """
    a = actuator
    u = np.asarray(u, float)
    q_dot = np.asarray(q_dot, float)
    V = a.R * u / (a.N * a.K_m)
    i = (V - a.K_m * a.N * q_dot) / a.R
    return V, i, V * i


# -- inertial data (Table A.1) ---------------------------------------------------
def _triple_rows(rows, name: str) -> tuple[tuple[float, float, float], ...]:
    a = np.asarray(rows, dtype=float)
    if a.shape != (6, 3) or not np.all(np.isfinite(a)):
        raise ModelError(f"InertialParameters.{name} must be six finite (x, y, z) triples; got shape {a.shape}")
    return tuple(tuple(float(v) for v in r) for r in a)


@dataclass(frozen=True)
class InertialParameters:
    """Link masses, centres of mass and principal moments of Table A.1.

    Centres of mass and moments are given "in the link's own reference frame",
    read as D-H frame ``i`` of link ``i`` (about the COM, along D-H frame i axes).

    Attributes
    ----------
    masses : tuple of 6 float
        kg, links 1..6.
    coms : tuple of 6 (x, y, z)
        p_{i, Ci} in D-H frame i (m).
    moments : tuple of 6 (Ixx, Iyy, Izz)
        Principal moments about the COM along D-H frame i axes (kg m^2), as
        printed. :func:`irb4600_urdf` writes
        :func:`nearest_valid_principal_moments` of each.
    """

    masses: tuple = (3.1, 277.5, 61.9, 31.0, 20.5, 1.0)
    coms: tuple = (
        (0.0, 0.05, 0.0),
        (-0.55, 0.0, 0.02),
        (0.0, 0.0, 0.0),
        (0.0, -0.3755, 0.0),
        (0.0, 0.0, 0.0),
        # Table A.1 prints 0.675 m (probably 0.0675): kept as printed, see docs/errata.md.
        (0.0, 0.675, 0.0),
    )
    moments: tuple = (
        (0.0, 0.35, 0.0),
        (0.13, 0.524, 0.539),
        (0.066, 0.086, 0.0125),
        (1.8e-3, 1.3e-3, 1.8e-3),
        (3e-4, 4e-4, 3e-4),
        (1.5e-4, 1.5e-4, 4e-5),
    )

    def __post_init__(self):
        m = np.asarray(self.masses, dtype=float)
        if m.shape != (6,) or not np.all(np.isfinite(m)) or np.any(m <= 0):
            raise ModelError(f"InertialParameters.masses must be six finite positive masses (kg); got {self.masses!r}")
        object.__setattr__(self, "masses", tuple(float(v) for v in m))
        object.__setattr__(self, "coms", _triple_rows(self.coms, "coms"))
        object.__setattr__(self, "moments", _triple_rows(self.moments, "moments"))
        if np.any(np.asarray(self.moments) < 0):
            raise ModelError("InertialParameters.moments must be >= 0 (principal moments of inertia)")

    def valid_moments(self) -> np.ndarray:
        """(6, 3) moments after :func:`nearest_valid_principal_moments`."""
        return np.array([nearest_valid_principal_moments(I) for I in self.moments])


IRB4600_INERTIA = InertialParameters()

# Rows of A are the triangle inequalities I_b + I_c - I_a >= 0. They also imply
# I >= 0 (adding two of them gives 2 I_c >= 0), so the valid set is the
# simplicial cone {I : A I >= 0}.
_TRIANGLE = np.array([[-1.0, 1.0, 1.0], [1.0, -1.0, 1.0], [1.0, 1.0, -1.0]])


def nearest_valid_principal_moments(I) -> np.ndarray:
    """Euclidean projection of principal moments onto the physically valid cone.

    The valid set is K = {I in R^3 : I_a <= I_b + I_c for every permutation,
    I >= 0}, a closed convex (simplicial) cone. The projection
    argmin_{x in K} ||x - I|| is found exactly by enumerating the 2^3 active
    sets of the three triangle inequalities and keeping the one that satisfies
    the KKT conditions (feasible, non-negative multipliers).

    Parameters
    ----------
    I : array_like (3,)
        Principal moments (I_xx, I_yy, I_zz), kg m^2.

    Returns
    -------
    ndarray (3,)
        The nearest valid triple. A valid triple is returned unchanged. For one
        violated inequality, e.g. I_yy > I_xx + I_zz with excess
        e = I_yy - I_xx - I_zz, the result is I - (e/3) (-1, 1, -1): Table A.1's
        link 3 (0.066, 0.086, 0.0125) -> (0.0685, 0.0835, 0.015) and link 1
        (0, 0.35, 0) -> (0.11667, 0.23333, 0.11667).

    Raises
    ------
    ModelError
        If ``I`` is not three finite numbers.
    """
    try:
        y = np.asarray(I, dtype=float)
    except (TypeError, ValueError):
        y = np.full(0, np.nan)
    if y.shape != (3,) or not np.all(np.isfinite(y)):
        raise ModelError(f"principal moments must be three finite numbers; got {I!r}")
    scale = max(1.0, float(np.abs(y).max()))
    tol = 1e-12 * scale
    if np.all(_TRIANGLE @ y >= -tol):
        return y.copy()
    best = None
    for mask in range(1, 8):
        rows = [k for k in range(3) if mask >> k & 1]
        A = _TRIANGLE[rows]
        # KKT: x = y + A^T mu with mu >= 0 and the active rows A x = 0.
        mu = -np.linalg.solve(A @ A.T, A @ y)
        if np.any(mu < -tol):
            continue
        x = y + A.T @ mu
        if np.all(_TRIANGLE @ x >= -tol):
            d = float(np.sum((x - y) ** 2))
            if best is None or d < best[0]:
                best = (d, x)
    assert best is not None  # the projection onto a closed convex cone exists
    x = best[1]
    x[np.abs(x) < tol] = 0.0
    return x


# -- kinematic chain -----------------------------------------------------------------
def validate_robot_parameters(params: RobotParameters) -> RobotParameters:
    """Check that ``params`` describes a buildable IRB 4600-like arm.

    Raises
    ------
    ModelError
        For a non-finite length, a non-positive L1/L2/L4, a negative a1/L3/Lt,
        or joint limits that are not six (lower < upper) pairs.
    """
    if not isinstance(params, RobotParameters):
        raise ModelError(f"params must be a RobotParameters; got {type(params).__name__}")
    for name in LENGTH_NAMES:
        v = getattr(params, name)
        if not math.isfinite(v):
            raise ModelError(f"robot length {name} must be finite; got {v!r}")
        if name in ("L1", "L2", "L4") and not v > 0:
            raise ModelError(f"robot length {name} must be > 0 m; got {v!r}")
        if v < 0:
            raise ModelError(f"robot length {name} must be >= 0 m; got {v!r}")
    lim = np.asarray(params.joint_limits, dtype=float)
    if lim.shape != (6, 2) or not np.all(np.isfinite(lim)):
        raise ModelError(f"joint_limits must be a finite (6, 2) array of (lower, upper) radians; got shape {lim.shape}")
    bad = np.flatnonzero(lim[:, 0] >= lim[:, 1])
    if bad.size:
        i = int(bad[0])
        raise ModelError(f"joint {i + 1} limits must satisfy lower < upper; got {lim[i].tolist()} rad")
    return params


def scaled_parameters(factors, base: RobotParameters = IRB4600) -> RobotParameters:
    """``base`` with lengths multiplied by ``factors`` (a mapping such as ``{"L2": 1.1}``).

    Raises
    ------
    ModelError
        For an unknown length name (the message lists the valid names) or a
        non-finite / non-positive factor.
    """
    factors = dict(factors)
    unknown = sorted(set(factors) - set(LENGTH_NAMES))
    if unknown:
        raise ModelError(f"unknown robot length name(s) {unknown}; valid names are {list(LENGTH_NAMES)}")
    for k, v in factors.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ModelError(f"scale factor for {k} must be a finite positive number; got {v!r}")
    return validate_robot_parameters(base.scaled(**{k: float(v) for k, v in factors.items()}))


def link_frame_offsets(params: RobotParameters = IRB4600) -> np.ndarray:
    """F_i = Rz(theta_offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i) for i = 1..6, shape (6, 4, 4).

    X_{i-1,i}(q_i) = Rz(q_i) F_i (eq. 3.35); F_i is D-H frame ``i`` in body frame J_i.
    """
    out = np.empty((6, 4, 4))
    for i, (a, alpha, d, offset) in enumerate(dh_table(params)):
        Rz = rot_z(offset)
        out[i] = transform(Rz @ rot_x(alpha), Rz @ np.array([a, 0.0, d]))
    return out


def link_spatial_inertias(
    params: RobotParameters = IRB4600, inertia: InertialParameters = IRB4600_INERTIA
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(mass, p_JiCi, I_Ci_Ji) of each link in its body frame J_i.

    p_JiCi = F_i C_i and I_Ci_Ji = R_Fi diag(I) R_Fi^T with I the projected
    principal moments (:func:`nearest_valid_principal_moments`).
    """
    F = link_frame_offsets(params)
    moments = inertia.valid_moments()
    out = []
    for i in range(6):
        R = F[i, :3, :3]
        p = F[i, :3, :3] @ np.asarray(inertia.coms[i]) + F[i, :3, 3]
        out.append((inertia.masses[i], p, R @ np.diag(moments[i]) @ R.T))
    return out


# -- visual geometry -------------------------------------------------------------------
@dataclass(frozen=True)
class _Visual:
    """A primitive described in the zero-configuration base frame (axis-aligned)."""

    link: int  # 0 = base_link, i = link{i}
    name: str
    shape: str  # "box" | "cylinder"
    center: tuple  # in D-H frame 0 at q = 0
    size: tuple  # box: (x, y, z) extents; cylinder: (radius, length)
    axis: str = "z"  # cylinder axis in D-H frame 0 at q = 0
    color: Rgba = field(default=ABB_ORANGE)


def _box(link, name, lo, hi, color=ABB_ORANGE) -> _Visual:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return _Visual(link, name, "box", tuple((lo + hi) / 2), tuple(hi - lo), color=color)


def _cyl(link, name, axis, start, stop, center, radius, color=ABB_ORANGE) -> _Visual:
    """Cylinder of ``radius`` along ``axis`` from coordinate ``start`` to ``stop`` through ``center``."""
    k = "xyz".index(axis)
    c = np.asarray(center, float).copy()
    c[k] = (start + stop) / 2
    return _Visual(link, name, "cylinder", tuple(c), (radius, abs(stop - start)), axis=axis, color=color)


def _visuals(p: RobotParameters) -> list[_Visual]:
    """Primitives sized to the IRB 4600-45/2.05, placed from the D-H lengths.

    At q = 0 the upper arm is vertical and the forearm points along +x:
    shoulder S = (a1, 0, L1), elbow E = (a1, 0, L1 + L2), wrist centre
    W = (a1 + L4, 0, L1 + L2 + L3), flange face at x = a1 + L4 + Lt.
    """
    a1, L1, L2, L3, L4, Lt = p.a1, p.L1, p.L2, p.L3, p.L4, p.Lt
    S = (a1, 0.0, L1)
    E = (a1, 0.0, L1 + L2)
    zf = L1 + L2 + L3  # forearm (joint 4) axis height
    W = (a1 + L4, 0.0, zf)
    x_wc = a1 + L4
    x_flange = x_wc + Lt
    foot = 0.04
    base_top = min(0.24, 0.5 * L1)
    turret_top = min(base_top + 0.10, L1 - 0.10)
    return [
        # base (D-H frame 0): foot plate and a ~0.5 m grey column.
        _box(0, "base_foot", (-0.34, -0.26, 0.0), (0.28, 0.26, foot), color=_DARK_GREY),
        _cyl(0, "base_column", "z", foot, base_top, (0, 0, 0), 0.25, color=_BASE_GREY),
        # link 1: turret, shoulder housing, axis-2 motor.
        _cyl(1, "turret", "z", base_top, turret_top, (0, 0, 0), 0.24),
        _box(1, "shoulder_housing", (a1 - 0.30, -0.18, turret_top), (a1 + 0.12, 0.18, L1 + 0.06)),
        _cyl(1, "axis2_motor", "y", -0.34, -0.18, S, 0.09, color=_DARK_GREY),
        # link 2: upper arm, ~0.9 m from shoulder to elbow.
        _cyl(2, "shoulder_hub", "y", -0.15, 0.15, S, 0.15),
        _box(2, "upper_arm", (a1 - 0.08, -0.11, L1), (a1 + 0.08, 0.11, L1 + L2)),
        _cyl(2, "elbow_hub", "y", -0.14, 0.14, E, 0.13),
        # link 3: elbow housing spanning the L3 offset, wrist motors at the back.
        _box(3, "elbow_housing", (a1 - 0.22, -0.15, L1 + L2 - 0.10), (a1 + 0.30, 0.15, zf + 0.12)),
        _box(3, "wrist_motors", (a1 - 0.42, -0.12, zf - 0.10), (a1 - 0.22, 0.12, zf + 0.10), color=_DARK_GREY),
        # link 4: forearm tube (rolls about joint 4) up to the wrist fork.
        _cyl(4, "forearm_tube", "x", a1 + 0.30, x_wc - 0.14, W, 0.10),
        _box(4, "wrist_fork_left", (x_wc - 0.16, 0.07, zf - 0.075), (x_wc + 0.06, 0.10, zf + 0.075)),
        _box(4, "wrist_fork_right", (x_wc - 0.16, -0.10, zf - 0.075), (x_wc + 0.06, -0.07, zf + 0.075)),
        # link 5: tilt housing about joint 5 and the nose towards the flange.
        _cyl(5, "tilt_housing", "y", -0.07, 0.07, W, 0.075),
        _cyl(5, "wrist_nose", "x", x_wc, x_flange - 0.02, W, 0.055),
        # link 6: flange disc, its face at the ee origin.
        _cyl(6, "flange", "x", x_flange - 0.02, x_flange, W, 0.05, color=_METAL),
    ]


_CYL_AXIS_ROT = {"x": (0.0, math.pi / 2, 0.0), "y": (math.pi / 2, 0.0, 0.0), "z": (0.0, 0.0, 0.0)}


def _visual_pose_in_link(v: _Visual, X_0J: np.ndarray) -> np.ndarray:
    """X_JV = X_0J(0)^-1 X_0V for a visual placed in the zero-configuration base frame."""
    r, pch, y = _CYL_AXIS_ROT[v.axis] if v.shape == "cylinder" else (0.0, 0.0, 0.0)
    R_0V = rot_z(y) @ rot_y(pch) @ rot_x(r)
    X_0V = transform(R_0V, v.center)
    return np.linalg.inv(X_0J) @ X_0V


def _xyz_rpy(X: np.ndarray) -> str:
    return f'xyz="{fmt_vec(X[:3, 3])}" rpy="{fmt_vec(rpy_from_rotation(X[:3, :3]))}"'


def _origin(X: np.ndarray) -> str:
    return f"<origin {_xyz_rpy(X)}/>"


def _geometry(v: _Visual) -> str:
    if v.shape == "box":
        return f'<box size="{fmt_vec(v.size)}"/>'
    return f'<cylinder radius="{fmt(v.size[0])}" length="{fmt(v.size[1])}"/>'


# -- the URDF ------------------------------------------------------------------------------
def irb4600_urdf(
    params: RobotParameters = IRB4600,
    *,
    name: str = "irb4600",
    actuator: ActuatorParameters = IRB4600_ACTUATOR,
    inertia: InertialParameters = IRB4600_INERTIA,
    reflected_inertia: bool = True,
    damping: bool = True,
) -> str:
    """URDF text of an IRB 4600-45/2.05 with the given D-H lengths.

    Parameters
    ----------
    params : RobotParameters
        D-H lengths and joint limits (Tables A.1, A.2); e.g. ``IRB4600.scaled(L2=1.1)``.
    name : str
        ``<robot name>``, i.e. the default model-instance name in Drake.
    actuator : ActuatorParameters
        Motor and gear data (Table A.4).
    inertia : InertialParameters
        Masses, COMs and principal moments (Table A.1); moments are projected
        onto the physically valid set.
    reflected_inertia : bool
        Write ``drake:rotor_inertia`` = J_a + J_g and ``drake:gear_ratio`` = N, so
        Drake adds J_m N^2 to each diagonal entry of the mass matrix (eq. 3.112).
    damping : bool
        Write the joint viscous damping B N^2 (eq. 3.112, B/r term).

    Returns
    -------
    str
        The URDF document.

    Raises
    ------
    ModelError
        For an invalid name or parameters (see :func:`validate_robot_parameters`).
    """
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ModelError(
            f"robot name must start with a letter or '_' and contain only letters, digits, '_' or '-'; got {name!r}"
        )
    validate_robot_parameters(params)
    if not isinstance(actuator, ActuatorParameters):
        raise ModelError(f"actuator must be an ActuatorParameters; got {type(actuator).__name__}")
    if not isinstance(inertia, InertialParameters):
        raise ModelError(f"inertia must be an InertialParameters; got {type(inertia).__name__}")

    F = link_frame_offsets(params)
    X_zero = link_transforms(np.zeros(6), params)  # X_0J_i(0) = X_{0,i-1}(0)
    inertials = link_spatial_inertias(params, inertia)
    moments = inertia.valid_moments()
    visuals = _visuals(params)
    lim = np.asarray(params.joint_limits, dtype=float)

    out: list[str] = []
    w = out.append
    w('<?xml version="1.0"?>')
    header = f"""
  ABB IRB 4600-45/2.05. GENERATED by `python -m vsdrake.models.generate`
  (vsdrake/models/irb4600.py); do not edit by hand.

  D-H lengths (Table A.1, m): {" ".join(f"{k}={fmt(getattr(params, k))}" for k in LENGTH_NAMES)}
  Body link{{i}} carries J_i = X_0,i-1 Rz(q_i); joint i origin = F_(i-1), F_i =
  Rz(theta_off_i) Tz(d_i) Tx(a_i) Rx(alpha_i) (eq. 3.35); frame dh{{i}} = D-H
  frame i; frame ee = dh6 = D-H frame 6 (flange face, L_t included).
  Joint angles are ABB's own; limits from Table A.2.

  Inertia (Table A.1): COM = F_i C_i, inertia = R_Fi diag(I) R_Fi^T. The
  printed moments of links 1 and 3 violate the triangle inequality; every
  triple is replaced by its Euclidean projection onto the valid cone
  (nearest_valid_principal_moments): link 1 {fmt_vec(inertia.moments[0])} -> {fmt_vec(moments[0])},
  link 3 {fmt_vec(inertia.moments[2])} -> {fmt_vec(moments[2])}.
  Link 6's COM y = {fmt(inertia.coms[5][1])} m is kept as printed although it looks
  like a typo for 0.0675 m (docs/errata.md).

  Actuators (Table A.4): rotor_inertia = J_a + J_g = {fmt(actuator.J_m)} kg m^2,
  gear_ratio = {fmt(actuator.N)}: Drake adds {fmt(actuator.reflected_inertia)} kg m^2 to M_ii.
  Joint damping = (B_m + K_m^2/R) N^2 = {fmt(actuator.joint_damping)} N m s/rad (eq. 3.112).
  A <limit> without "effort" means unlimited joint torque in Drake; the
  controllers model actuator saturation themselves.
"""
    w(f"<!--{escape_comment(header)}-->")
    w(f'<robot name="{name}" xmlns:drake="http://drake.mit.edu">')
    colors = {}
    for v in visuals:
        colors.setdefault(str(v.color), f"color{len(colors)}")
    for rgba, cname in colors.items():
        w(f'  <material name="{cname}"><color rgba="{rgba}"/></material>')

    def link_visuals(k: int, X_0J: np.ndarray) -> None:
        for v in visuals:
            if v.link != k:
                continue
            w(f'    <visual name="{v.name}">')
            w(f"      {_origin(_visual_pose_in_link(v, X_0J))}")
            w(f"      <geometry>{_geometry(v)}</geometry>")
            w(f'      <material name="{colors[str(v.color)]}"/>')
            w("    </visual>")

    # D-H frame 0 on the floor. Massless: it is welded to the world.
    w('  <link name="base_link">')
    link_visuals(0, np.eye(4))
    w("  </link>")
    for i in range(6):
        mass, p_JC, I_J = inertials[i]
        w(f'  <link name="link{i + 1}">')
        w("    <inertial>")
        w(f'      <origin xyz="{fmt_vec(p_JC)}" rpy="0 0 0"/>')
        w(f'      <mass value="{fmt(mass)}"/>')
        w(
            f'      <inertia ixx="{fmt(I_J[0, 0])}" ixy="{fmt(I_J[0, 1])}" ixz="{fmt(I_J[0, 2])}"'
            f' iyy="{fmt(I_J[1, 1])}" iyz="{fmt(I_J[1, 2])}" izz="{fmt(I_J[2, 2])}"/>'
        )
        w("    </inertial>")
        link_visuals(i + 1, X_zero[i])
        w("  </link>")
    for i in range(6):
        parent = "base_link" if i == 0 else f"link{i}"
        origin = np.eye(4) if i == 0 else F[i - 1]
        w(f'  <joint name="joint{i + 1}" type="revolute">')
        w(f'    <parent link="{parent}"/>')
        w(f'    <child link="link{i + 1}"/>')
        w(f"    {_origin(origin)}")
        w('    <axis xyz="0 0 1"/>')
        # No effort attribute = unlimited in Drake (URDF text cannot say "inf").
        effort = "" if math.isinf(actuator.effort_limit) else f' effort="{fmt(actuator.effort_limit)}"'
        w(f'    <limit lower="{fmt(lim[i, 0])}" upper="{fmt(lim[i, 1])}"{effort}/>')
        if damping:
            w(f'    <dynamics damping="{fmt(actuator.joint_damping)}"/>')
        w("  </joint>")
    for i in range(6):
        w(f'  <frame name="dh{i + 1}" link="link{i + 1}" {_xyz_rpy(F[i])}/>')
    w(f'  <frame name="ee" link="link6" {_xyz_rpy(F[5])}/>')
    for i in range(6):
        w(f'  <transmission name="joint{i + 1}_transmission">')
        w("    <type>transmission_interface/SimpleTransmission</type>")
        w(f'    <joint name="joint{i + 1}"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>')
        w(f'    <actuator name="joint{i + 1}_motor">')
        if reflected_inertia:
            w(f'      <drake:rotor_inertia value="{fmt(actuator.J_m)}"/>')
            w(f'      <drake:gear_ratio value="{fmt(actuator.N)}"/>')
        w("    </actuator>")
        w("  </transmission>")
    w("</robot>")
    return "\n".join(out) + "\n"
