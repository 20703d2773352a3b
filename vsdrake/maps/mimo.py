"""MIMO camera maps of section 3.6: camera-on-robot Psi/phi and camera-and-tool H/hbar.

All forward maps and Jacobians are pure numpy and broadcast over leading batch
dimensions of ``q``. Image features are stacked per marker as
``[u_l, u_r, v]`` in the convention of :mod:`vsdrake.camera` (pixels, left lens
at x = -b/2).

Frames (monogram notation): ``V`` camera-robot base (V-bar), ``T`` tool-robot
base (T-bar), ``E`` a robot's ``ee`` frame (D-H frame 6), ``C`` the stereo
camera frame, ``R_k`` reference markers, ``I_k`` tool markers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

import vsdrake.jit as jit
from vsdrake.camera.stereo import ZED2, StereoCamera
from vsdrake.errors import VsdrakeError
from vsdrake.kinematics import (
    IRB4600,
    RobotParameters,
    UnreachablePoseError,
    forward_kinematics,
    geometric_jacobian,
    inverse_kinematics,
    validate_q,
)
from vsdrake.kinematics.kernels import robot_arrays
from vsdrake.maps import kernels

__all__ = [
    "VisualModel",
    "ToolModel",
    "FeatureError",
    "psi",
    "psi_jacobian",
    "phi",
    "camera_pose_from_features",
    "h_map",
    "tool_view_margin",
    "h_jacobian",
    "hbar",
    "tool_pose_from_features",
    "rigid_registration",
]


class FeatureError(VsdrakeError, ValueError):
    """Raised for an image-feature vector of the wrong size or with non-finite entries."""


def _skew(v):
    v = np.asarray(v)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _inv(X):
    Xi = np.zeros_like(X)
    R = np.swapaxes(X[..., :3, :3], -1, -2)
    Xi[..., :3, :3] = R
    Xi[..., :3, 3] = -(R @ X[..., :3, 3:4])[..., 0]
    Xi[..., 3, 3] = 1.0
    return Xi


def _features(features, n_points: int) -> np.ndarray:
    f = np.asarray(features, dtype=float)
    if f.shape not in ((3 * n_points,), (n_points, 3)):
        raise FeatureError(
            f"expected {3 * n_points} image features ([u_l, u_r, v] for {n_points} markers); got shape {f.shape}"
        )
    if not np.all(np.isfinite(f)):
        raise FeatureError("image features contain non-finite values (NaN or inf): a marker was not measured")
    return f.reshape(n_points, 3)


def rigid_registration(p_A, p_B):
    """X_AB minimising sum |p_A - X_AB p_B|^2 (Kabsch/Umeyama without scale).

    Replaces the pseudo-inverse of eqs. (3.139)/(3.163), which does not return a
    rotation (docs/errata.md).

    Returns
    -------
    X_AB : ndarray (4, 4)
    rms : float
        RMS residual of the registered points (m).
    """
    p_A = np.asarray(p_A, float)
    p_B = np.asarray(p_B, float)
    cA, cB = p_A.mean(axis=0), p_B.mean(axis=0)
    # Kabsch: R = U diag(1, 1, det) V^T from the SVD of the cross-covariance. The same answer as
    # scipy's Rotation.align_vectors (tests/maps/test_mimo.py), 7x faster for three points, which
    # matters in the controller's phi at every update (benchmarks/bench_mimo.py).
    U, _, Vt = np.linalg.svd((p_A - cA).T @ (p_B - cB))
    d = 1.0 if np.linalg.det(U @ Vt) > 0 else -1.0
    X = np.eye(4)
    X[:3, :3] = (U * [1.0, 1.0, d]) @ Vt
    X[:3, 3] = cA - X[:3, :3] @ cB
    resid = p_A - (p_B @ X[:3, :3].T + X[:3, 3])
    return X, float(np.sqrt(np.mean(np.sum(resid**2, axis=1))))


# ----------------------------------------------------------------------------
# Camera-on-robot model (section 3.6.1-3.6.2)
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class VisualModel:
    """P_a_visual of eq. (3.130) plus the reference points P_R^V.

    Attributes
    ----------
    p_VR : ndarray (3, 3)
        Reference markers R1..R3 in V-bar (rows).
    X_EC : ndarray (4, 4)
        Camera frame in the ee frame (eq. 3.120).
    camera : StereoCamera
    params : RobotParameters
    literal_projection : bool
        Evaluate the pinhole formulas also for points behind the camera
        (:meth:`StereoCamera.project_literal`), as the dissertation's block diagrams do: only to
        reproduce its printed chapter-7 scenarios, whose points are never in view (X17).
    """

    p_VR: np.ndarray
    X_EC: np.ndarray
    camera: StereoCamera = ZED2
    params: RobotParameters = IRB4600
    literal_projection: bool = False

    @classmethod
    def from_scene(
        cls, scene, camera: StereoCamera = ZED2, params: RobotParameters = IRB4600, literal_projection: bool = False
    ):
        return cls(
            p_VR=scene.p_VR, X_EC=scene.X_EC, camera=camera, params=params, literal_projection=literal_projection
        )

    @property
    def n_points(self) -> int:
        return int(np.asarray(self.p_VR).shape[0])

    @cached_property
    def kernel_arrays(self):
        """(geo, dh, limits, X_EC, X_CE, p_VR, cam): the constants the compiled maps read (maps.kernels)."""
        geo, dh, limits = robot_arrays(self.params)
        X_EC = np.ascontiguousarray(np.asarray(self.X_EC, float))
        X_CE = np.ascontiguousarray(_inv(X_EC))
        p_VR = np.ascontiguousarray(np.asarray(self.p_VR, float))
        for a in (X_EC, X_CE, p_VR):
            a.flags.writeable = False
        return geo, dh, limits, X_EC, X_CE, p_VR, kernels.camera_array(self.camera)

    @property
    def compiled(self) -> bool:
        """The compiled maps apply: numba on, the reference scene's three markers, the physical projection."""
        return jit.ENABLED and not self.literal_projection and self.n_points == 3


def camera_pose(q_V, model: VisualModel) -> np.ndarray:
    """X_VC(q_V) = X_VE(q_V) X_EC, shape (..., 4, 4)."""
    return forward_kinematics(q_V, model.params) @ model.X_EC


def points_in_camera_visual(q_V, model: VisualModel) -> np.ndarray:
    """P_R^{Vc} of eqs. (3.121)-(3.123), shape (..., n, 3)."""
    if model.compiled and _one_pose(q_V):
        geo, _, _, X_EC, _, p_VR, _ = model.kernel_arrays
        p_C, finite = kernels.visual_points_kernel(q_V, geo, X_EC, p_VR)
        if finite:
            return p_C
    X_CV = _inv(camera_pose(q_V, model))
    return np.einsum("...ij,nj->...ni", X_CV[..., :3, :3], np.asarray(model.p_VR)) + X_CV[..., None, :3, 3]


def psi(q_V, model: VisualModel, *, allow_behind: bool = False) -> np.ndarray:
    """Psi: q_V -> p_R, the stacked stereo features of R1..R3, shape (..., 9) (eqs. 3.125-3.129)."""
    if model.compiled and _one_pose(q_V):
        geo, _, _, X_EC, _, p_VR, cam = model.kernel_arrays
        f, finite = kernels.psi_kernel(q_V, geo, X_EC, p_VR, cam)
        if finite and (allow_behind or not np.isnan(f).any()):
            return f
    p_C = points_in_camera_visual(q_V, model)
    f = (
        model.camera.project_literal(p_C)
        if model.literal_projection
        else model.camera.project(p_C, allow_behind=allow_behind)
    )
    return f.reshape(f.shape[:-2] + (-1,))


def psi_jacobian(q_V, model: VisualModel) -> np.ndarray:
    """J_Psi = dPsi/dq_V, shape (..., 9, 6)."""
    if model.compiled and _one_pose(q_V):
        geo, dh, _, X_EC, _, p_VR, cam = model.kernel_arrays
        J, ok = kernels.psi_jacobian_kernel(q_V, geo, dh, X_EC, p_VR, cam)
        if ok:
            return J
    q_V = validate_q(q_V)
    X_VE = forward_kinematics(q_V, model.params)
    J = geometric_jacobian(q_V, model.params)
    Jv, Jw = J[..., :3, :], J[..., 3:, :]
    X_VC = X_VE @ model.X_EC
    R_VC, o_C = X_VC[..., :3, :3], X_VC[..., :3, 3]
    r_EC = o_C - X_VE[..., :3, 3]
    Jv_C = Jv - _skew(r_EC) @ Jw  # v_C = v_E + w x r_EC
    p_VR = np.asarray(model.p_VR)
    rel = p_VR - o_C[..., None, :]  # (..., n, 3)
    R_CV = np.swapaxes(R_VC, -1, -2)
    # d p_C / dq = R_CV ([p - o_C]x Jw - Jv_C)  (fixed point seen from a moving camera)
    dp = R_CV[..., None, :, :] @ (_skew(rel) @ Jw[..., None, :, :] - Jv_C[..., None, :, :])
    p_C = np.einsum("...ij,...nj->...ni", R_CV, rel)
    Jp = model.camera.projection_jacobian(p_C, literal=model.literal_projection)  # (..., n, 3, 3)
    Jf = Jp @ dp  # (..., n, 3, 6)
    return Jf.reshape(Jf.shape[:-3] + (-1, 6))


def camera_pose_from_features(features, model: VisualModel):
    """Triangulate R1..R3 and register them: X_VC and the registration RMS (m)."""
    f = _features(features, model.n_points)
    p_C = model.camera.triangulate(f)
    return rigid_registration(np.asarray(model.p_VR), p_C)


def _initial_ik(X, q_prev, params, refine):
    """IK of the registered pose; with refinement and a previous estimate, a noisy
    pose just outside the workspace falls back to starting from ``q_prev``."""
    try:
        return inverse_kinematics(X, q_prev=q_prev, params=params)
    except UnreachablePoseError:
        if refine and q_prev is not None:
            return np.array(q_prev, float)
        raise


def _refine_multistart(f, q0, q_prev, fun, jac, free, iterations, flip_q6=True):
    """Refine from the registration's IK solution, its other wrist branch and ``q_prev``;
    return the candidate with the smallest image residual.

    The image residual has local minima near the wrist singularity (q4 flipped by
    ~pi, q5 near 0) when the marker depths are noisy; restarting from the other
    wrist set {q4 + pi, -q5, q6 + pi} (eqs. 3.63.B-3.65.B) and from the previous
    estimate removes most of them.
    """
    starts = [np.array(q0, float)]
    other = starts[0].copy()
    other[3] += np.pi if other[3] <= 0 else -np.pi
    other[4] = -other[4]
    if flip_q6:
        other[5] += np.pi if other[5] <= 0 else -np.pi
    starts.append(other)
    if q_prev is not None:
        starts.append(np.array(q_prev, float))
    best, best_cost = None, np.inf
    for q in starts:
        q = _refine(f, q, fun, jac, free, iterations)
        r = f - fun(q, allow_behind=True)
        cost = r @ r if np.all(np.isfinite(r)) else np.inf
        # Equivalent branches give the same image: keep the earlier (Table 3.2 / q_prev) choice on ties.
        if best is None or cost < best_cost - 1e-12 - 1e-9 * best_cost:
            best, best_cost = q, cost
    return best


def _refine(f, q0, fun, jac, free, iterations):
    """Levenberg-Marquardt on the image residual |fun(q) - f|^2 over the joints in ``free``.

    Pixel noise is isotropic in the image, so this is the maximum-likelihood
    estimate; triangulation + registration alone weights the (poor) stereo depth
    as much as the (good) image-plane directions. A step is accepted only if it
    lowers the residual, so the result is never worse than the initial guess.
    """
    q = np.array(q0, float)
    r = f - fun(q)
    cost = r @ r
    lam = 1e-3
    for _ in range(iterations):
        J = jac(q)[:, free]
        A = J.T @ J
        g = J.T @ r
        while True:
            dq = np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g)
            trial = q.copy()
            trial[free] += dq
            r_trial = f - fun(trial, allow_behind=True)
            cost_trial = r_trial @ r_trial if np.all(np.isfinite(r_trial)) else np.inf
            if cost_trial < cost:
                q, r, cost = trial, r_trial, cost_trial
                lam = max(lam / 10, 1e-9)
                break
            lam *= 10
            if lam > 1e8:
                return q
        if np.max(np.abs(dq)) < 1e-12:
            break
    return q


def phi(features, model: VisualModel, q_prev=None, *, refine: bool = True, iterations: int = 10) -> np.ndarray:
    """phi = Psi^-1: stereo features of R1..R3 -> q_V (eqs. 3.134-3.140).

    Triangulates the three reference points (eqs. 3.28-3.30), registers them
    rigidly against P_R^V (Kabsch; not eq. 3.139's pseudo-inverse), solves IK
    with the Table 3.2 selection (``q_prev`` gives continuity), and by default
    refines q_V by Gauss-Newton on the 9 image residuals (the maximum-likelihood
    estimate under i.i.d. pixel noise). With noise-free features both steps
    give the same answer.

    Raises
    ------
    FeatureError, InvalidDisparityError, UnreachablePoseError
    """
    if not refine and model.compiled:
        f = features
        if type(f) is np.ndarray and f.shape == (3 * model.n_points,) and f.dtype == np.float64:
            if q_prev is None or _one_pose(q_prev):
                geo, _, limits, _, X_CE, p_VR, cam = model.kernel_arrays
                q, status = kernels.phi_kernel(
                    f, _NO_PRIOR if q_prev is None else q_prev, q_prev is not None, X_CE, p_VR, cam, geo, limits
                )
                if status == 0:
                    return q
    f = _features(features, model.n_points).ravel()
    X_VC, _ = camera_pose_from_features(f, model)
    X_VE = X_VC @ _inv(model.X_EC)
    q = _initial_ik(X_VE, q_prev, model.params, refine)
    if refine:
        q = _refine_multistart(
            f,
            q,
            q_prev,
            lambda x, **kw: psi(x, model, **kw),
            lambda x: psi_jacobian(x, model),
            np.arange(6),
            iterations,
        )
    return q


# ----------------------------------------------------------------------------
# Camera-and-tool combined model (section 3.6.3-3.6.4)
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class ToolModel:
    """P_a_tool of eq. (3.155) plus the tool markers P_I^{Te}.

    Attributes
    ----------
    p_TeI : ndarray (k, 3)
        Tool markers in the tool ee frame (k = 2 as in section 6.1, or 3 with the
        optional off-axis marker).
    X_VC : ndarray (4, 4)
        The static camera pose, X_VE(q-bar_V) X_EC.
    X_VT : ndarray (4, 4)
        Tool-robot base in V-bar (eq. 3.145).
    """

    p_TeI: np.ndarray
    X_VC: np.ndarray
    X_VT: np.ndarray = field(default_factory=lambda: np.eye(4))
    camera: StereoCamera = ZED2
    params: RobotParameters = IRB4600

    @classmethod
    def from_scene(
        cls,
        scene,
        q_V=None,
        camera: StereoCamera = ZED2,
        params: RobotParameters = IRB4600,
        camera_params: RobotParameters = IRB4600,
    ):
        """Build from a :class:`~vsdrake.models.scene.Scene`; ``q_V`` defaults to q-bar_V."""
        q_V = scene.q_V_nominal(camera_params) if q_V is None else validate_q(q_V)
        X_VC = forward_kinematics(q_V, camera_params) @ scene.X_EC
        return cls(p_TeI=scene.tool.p_TeI, X_VC=X_VC, X_VT=scene.X_VT, camera=camera, params=params)

    @property
    def n_points(self) -> int:
        return int(np.asarray(self.p_TeI).shape[0])

    @cached_property
    def X_CT(self) -> np.ndarray:
        """Constant part T_E^C T_0^6{visual} T_T^V of eq. (3.150) (computed once: the model is frozen)."""
        X = _inv(np.asarray(self.X_VC, float)) @ np.asarray(self.X_VT, float)
        X.flags.writeable = False
        return X

    @cached_property
    def observable_rank(self) -> int:
        """Generic rank of J_H: 5 if the markers are collinear (rotation about their line is unseen), else 6."""
        p = np.asarray(self.p_TeI, float)
        return 6 if np.linalg.matrix_rank(p[1:] - p[0], tol=1e-9) >= 2 else 5

    @cached_property
    def X_TC(self) -> np.ndarray:
        """Inverse of :attr:`X_CT`."""
        X = _inv(self.X_CT)
        X.flags.writeable = False
        return X

    @cached_property
    def marker_line(self):
        """(unit direction e of the marker line, marker coordinates along it about their mean, marker mean)."""
        m = self.markers
        e = m[-1] - m[0]
        e = e / np.linalg.norm(e)
        return e, (m - m.mean(0)) @ e, m.mean(0)

    @cached_property
    def markers_on_joint6_axis(self) -> bool:
        """All markers on the ee z axis (joint 6's axis): q6 moves none of them."""
        return bool(self.observable_rank == 5 and np.allclose(self.markers[:, :2], 0.0, atol=1e-12))

    @cached_property
    def markers(self) -> np.ndarray:
        """p_TeI as a read-only float array (k, 3)."""
        p = np.array(self.p_TeI, float)
        p.flags.writeable = False
        return p

    @cached_property
    def kernel_arrays(self):
        """(geo, dh, limits, X_CT, X_TC, markers, cam): the constants the compiled maps read (maps.kernels)."""
        geo, dh, limits = robot_arrays(self.params)
        X_CT, X_TC = (np.ascontiguousarray(X[:, :]) for X in (self.X_CT, self.X_TC))
        return geo, dh, limits, X_CT, X_TC, np.ascontiguousarray(self.markers), kernels.camera_array(self.camera)


def _one_pose(q) -> bool:
    """``q`` is one float64 pose (6,), the compiled kernels' input (they check it is finite; else the NumPy
    path validates it)."""
    return type(q) is np.ndarray and q.shape == (6,) and q.dtype == np.float64


def tool_points_in_camera(q_T, model: ToolModel) -> np.ndarray:
    """P_I^{Vc} of eqs. (3.146)-(3.149), shape (..., k, 3)."""
    if jit.ENABLED and _one_pose(q_T):
        geo, _, _, X_CT, _, markers, _ = model.kernel_arrays
        p_C, finite = kernels.tool_points_kernel(q_T, geo, X_CT, markers)
        if finite:
            return p_C
    X_CE = model.X_CT @ forward_kinematics(q_T, model.params)
    if X_CE.ndim == 2:
        return model.markers @ X_CE[:3, :3].T + X_CE[:3, 3]
    return np.einsum("...ij,nj->...ni", X_CE[..., :3, :3], model.markers) + X_CE[..., None, :3, 3]


def tool_view_margin(q_T, model: ToolModel) -> float:
    """:meth:`StereoCamera.view_margin` of the tool markers at q_T (px; < 0 when any is out of view)."""
    if jit.ENABLED and _one_pose(q_T):
        geo, _, _, X_CT, _, markers, cam = model.kernel_arrays
        margin, finite = kernels.tool_view_margin_kernel(q_T, geo, X_CT, markers, cam)
        if finite:
            return margin
    return model.camera.view_margin(tool_points_in_camera(q_T, model))


def h_map(q_T, model: ToolModel, *, allow_behind: bool = False) -> np.ndarray:
    """H: q_T -> p_I, the stacked stereo features of the tool markers, shape (..., 3k) (eqs. 3.151-3.154)."""
    if jit.ENABLED and _one_pose(q_T):
        geo, _, _, X_CT, _, markers, cam = model.kernel_arrays
        if allow_behind:  # one call (a marker behind the camera is NaN)
            f, finite = kernels.tool_features_kernel(q_T, geo, X_CT, markers, cam)
            if finite:
                return f
        else:
            p_C, finite = kernels.tool_points_kernel(q_T, geo, X_CT, markers)
            if finite and bool(np.all(p_C[:, 2] > 0)):
                return kernels.project_kernel(p_C, cam)
    p_C = tool_points_in_camera(q_T, model)
    f = model.camera.project(p_C, allow_behind=allow_behind)
    return f.reshape(f.shape[:-2] + (-1,))


def h_jacobian(q_T, model: ToolModel) -> np.ndarray:
    """J_H = dH/dq_T, shape (..., 3k, 6).

    With the two on-axis markers of section 6.1 the column of joint 6 is zero
    (rank 5; docs/errata.md).
    """
    if jit.ENABLED and _one_pose(q_T):
        geo, dh, _, X_CT, _, markers, cam = model.kernel_arrays
        J, ok = kernels.h_jacobian_kernel(q_T, geo, dh, X_CT, markers, cam)
        if ok:
            return J
    q_T = validate_q(q_T)
    X_TE = forward_kinematics(q_T, model.params)
    J = geometric_jacobian(q_T, model.params)
    Jv, Jw = J[..., :3, :], J[..., 3:, :]
    if q_T.ndim == 1:  # one pose: the same algebra with plain matrix products
        R_CT = model.X_CT[:3, :3]
        r = model.markers @ X_TE[:3, :3].T  # (k, 3) in T
        p_C = (r + X_TE[:3, 3]) @ R_CT.T + model.X_CT[:3, 3]
        dp_C = R_CT @ (Jv - _skew(r) @ Jw)  # (k, 3, 6): v_I = v_E + w x r
        return (model.camera.projection_jacobian(p_C) @ dp_C).reshape(-1, 6)
    r = np.einsum("...ij,nj->...ni", X_TE[..., :3, :3], model.markers)  # (..., k, 3) in T
    # v_I = v_E + w x r  =>  dp_I/dq = Jv - [r]x Jw   (in T), then rotate to C.
    dp_T = Jv[..., None, :, :] - _skew(r) @ Jw[..., None, :, :]
    R_CT = model.X_CT[:3, :3]
    dp_C = R_CT @ dp_T
    p_C = tool_points_in_camera(q_T, model)
    Jf = model.camera.projection_jacobian(p_C) @ dp_C
    return Jf.reshape(Jf.shape[:-3] + (-1, 6))


def _min_rotation(a, b) -> np.ndarray:
    """Smallest rotation taking unit vector a to unit vector b (Rodrigues' formula).

    Written out because ``Rotation.align_vectors`` with a single vector pair is
    version-dependent (SciPy < 1.11 warns and need not return the minimal rotation).
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    a = a / math.sqrt(a @ a)
    b = b / math.sqrt(b @ b)
    v = np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    c = float(a @ b)
    if c < -1 + 1e-12:  # opposite: rotate by pi about any axis perpendicular to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    K = _skew(v)
    return np.eye(3) + K + K @ K / (1 + c)


def tool_pose_from_features(features, model: ToolModel, R_prior=None):
    """Triangulate the tool markers and recover X_TE (ee pose in T-bar) and the fit RMS (m).

    With three non-collinear markers the pose is a Kabsch registration. With
    collinear markers (the section 6.1 layout) the rotation about the marker
    line is unobservable; it is taken from ``R_prior`` (the rotation nearest
    ``R_prior`` whose marker-line direction matches the measurement), or from
    the minimal rotation of the identity if ``R_prior`` is None.
    """
    f = _features(features, model.n_points)
    p_C = model.camera.triangulate(f)
    X_TC = model.X_TC
    p_T = p_C @ X_TC[:3, :3].T + X_TC[:3, 3]
    m = model.markers
    if model.observable_rank == 6:
        return rigid_registration(p_T, m)
    # Collinear markers: fit the line direction (least squares) in both frames.
    e, s_m, m_mean = model.marker_line
    c = p_T.sum(axis=0) / len(p_T)
    d = (p_T - c).T @ s_m
    d /= math.sqrt(d @ d)
    R0 = np.eye(3) if R_prior is None else np.asarray(R_prior, float)
    R = _min_rotation(R0 @ e, d) @ R0
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = c - R @ m_mean
    resid = p_T - (m @ R.T + X[:3, 3])
    return X, math.sqrt(float(np.sum(resid * resid)) / len(p_T))


def hbar(features, model: ToolModel, q_prior=None, *, refine: bool = True, iterations: int = 10) -> np.ndarray:
    """hbar = H^-1: stereo features of the tool markers -> q_T (eqs. 3.158-3.164).

    Rank-5 case (section 6.1's two markers on the tool axis): joint 6 turns the
    tool about that axis and moves no marker, so q6 cannot be measured. It is
    kept from the prior: ``q_T[5] = q_prior[5]`` (0 if ``q_prior`` is None), and
    the other five joints are solved exactly from the measured tool axis and
    flange position. ``q_prior`` also selects the IK branch (Table 3.2
    continuity rules). With a third, off-axis marker all six joints are measured.
    By default the observable joints are refined by Gauss-Newton on the image
    residuals (maximum likelihood under pixel noise).

    Raises
    ------
    FeatureError, InvalidDisparityError, UnreachablePoseError
    """
    if jit.ENABLED and not refine and model.observable_rank == 6 and model.n_points == 3:
        f = features
        if type(f) is np.ndarray and f.shape == (3 * model.n_points,) and f.dtype == np.float64:
            if q_prior is None or _one_pose(q_prior):
                _, _, limits, _, X_TC, markers, cam = model.kernel_arrays
                geo = robot_arrays(model.params)[0]
                q, status = kernels.hbar_kernel(
                    f, _NO_PRIOR if q_prior is None else q_prior, q_prior is not None, X_TC, markers, cam, geo, limits
                )
                if status == 0:
                    return q
    return _hbar_reference(features, model, q_prior, refine=refine, iterations=iterations)


_NO_PRIOR = np.zeros(6)
_NO_PRIOR.flags.writeable = False


def _hbar_reference(features, model: ToolModel, q_prior=None, *, refine: bool = True, iterations: int = 10):
    """:func:`hbar` on NumPy (the path without numba, with refinement, and the one that raises)."""
    f = _features(features, model.n_points).ravel()
    prior = None if q_prior is None else validate_q(q_prior, "q_prior")
    R_prior = None if prior is None else forward_kinematics(prior, model.params)[:3, :3]
    X_TE, _ = tool_pose_from_features(f, model, R_prior=R_prior)
    q = _initial_ik(X_TE, prior, model.params, refine)
    on_axis = model.markers_on_joint6_axis
    if on_axis:
        # Markers on the joint-6 axis: setting q6 leaves every marker where it is.
        q[5] = 0.0 if prior is None else prior[5]
    if refine:
        free = np.arange(5) if on_axis else np.arange(6)
        q = _refine_multistart(
            f,
            q,
            prior,
            lambda x, **kw: h_map(x, model, **kw),
            lambda x: h_jacobian(x, model),
            free,
            iterations,
            flip_q6=not on_axis,
        )
    return q
