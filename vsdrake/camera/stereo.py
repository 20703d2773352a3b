"""Rectified stereo camera model of the ZED 2 (dissertation section 3.2).

Convention (used everywhere in vsdrake: analytic maps, the RgbdSensor rig and
marker detection; see docs/errata.md for how the dissertation's eqs. 3.17-3.30
map onto it):

- Camera frame C at the centre of the baseline, +x right, +y down, +z along
  the optical axis (Drake's RgbdSensor camera-frame convention).
- The left lens is at x = -b/2, the right lens at x = +b/2, both looking
  along +z, with identical intrinsics (a rectified pair).
- Pixel coordinates have their origin at the top-left pixel's centre, so the
  principal point of a W x H image is (W/2 - 1/2, H/2 - 1/2) by default, as in
  Drake's ``CameraInfo``.
- Stereo features are ``[u_l, u_r, v]`` with disparity ``u_l - u_r = f_u b / Z > 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vsdrake.errors import InvalidArgumentError, VsdrakeError

__all__ = [
    "StereoCamera",
    "ZED2",
    "InvalidDisparityError",
    "PointBehindCameraError",
    "InvalidPointError",
    "marker_depth_limit",
]


class InvalidDisparityError(VsdrakeError, ValueError):
    """Raised when triangulating features with zero or negative disparity u_l - u_r."""


class PointBehindCameraError(VsdrakeError, ValueError):
    """Raised when projecting a point that is not in front of both lenses (Z <= 0)."""


class InvalidPointError(VsdrakeError, ValueError):
    """Raised for a point array of the wrong shape or with non-finite values."""


def marker_depth_limit(f_u: float, marker_diameter: float, min_marker_px: float) -> float:
    """Z_max of eq. (4.64): the depth at which a marker images at ``min_marker_px`` pixels.

    Eq. (4.64) mixes millimetres and pixels; in consistent units
    Z_max = f_u [px] * D_H [m] / N_H [px]. For f_u = 1028 px, D_H = 12 mm and
    N_H = 5 px this gives 2.467 m, the dissertation's 2.47 m.
    """
    if marker_diameter <= 0 or min_marker_px <= 0 or f_u <= 0:
        raise InvalidArgumentError(
            f"f_u, marker_diameter and min_marker_px must be > 0; got {f_u}, {marker_diameter}, {min_marker_px}"
        )
    return f_u * marker_diameter / min_marker_px


def _as_points(p, name="p_C") -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise InvalidPointError(f"{name} must have shape (..., 3); got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InvalidPointError(f"{name} contains non-finite values (NaN or inf)")
    return p


@dataclass(frozen=True)
class StereoCamera:
    """Rectified stereo pair; defaults are the ZED 2 at 1920 x 1080 (Table A.3).

    Attributes
    ----------
    f_u, f_v : float
        Focal lengths in pixels, eqs. (3.13)-(3.14): F N_u / W and F N_v / H.
    c_u, c_v : float
        Principal point in pixels (default: image centre, Drake convention).
    baseline : float
        Lens separation b in metres (120 mm).
    width, height : int
        Image size in pixels.
    min_depth, max_depth : float
        Depth range for :meth:`visible`: 0.5 m (focus limit, section 3.2.1) and
        Z_max of eq. (4.64) (2.467 m for a 12 mm marker at 5 px).
    """

    f_u: float = 2.8 * 1920 / 5.23
    f_v: float = 2.8 * 1080 / 2.94
    c_u: float = 1920 / 2 - 0.5
    c_v: float = 1080 / 2 - 0.5
    baseline: float = 0.120
    width: int = 1920
    height: int = 1080
    min_depth: float = 0.5
    max_depth: float = marker_depth_limit(2.8 * 1920 / 5.23, 0.012, 5.0)

    def __post_init__(self):
        for name in ("f_u", "f_v", "baseline", "min_depth", "max_depth"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InvalidArgumentError(f"StereoCamera.{name} must be a finite positive number; got {v!r}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise InvalidArgumentError(f"image size must be positive; got {self.width} x {self.height}")
        if self.max_depth <= self.min_depth:
            raise InvalidArgumentError(f"max_depth ({self.max_depth}) must exceed min_depth ({self.min_depth})")

    def scaled(self, width: int, height: int) -> "StereoCamera":
        """The same optics at another resolution (intrinsics scaled), e.g. 960 x 540."""
        su, sv = width / self.width, height / self.height
        return replace(
            self,
            f_u=self.f_u * su,
            f_v=self.f_v * sv,
            c_u=(self.c_u + 0.5) * su - 0.5,
            c_v=(self.c_v + 0.5) * sv - 0.5,
            width=int(width),
            height=int(height),
        )

    @property
    def fov_x(self) -> float:
        """Horizontal angle of view (rad); eq. (3.175) gives 86.09 deg."""
        return 2 * np.arctan(self.width / 2 / self.f_u)

    @property
    def fov_y(self) -> float:
        """Vertical angle of view (rad); Table A.3 gives 55.35 deg."""
        return 2 * np.arctan(self.height / 2 / self.f_v)

    # -- projection M (eq. 3.26) ------------------------------------------------
    def project_literal(self, p_C) -> np.ndarray:
        """The pinhole formulas of :meth:`project` evaluated for any Z != 0, also behind the camera.

        Not a camera: a point behind the lens has no image. This is the algebra a block-diagram
        simulation (the dissertation's) evaluates, kept to reproduce its printed scenarios
        (docs/errata.md X17); features of points behind the camera are mirrored through the centre.
        """
        p = _as_points(p_C)
        X, Y, Z = p[..., 0], p[..., 1], p[..., 2]
        half_b = 0.5 * self.baseline
        out = np.empty(p.shape)
        out[..., 0] = self.f_u * (X + half_b) / Z + self.c_u
        out[..., 1] = self.f_u * (X - half_b) / Z + self.c_u
        out[..., 2] = self.f_v * Y / Z + self.c_v
        return out

    def project(self, p_C, *, allow_behind: bool = False) -> np.ndarray:
        """Stereo projection M: p_C (..., 3) -> [u_l, u_r, v] (..., 3) in pixels.

        Eqs. (3.21)-(3.25) in the convention of this module:
        u_l = f_u (X + b/2)/Z + c_u, u_r = f_u (X - b/2)/Z + c_u, v = f_v Y/Z + c_v.

        Raises
        ------
        PointBehindCameraError
            If any point has Z <= 0, unless ``allow_behind`` (then its row is NaN).
        """
        p = _as_points(p_C)
        X, Y, Z = p[..., 0], p[..., 1], p[..., 2]
        behind = Z <= 0
        if np.any(behind) and not allow_behind:
            idx = tuple(int(i) for i in np.argwhere(behind)[0])
            raise PointBehindCameraError(
                f"point at index {idx} is behind the camera (Z = {float(Z[idx]):.4g} m <= 0); "
                "only points with Z > 0 in the camera frame can be projected"
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_z = np.where(behind, np.nan, 1.0 / np.where(behind, 1.0, Z))
        half_b = 0.5 * self.baseline
        out = np.empty(p.shape)
        out[..., 0] = self.f_u * (X + half_b) * inv_z + self.c_u
        out[..., 1] = self.f_u * (X - half_b) * inv_z + self.c_u
        out[..., 2] = self.f_v * Y * inv_z + self.c_v
        return out

    def projection_jacobian(self, p_C, *, literal: bool = False) -> np.ndarray:
        """d[u_l, u_r, v]/dp_C, shape (..., 3, 3) (``literal``: of :meth:`project_literal`, any Z != 0)."""
        p = _as_points(p_C)
        X, Y, Z = p[..., 0], p[..., 1], p[..., 2]
        if np.any(Z <= 0) and not (literal and np.all(Z != 0)):
            raise PointBehindCameraError("projection Jacobian requested for a point with Z <= 0")
        half_b = 0.5 * self.baseline
        J = np.zeros(p.shape + (3,))
        J[..., 0, 0] = self.f_u / Z
        J[..., 0, 2] = -self.f_u * (X + half_b) / Z**2
        J[..., 1, 0] = self.f_u / Z
        J[..., 1, 2] = -self.f_u * (X - half_b) / Z**2
        J[..., 2, 1] = self.f_v / Z
        J[..., 2, 2] = -self.f_v * Y / Z**2
        return J

    # -- inverse M^-1 (eqs. 3.27-3.30) -----------------------------------------
    def triangulate(self, features) -> np.ndarray:
        """Inverse stereo map M^-1: [u_l, u_r, v] (..., 3) -> p_C (..., 3).

        Eqs. (3.28)-(3.30) in this module's convention:
        Z = f_u b / (u_l - u_r), X = (u_l + u_r - 2 c_u) Z / (2 f_u), Y = (v - c_v) Z / f_v.

        Raises
        ------
        InvalidDisparityError
            If any disparity u_l - u_r is zero or negative (point at or beyond infinity).
        """
        f = _as_points(features, "features")
        disparity = f[..., 0] - f[..., 1]
        if np.any(disparity <= 0):
            idx = tuple(int(i) for i in np.argwhere(disparity <= 0)[0])
            raise InvalidDisparityError(
                f"disparity u_l - u_r = {float(disparity[idx]):.4g} px at index {idx}; "
                "triangulation needs u_l - u_r > 0 (left lens at x = -b/2)"
            )
        Z = self.f_u * self.baseline / disparity
        out = np.empty(f.shape)
        out[..., 0] = (f[..., 0] + f[..., 1] - 2 * self.c_u) * Z / (2 * self.f_u)
        out[..., 1] = (f[..., 2] - self.c_v) * Z / self.f_v
        out[..., 2] = Z
        return out

    # -- visibility ----------------------------------------------------------
    def in_image(self, features) -> np.ndarray:
        """Both image points inside the image area [-0.5, W-0.5] x [-0.5, H-0.5]."""
        f = np.asarray(features, dtype=float)
        u_ok = (f[..., :2] >= -0.5) & (f[..., :2] <= self.width - 0.5)
        v_ok = (f[..., 2] >= -0.5) & (f[..., 2] <= self.height - 0.5)
        return np.all(u_ok, axis=-1) & v_ok

    def visible(self, p_C, *, margin_px: float = 0.0) -> np.ndarray:
        """True where a point is in front, inside both images and within [min_depth, max_depth].

        ``margin_px`` shrinks the image area (e.g. by a marker's image radius).
        """
        p = _as_points(p_C)
        Z = p[..., 2]
        f = self.project(p, allow_behind=True)
        with np.errstate(invalid="ignore"):
            lo, hi_u, hi_v = -0.5 + margin_px, self.width - 0.5 - margin_px, self.height - 0.5 - margin_px
            inside = (
                np.all((f[..., :2] >= lo) & (f[..., :2] <= hi_u), axis=-1) & (f[..., 2] >= lo) & (f[..., 2] <= hi_v)
            )
        return (Z > 0) & inside & (Z >= self.min_depth) & (Z <= self.max_depth)

    def view_margin(self, p_C) -> float:
        """Smallest signed distance (px) of any point's images to the image border; < 0 when out of view.

        Points behind the camera give -1e6; outside [min_depth, max_depth] the depth
        excess scaled by f_u (so the margin is continuous at the depth limits). This
        is the ``view_margin`` that drives the bumpless switch (>= 0: all measurable).
        """
        pts = _as_points(p_C).reshape(-1, 3).tolist()  # a few points: Python floats are fastest
        half_b = 0.5 * self.baseline
        hi_u, hi_v = self.width - 0.5, self.height - 0.5
        m = math.inf
        for X, Y, Z in pts:
            if not Z > 0:  # behind the camera (or NaN)
                return -1e6
            u_l = self.f_u * (X + half_b) / Z + self.c_u
            u_r = self.f_u * (X - half_b) / Z + self.c_u
            v = self.f_v * Y / Z + self.c_v
            m = min(
                m,
                u_r + 0.5,
                hi_u - u_l,
                v + 0.5,
                hi_v - v,
                self.f_u * (Z - self.min_depth),
                self.f_u * (self.max_depth - Z),
            )
        return m if math.isfinite(m) else -1e6


ZED2 = StereoCamera()
