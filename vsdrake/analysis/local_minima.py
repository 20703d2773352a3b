"""Critical points of the 9x6 camera-adjustment loop (section 7.2.1), pure numpy.

The feedback-only visual loop of Figs. 6.7 / 2.4 is q_fb = C(s)[J_DLS^+(q~) (s* - s)] with an
integrator in C(s) (:mod:`vsdrake.control.adaptive`). With noise-free features q~ = q, and
J_DLS^+ = (J^T J + lambda^2 I)^-1 J^T, so J_DLS^+ e = 0 exactly where J^T e = 0: the loop's
equilibria (features in view) are the critical points of

    V(q) = 0.5 |e(q)|^2,   e(q) = s* - Psi(q)                      (eqs. 6.25, 6.27)

whatever the damping. The DLS changes how fast and along which path the loop gets there, not
where it can stop. This module integrates the quasi-static (Gauss-Newton) flow of that loop,

    q' = J^+(q) W e(q)        (pseudo-time; J^+ the pseudo-inverse or the DLS inverse),

and classifies the points it stops at (gradient -J^T e, Hessian of V by differences of the
analytic gradient). It also searches the camera's pose space directly (a free 6-DOF stereo
camera, no robot, multistart Levenberg-Marquardt), which finds minima of V whether or not the
robot reaches them.

Variants of the loop that the dissertation may have used are options of :func:`gauss_newton_flow`:
the Jacobian at the target (``jacobian="target"``, classic IBVS with L(s*)) or at the start
(``"start"``, one linearisation only), and an output-space reading of eq. (6.33)
(``output_weights``: R3's three coordinates get zero weight). A ``feedforward_tau`` adds the
IK feedforward of section 6.2.3 as a first-order approach q_ff(t) to q-bar.

See docs/errata.md (X12) for the findings.

Frames (monogram notation): ``V`` camera-robot base (V-bar), ``C`` stereo camera frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from vsdrake.control.adaptive import DEFAULT_DELTA, DEFAULT_LAMBDA_MAX, DEFAULT_SIGMA_TH
from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import inverse_kinematics
from vsdrake.maps.mimo import VisualModel, points_in_camera_visual, psi, psi_jacobian

__all__ = [
    "FlowResult",
    "feature_residual",
    "in_view",
    "cost",
    "cost_gradient",
    "cost_hessian",
    "dls_pinv",
    "gauss_newton_flow",
    "refine_critical_point",
    "classify_critical_point",
    "is_local_minimum",
    "pose_features",
    "pose_jacobian",
    "pose_levenberg_marquardt",
    "pose_space_minima",
    "classify_pose_critical_point",
    "refine_pose_critical_point",
    "camera_pose_joints",
    "look_at",
]


# ----------------------------------------------------------------------------- joint space
def feature_residual(q, model: VisualModel, target) -> np.ndarray:
    """e = s* - Psi(q), shape (..., 9); NaN rows for markers behind the camera."""
    return np.asarray(target, float) - psi(q, model, allow_behind=True)


def in_view(q, model: VisualModel) -> np.ndarray:
    """True where every reference marker is visible (in both images, within the depth range)."""
    return np.all(model.camera.visible(points_in_camera_visual(q, model)), axis=-1)


def cost(q, model: VisualModel, target) -> np.ndarray:
    """V(q) = 0.5 |e|^2 (px^2)."""
    e = feature_residual(q, model, target)
    return 0.5 * np.sum(e**2, axis=-1)


def cost_gradient(q, model: VisualModel, target) -> np.ndarray:
    """dV/dq = -J_Psi^T e (px^2/rad), shape (..., 6)."""
    e = feature_residual(q, model, target)
    return -np.einsum("...ij,...i->...j", psi_jacobian(q, model), e)


def cost_hessian(q, model: VisualModel, target, *, step: float = 1e-6):
    """Hessian of V at q by central differences of the analytic gradient.

    Returns
    -------
    H : ndarray (6, 6)
        The full Hessian J^T J - sum_i e_i d^2 Psi_i/dq^2 (symmetrised).
    H_gn : ndarray (6, 6)
        Its Gauss-Newton part J^T J (positive semi-definite by construction).
    """
    q = np.asarray(q, float)
    H = np.empty((6, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = step
        H[:, k] = (cost_gradient(q + d, model, target) - cost_gradient(q - d, model, target)) / (2 * step)
    J = psi_jacobian(q, model)
    return 0.5 * (H + H.T), J.T @ J


def dls_pinv(
    J, *, lambda_max: float = DEFAULT_LAMBDA_MAX, delta: float = DEFAULT_DELTA, sigma_th: float = DEFAULT_SIGMA_TH
) -> np.ndarray:
    """Batched smooth-DLS inverse (eqs. 6.32-6.34) on the normalised singular values sigma_i / sigma_1.

    The same law as :func:`vsdrake.control.adaptive.dls_inverse` (full rank), vectorised over
    leading dimensions of ``J`` (..., m, n).
    """
    U, s, Vt = np.linalg.svd(np.asarray(J, float), full_matrices=False)
    s_min = s[..., -1] / s[..., 0]
    lam = np.where(
        s_min > sigma_th + delta,
        0.0,
        np.where(s_min <= sigma_th, lambda_max, lambda_max * (1 - (s_min - sigma_th) / delta)),
    )
    lam_abs = lam[..., None] * s[..., :1]
    g = s / (s**2 + lam_abs**2)  # eq. (6.32)
    return np.swapaxes(Vt, -1, -2) @ (g[..., :, None] * np.swapaxes(U, -1, -2))


@dataclass
class FlowResult:
    """End of a :func:`gauss_newton_flow` run (arrays over the batch of starts).

    Attributes
    ----------
    q : (N, 6) last joint angles (the last in-view ones if the flow left the view)
    residual : (N, 9) e = s* - Psi(q) there (px)
    residual_px_per_point : (N, 3) max |e| of each marker R1..R3 (px)
    status : (N,) ``"matched"`` (all nine within ``tol_px``), ``"equilibrium"`` (the step
        |q'| fell below ``step_tol`` with e != 0), ``"left_view"`` (the next step would lose a
        marker; stopped), ``"running"`` (``t_max`` reached)
    t : (N,) pseudo-time at the end
    path : (K, N, 6) joint angles every ``record_every`` steps (if requested)
    """

    q: np.ndarray
    residual: np.ndarray
    residual_px_per_point: np.ndarray
    status: np.ndarray
    t: np.ndarray
    path: np.ndarray | None = None


def gauss_newton_flow(
    q0,
    model: VisualModel,
    target,
    *,
    inverse: str = "pinv",
    jacobian: str = "current",
    q_target=None,
    output_weights=None,
    feedforward_tau: float | None = None,
    dt: float = 0.1,
    t_max: float = 60.0,
    tol_px: float = 1e-6,
    step_tol: float = 1e-10,
    stop_if_out_of_view: bool = True,
    record_every: int | None = None,
) -> FlowResult:
    """Explicit-Euler integration of q' = J^+ W (s* - Psi(q)) from a batch of starts.

    This is the quasi-static limit of the feedback-only loop (the inner loop and C(s) only add
    dynamics; the integrator makes J^+ W e = 0 the only rest points). The pseudo-time unit is the
    Gauss-Newton time constant: in the linear regime |e| decays as exp(-t) (with the DLS, a
    damped channel as exp(-rho_i t), rho_i = sigma_i^2 / (sigma_i^2 + lambda^2)).

    Parameters
    ----------
    q0 : (6,) or (N, 6) start joint angles (rad)
    target : (9,) desired features s* (px)
    inverse : {"pinv", "dls"}
        Moore-Penrose pseudo-inverse or the smooth DLS inverse of eqs. (6.32)-(6.35) (:func:`dls_pinv`).
    jacobian : {"current", "target", "start"}
        Where J is evaluated: at q (the adaptive loop of Fig. 6.7), at ``q_target`` (classic IBVS
        with the desired interaction matrix), or at q0 (a single linearisation, section 6.2.1).
    output_weights : (9,), optional
        W = diag(output_weights); the law becomes q' = (W J)^+ W e, a controller designed for the
        weighted plant. ``[1]*6 + [0]*3`` feeds back R1 and R2 only (eq. 6.33 read in output
        coordinates: "only six of nine outputs are controlled"); J_R1R2 (6x6) has rank 5 at every
        pose (rotation about the R1-R2 line moves neither marker), so that direction gets no gain.
    feedforward_tau : float, optional
        With feedforward: q(t) = q_ff(t) + q_fb(t), q_ff = q_target + (q0 - q_target) exp(-t/tau),
        and the flow drives q_fb (section 6.2.3's IK feedforward through a first-order filter).
    dt, t_max : Euler step and horizon (pseudo-time)
    tol_px : all nine |e| below this is ``"matched"``
    step_tol : |q'| (rad per unit pseudo-time) below this with e not matched is ``"equilibrium"``
    stop_if_out_of_view : stop a start when the next step would lose a marker (the diagram's
        controller then holds its output; :class:`~vsdrake.systems.adaptive.AdaptiveYoulaController`).
        With False, every marker must stay in front of the camera (J_Psi is undefined behind it).
    record_every : record q every this many steps in ``path``

    Returns
    -------
    FlowResult
    """
    if inverse not in ("pinv", "dls"):
        raise InvalidArgumentError(f"inverse must be 'pinv' or 'dls'; got {inverse!r}")
    if jacobian not in ("current", "target", "start"):
        raise InvalidArgumentError(f"jacobian must be 'current', 'target' or 'start'; got {jacobian!r}")
    if (jacobian == "target" or feedforward_tau is not None) and q_target is None:
        raise InvalidArgumentError("q_target is needed for jacobian='target' and for feedforward_tau")
    q0 = np.asarray(q0, float)
    single = q0.ndim == 1
    q0 = np.atleast_2d(q0)
    n = len(q0)
    target = np.asarray(target, float)
    w = np.ones(9) if output_weights is None else np.asarray(output_weights, float)
    if w.shape != (9,):
        raise InvalidArgumentError(f"output_weights must have 9 entries; got shape {w.shape}")

    def inv(J):  # the controller is designed for the weighted plant W J (rank 5 if R3 is dropped)
        WJ = w[:, None] * J
        return np.linalg.pinv(WJ, rcond=1e-10) if inverse == "pinv" else dls_pinv(WJ)

    J_fixed = None
    if jacobian == "target":
        J_fixed = np.broadcast_to(psi_jacobian(np.asarray(q_target, float), model), (n, 9, 6))
    elif jacobian == "start":
        J_fixed = psi_jacobian(q0, model)
    P_fixed = None if J_fixed is None else inv(J_fixed)
    q_bar = None if q_target is None else np.asarray(q_target, float)

    def q_of(q_fb, t, idx=slice(None)):
        if feedforward_tau is None:
            return q_fb
        return q_fb + q_bar + (q0[idx] - q_bar) * np.exp(-t / feedforward_tau)[..., None]

    q_fb = q0.copy() if feedforward_tau is None else np.zeros_like(q0)
    t = np.zeros(n)
    status = np.full(n, "running", dtype=object)
    active = np.ones(n, bool)
    path = []
    steps = int(np.ceil(t_max / dt))
    for k in range(steps + 1):
        a = np.flatnonzero(active)
        if record_every and k % record_every == 0:
            path.append(np.array(q_of(q_fb, t), copy=True))
        if len(a) == 0 or k == steps:
            break
        q = q_of(q_fb[a], t[a], a)
        e = feature_residual(q, model, target)
        # with feedforward, judge only once q_ff has arrived (20 time constants)
        settled = np.ones(len(a), bool) if feedforward_tau is None else t[a] > 20 * feedforward_tau
        matched = np.all(np.abs(e) <= tol_px, axis=1) & settled
        P = inv(psi_jacobian(q, model)) if P_fixed is None else P_fixed[a]
        dq = np.einsum("nij,nj->ni", P, e * w)
        still = (np.linalg.norm(dq, axis=1) < step_tol) & ~matched & settled
        status[a[matched]] = "matched"
        status[a[still]] = "equilibrium"
        go = ~(matched | still)
        q_next = q_of(q_fb[a] + dt * dq, t[a] + dt, a)
        lost = go & ~in_view(q_next, model) if stop_if_out_of_view else np.zeros(len(a), bool)
        status[a[lost]] = "left_view"
        go &= ~lost
        q_fb[a[go]] += dt * dq[go]
        t[a[go]] += dt
        active[a[~go]] = False
    q = q_of(q_fb, t)
    e = feature_residual(q, model, target)
    pp = np.abs(e.reshape(n, 3, 3)).max(axis=2)
    res = FlowResult(
        q=q, residual=e, residual_px_per_point=pp, status=status, t=t, path=np.array(path) if record_every else None
    )
    if single:
        res = FlowResult(
            q=q[0],
            residual=e[0],
            residual_px_per_point=pp[0],
            status=status[0],
            t=t[0],
            path=res.path[:, 0] if record_every else None,
        )
    return res


def refine_critical_point(q, model: VisualModel, target, *, iterations: int = 30, grad_tol: float = 1e-9) -> np.ndarray:
    """Newton's method on dV/dq = 0 (numerical Hessian), to polish a point the flow stopped near."""
    q = np.array(q, float)
    for _ in range(iterations):
        g = cost_gradient(q, model, target)
        if np.linalg.norm(g) < grad_tol:
            break
        H, _ = cost_hessian(q, model, target)
        q = q - np.linalg.solve(H, g)
    return q


def classify_critical_point(q, model: VisualModel, target, *, grad_tol: float = 1e-6) -> dict:
    """Gradient, Hessian spectrum and kind of a (candidate) critical point of V in joint space.

    ``kind`` is ``"minimum"`` (Hessian positive definite), ``"saddle"`` (indefinite), ``"maximum"``,
    ``"degenerate"`` (a zero eigenvalue within 1e-9 of the largest), or ``"not critical"``
    (|dV/dq| > grad_tol, in px^2/rad).
    """
    q = np.asarray(q, float)
    g = cost_gradient(q, model, target)
    H, H_gn = cost_hessian(q, model, target)
    ev = np.linalg.eigvalsh(H)
    e = feature_residual(q, model, target)
    scale = np.abs(ev).max()
    if np.linalg.norm(g) > grad_tol:
        kind = "not critical"
    elif np.min(np.abs(ev)) < 1e-9 * scale:
        kind = "degenerate"
    elif ev[0] > 0:
        kind = "minimum"
    elif ev[-1] < 0:
        kind = "maximum"
    else:
        kind = "saddle"
    return {
        "kind": kind,
        "gradient_norm": float(np.linalg.norm(g)),
        "hessian_eigenvalues": ev,
        "gauss_newton_eigenvalues": np.linalg.eigvalsh(H_gn),
        "cost_px2": float(0.5 * e @ e),
        "residual_px_per_point": np.abs(e.reshape(3, 3)).max(axis=1),
        "in_view": bool(in_view(q, model)),
    }


def is_local_minimum(q, model: VisualModel, target, *, grad_tol: float = 1e-6) -> bool:
    """True if q is a critical point of V with a positive-definite Hessian (e may be zero)."""
    return classify_critical_point(q, model, target, grad_tol=grad_tol)["kind"] == "minimum"


# ----------------------------------------------------------------------------- pose space
def _skew(v):
    v = np.asarray(v, float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def look_at(p_VC, p_V_target, roll: float = 0.0) -> np.ndarray:
    """X_VC of a camera at ``p_VC`` whose optical axis (+z_C) points at ``p_V_target``, rolled by ``roll``."""
    z = np.asarray(p_V_target, float) - np.asarray(p_VC, float)
    z /= np.linalg.norm(z)
    a = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    X = np.eye(4)
    X[:3, :3] = np.c_[x, np.cross(z, x), z] @ Rotation.from_rotvec([0.0, 0.0, roll]).as_matrix()
    X[:3, 3] = p_VC
    return X


def pose_features(X_VC, model: VisualModel) -> np.ndarray:
    """Stereo features of R1..R3 seen from a free camera pose X_VC (..., 4, 4) -> (..., 9); NaN if behind."""
    X_VC = np.asarray(X_VC, float)
    R, o = X_VC[..., :3, :3], X_VC[..., :3, 3]
    p_C = np.einsum("...ji,...nj->...ni", R, np.asarray(model.p_VR) - o[..., None, :])
    f = model.camera.project(p_C, allow_behind=True)
    return f.reshape(f.shape[:-2] + (-1,))


def pose_jacobian(X_VC, model: VisualModel) -> np.ndarray:
    """d features / d[delta p_VC, delta theta_V] for X_VC -> (exp([delta theta]) R_VC, p_VC + delta p), (..., 9, 6).

    Perturbations are in V-bar (world frame): dp_C = R_CV (-delta p + [p_VR - p_VC]x delta theta).
    """
    X_VC = np.asarray(X_VC, float)
    R, o = X_VC[..., :3, :3], X_VC[..., :3, 3]
    rel = np.asarray(model.p_VR) - o[..., None, :]
    R_CV = np.swapaxes(R, -1, -2)[..., None, :, :]
    eye = np.broadcast_to(np.eye(3), rel.shape[:-1] + (3, 3))
    dp = R_CV @ np.concatenate([-eye, _skew(rel)], axis=-1)  # (..., n, 3, 6)
    p_C = np.einsum("...ji,...nj->...ni", R, rel)
    Jf = model.camera.projection_jacobian(p_C) @ dp
    return Jf.reshape(Jf.shape[:-3] + (-1, 6))


def _retract(X_VC, d):
    X = np.array(X_VC, float, copy=True)
    X[..., :3, :3] = (
        Rotation.from_rotvec(d[..., 3:].reshape(-1, 3)).as_matrix().reshape(d.shape[:-1] + (3, 3)) @ X[..., :3, :3]
    )
    X[..., :3, 3] += d[..., :3]
    return X


def pose_levenberg_marquardt(X0_VC, model: VisualModel, target, *, iterations: int = 200, min_depth: float = 0.05):
    """Batched Levenberg-Marquardt on V(X) = 0.5 |s* - f(X)|^2 over free camera poses (N, 4, 4).

    Steps that put a marker closer than ``min_depth`` to the camera plane are rejected.
    Returns (X_VC (N, 4, 4), residual (N, 9)).
    """
    X = np.array(X0_VC, float)
    target = np.asarray(target, float)
    n = len(X)
    mu = np.full(n, 1e-3)

    def res(Xb):
        e = target - pose_features(Xb, model)
        rel = np.asarray(model.p_VR) - Xb[..., None, :3, 3]
        z = np.einsum("...j,...nj->...n", Xb[..., :3, 2], rel)
        bad = np.any(z < min_depth, axis=-1) | ~np.all(np.isfinite(e), axis=-1)
        return e, np.where(bad, np.inf, 0.5 * np.sum(np.where(np.isfinite(e), e, 0.0) ** 2, axis=-1))

    e, c = res(X)
    for _ in range(iterations):
        ok = np.isfinite(c)
        if not np.any(ok):
            break
        J = np.zeros((n, 9, 6))
        J[ok] = pose_jacobian(X[ok], model)
        A = np.einsum("nij,nik->njk", J, J)
        g = np.einsum("nij,ni->nj", J, np.where(np.isfinite(e), e, 0.0))
        diag = np.einsum("nii->ni", A)
        d = np.zeros((n, 6))
        d[ok] = np.linalg.solve(
            A[ok] + mu[ok, None, None] * (np.eye(6) * (diag[ok, :, None] + 1e-12)), g[ok][..., None]
        )[..., 0]
        X_try = _retract(X, d)
        e_try, c_try = res(X_try)
        better = c_try < c
        X[better], e[better], c[better] = X_try[better], e_try[better], c_try[better]
        mu = np.where(better, np.maximum(mu / 10, 1e-12), np.minimum(mu * 10, 1e12))
    return X, e


def pose_space_minima(
    model: VisualModel,
    target,
    *,
    n_starts: int = 500,
    seed: int = 0,
    distance=(0.6, 2.5),
    aim_sigma: float = 0.3,
    iterations: int = 300,
    grad_tol: float = 1e-4,
    cluster_tol: float = 1e-4,
) -> list[dict]:
    """All minima of V over free camera poses found from ``n_starts`` random starts.

    Starts: camera positions at ``distance`` (m) from the markers' centroid in uniformly random
    directions, aimed at the centroid plus N(0, aim_sigma^2) m, with a uniformly random roll.
    Each start runs :func:`pose_levenberg_marquardt`; converged ends (|gradient| < grad_tol
    px^2/(m or rad)) are clustered (position and rotation within ``cluster_tol``).

    Returns
    -------
    list of dict, most frequent first: ``X_VC``, ``count``, and the entries of
    :func:`classify_pose_critical_point`.
    """
    rng = np.random.default_rng(seed)
    c = np.asarray(model.p_VR).mean(axis=0)
    u = rng.normal(size=(n_starts, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    p = c + rng.uniform(*distance, size=(n_starts, 1)) * u
    X0 = np.stack(
        [look_at(p[k], c + rng.normal(scale=aim_sigma, size=3), rng.uniform(-np.pi, np.pi)) for k in range(n_starts)]
    )
    X, e = pose_levenberg_marquardt(X0, model, target, iterations=iterations)
    found: list[dict] = []
    for k in range(n_starts):
        if not np.all(np.isfinite(e[k])):
            continue
        g = pose_jacobian(X[k], model).T @ e[k]
        if np.linalg.norm(g) > grad_tol:
            continue
        for f in found:
            dR = Rotation.from_matrix(f["X_VC"][:3, :3].T @ X[k, :3, :3]).magnitude()
            if np.linalg.norm(f["X_VC"][:3, 3] - X[k, :3, 3]) < cluster_tol and dR < cluster_tol:
                f["count"] += 1
                break
        else:
            found.append({"X_VC": X[k].copy(), "count": 1, **classify_pose_critical_point(X[k], model, target)})
    return sorted(found, key=lambda f: -f["count"])


def classify_pose_critical_point(X_VC, model: VisualModel, target, *, step: float = 1e-6) -> dict:
    """Gradient and Hessian of V at a free camera pose, in local world-frame coordinates
    [delta p_VC (m), delta theta (rad)] (definiteness at a critical point does not depend on them)."""
    X_VC = np.asarray(X_VC, float)
    target = np.asarray(target, float)
    g, H = _pose_gradient_and_hessian(X_VC, model, target, step)
    ev = np.linalg.eigvalsh(H)
    e = target - pose_features(X_VC, model)
    p_C = (np.asarray(model.p_VR) - X_VC[:3, 3]) @ X_VC[:3, :3]
    return {
        "gradient_norm": float(np.linalg.norm(g)),
        "hessian_eigenvalues": ev,
        "kind": "minimum" if ev[0] > 0 else ("saddle" if ev[-1] > 0 else "maximum"),
        "cost_px2": float(0.5 * e @ e),
        "residual_px_per_point": np.abs(e.reshape(3, 3)).max(axis=1),
        "depths_m": p_C[:, 2],
        "visible": model.camera.visible(p_C),
    }


def _pose_gradient_and_hessian(X_VC, model, target, step=1e-6):
    def grad(d):
        Xd = _retract(X_VC, d)
        return -pose_jacobian(Xd, model).T @ (target - pose_features(Xd, model))

    H = np.empty((6, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = step
        H[:, k] = (grad(d) - grad(-d)) / (2 * step)
    return grad(np.zeros(6)), 0.5 * (H + H.T)


def refine_pose_critical_point(
    X0_VC, model: VisualModel, target, *, iterations: int = 100, max_step: float = 0.1, grad_tol: float = 1e-9
) -> np.ndarray:
    """Newton's method on the pose-space gradient of V from X0_VC: converges to the nearby
    critical point of any kind (minimum or saddle). Steps are capped at ``max_step`` (m / rad)."""
    X = np.array(X0_VC, float)
    target = np.asarray(target, float)
    for _ in range(iterations):
        g, H = _pose_gradient_and_hessian(X, model, target)
        if np.linalg.norm(g) < grad_tol:
            break
        d = -np.linalg.solve(H, g)
        d *= min(1.0, max_step / np.linalg.norm(d))
        X = _retract(X, d)
    return X


def camera_pose_joints(X_VC, model: VisualModel, q_prev=None) -> np.ndarray:
    """Camera-robot joints that put the camera at X_VC (IK of X_VC X_EC^-1, Table 3.2 selection).

    Raises
    ------
    UnreachablePoseError
        No IK branch within the joint limits reaches the pose.
    """
    X_VE = np.asarray(X_VC, float) @ np.linalg.inv(np.asarray(model.X_EC, float))
    return inverse_kinematics(X_VE, q_prev=q_prev, params=model.params)
