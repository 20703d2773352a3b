"""The tool target tied to what the camera sees: the reference markers R1..R3 (issue 11, item 3).

The dissertation's tool target is model-generated: desired features H(q_T_target) through the
*model* camera pose X_VC = X_VE(q-bar_V) X_EC (eq. 6.21, section 7.1.1). A camera-mount error
(the true X_EC differs) or a camera-robot kinematic error moves the true camera, and the loop,
which drives the *measured* features to the model's desired features, then puts the tool where
the model camera would have seen it: 0.2 deg at 1.9 m is about 6.6 mm off the bolt.

The workpiece's reference markers R1..R3 are rigidly tied to the bolt, and the camera sees
them. So the camera pose relative to the workpiece is estimated from their stereo features
(:func:`camera_pose_from_references`: triangulation + Kabsch to start, then the maximum-likelihood
refinement on the nine image residuals), and the tool target's markers are projected through
*that* pose (:func:`reference_tied_features`). Whatever the mount or camera-robot error, the
desired features then describe the tool on the bolt as the true camera sees it; what is left is
the reference markers' measurement error.

The mount error itself is :func:`mount_error_transform`: a 6-vector [dx, dy, dz (mm), rx, ry, rz
(deg)] in the camera frame C, X_EC,true = X_EC E.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from vsdrake.camera.stereo import StereoCamera
from vsdrake.config import ConfigError
from vsdrake.maps.mimo import FeatureError, rigid_registration

__all__ = [
    "MountErrorError",
    "mount_error_transform",
    "camera_pose_from_references",
    "reference_tied_features",
    "target_markers_in_base",
]


class MountErrorError(ConfigError):
    """A camera-mount error that is not six finite numbers."""


def mount_error_transform(error) -> np.ndarray:
    """E (4x4) of a camera-mount error [dx, dy, dz (mm), rx, ry, rz (deg)] in the camera frame C.

    The rotation part is the rotation vector (rx, ry, rz) in degrees; the true camera is
    X_EC,true = X_EC E. ``None`` is the identity.
    """
    if error is None:
        return np.eye(4)
    try:
        e = np.asarray(error, float)
    except (TypeError, ValueError):
        e = np.full(1, np.nan)
    if e.shape != (6,) or not np.all(np.isfinite(e)):
        raise MountErrorError(
            f"camera_mount_error must be 6 finite numbers [dx, dy, dz (mm), rx, ry, rz (deg)]; got {error!r}"
        )
    E = np.eye(4)
    E[:3, :3] = Rotation.from_rotvec(e[3:], degrees=True).as_matrix()
    E[:3, 3] = e[:3] * 1e-3
    return E


def _pose(x, X0):
    """X0 perturbed by the twist x = [rotation vector, translation] (right-multiplied, camera frame)."""
    dX = np.eye(4)
    dX[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    dX[:3, 3] = x[3:]
    return X0 @ dX


def _project(X_BC, p_B, camera: StereoCamera):
    R, o = X_BC[:3, :3], X_BC[:3, 3]
    return camera.project((p_B - o) @ R, allow_behind=True).ravel()


def camera_pose_from_references(features, p_BR, camera: StereoCamera, X_BC_guess=None):
    """X_BC, the stereo camera's pose in the frame B of the reference markers p_BR (n x 3, n >= 3).

    Starts from the triangulated markers registered rigidly (Kabsch), or from ``X_BC_guess``, and
    refines by least squares on the 3n image residuals ([u_l, u_r, v] per marker): under
    i.i.d. pixel noise that is the maximum-likelihood pose, which weights the stereo depth
    (about 28 px of disparity-free image motion per pixel of disparity at 1.9 m) as little as
    it deserves.

    Returns
    -------
    X_BC : ndarray (4, 4)
    rms_px : float
        RMS image residual at the solution (px).

    Raises
    ------
    FeatureError
        Not 3n finite features.
    """
    p_BR = np.asarray(p_BR, float)
    n = p_BR.shape[0]
    f = np.asarray(features, float).ravel()
    if f.shape != (3 * n,) or not np.all(np.isfinite(f)):
        raise FeatureError(
            f"expected {3 * n} finite reference features ([u_l, u_r, v] for {n} markers); got "
            f"{np.asarray(features).shape} with {int(np.sum(~np.isfinite(f)))} non-finite"
        )
    if X_BC_guess is None:
        X0, _ = rigid_registration(p_BR, camera.triangulate(f.reshape(n, 3)))
    else:
        X0 = np.asarray(X_BC_guess, float)
    sol = least_squares(
        lambda x: _project(_pose(x, X0), p_BR, camera) - f, np.zeros(6), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15
    )
    X = _pose(sol.x, X0)
    return X, float(np.sqrt(np.mean(sol.fun**2)))


def target_markers_in_base(X_BTe_target, p_TeI) -> np.ndarray:
    """The tool markers at the target, in the frame B of the reference markers (k x 3)."""
    X = np.asarray(X_BTe_target, float)
    return np.asarray(p_TeI, float) @ X[:3, :3].T + X[:3, 3]


def reference_tied_features(reference_features, p_BR, p_BI_target, camera: StereoCamera, X_BC_guess=None):
    """Desired tool features tied to the observed reference markers.

    The camera pose is :func:`camera_pose_from_references` of ``reference_features``; the
    target's tool markers ``p_BI_target`` (k x 3, same frame B as ``p_BR``) are projected through
    it. Returns (features (3k,), X_BC, reference rms_px).
    """
    X_BC, rms = camera_pose_from_references(reference_features, p_BR, camera, X_BC_guess)
    return _project(X_BC, np.asarray(p_BI_target, float), camera), X_BC, rms
