"""Adaptive MIMO outer-loop Youla controller (chapter 6), pure numpy.

Design (eqs. 6.5-6.19, 6.30-6.33): the linearised outer plant is
G(s) = J T_in(s), J = U Sigma V^T (6x6 tool J_H, 9x6 visual J_Psi). Per
decoupled channel i the plant is sigma_i T_in(s); the Youla target is the
Butterworth-like T2(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2) (eq. 6.14), padded
with zeros for the outputs no input reaches (eq. 6.33). Eqs. (6.16)-(6.19) give

    Gc(s) = V diag(1/sigma_i) U_r^T  *  C(s),
    C(s)  = T2 / (T_in (1 - T2)) = wn^2 (tau s + 1)^3 / ((3 tau s + 1) s (s + 2 zeta wn)),

i.e. **one fixed LTI filter C(s) times a time-varying matrix gain** (the
pseudo-inverse of J). Section 6.3 replaces each 1/sigma_i in the control law by
the damped least-squares gain sigma_i / (sigma_i^2 + lambda^2) (eqs. 6.32-6.33)
with the smooth damping of eq. (6.34) (lambda_max = delta = 0.01, eq. 6.35).

Choices the dissertation leaves open (docs/errata.md section 11):

* Units of sigma_th, delta and lambda_max: J is in px/rad, so the printed 0.01 has
  no meaning until a scale is fixed. The damping acts on the *normalised* singular
  values sigma_i / sigma_1 of J, g_i = sigma_i / (sigma_i^2 + (lambda sigma_1)^2),
  with sigma_th = 1e-3 (stated default) and lambda_max = delta = 0.01 as printed.
* Which sigma_min sets lambda (errata X4): section 6.3 damps "at or near a singular
  configuration" of the manipulator and keeps "the undamped inverse in well-conditioned
  regions". The feature Jacobian's own sigma_min / sigma_1 (J_H 0.0057, J_Psi 0.0074 at
  the reference targets) lies inside eq. (6.34)'s band at every working pose, far from
  any singularity of the arm: it measures the camera's weak (depth) direction, not a
  singularity. So the controllers pass ``damping_sigma`` = the arm's own measure
  (:func:`vsdrake.kinematics.singularity_measure`, 0.12 at the tool target); without it,
  lambda follows J's sigma_min / sigma_1 (``dls_measure="features"``, the reading before).
* Structural rank: with the two on-axis tool markers J_H has rank 5 at every pose
  (docs/errata.md M2). The structurally zero singular value is excluded from
  sigma_min (otherwise eq. 6.34 would damp every channel all the time) and its
  direction (joint 6) gets zero feedback gain: it is driven by feedforward only.
* Where the DLS acts: in the control law (the gain in front of C(s)), which keeps
  the integral action of every channel. Applying it inside M_Y (eq. 6.15) and then
  evaluating (6.17)-(6.19) literally changes each damped channel's *filter* to
  1/(s^2 + 2 zeta wn s + (1 - rho_i) wn^2), rho_i = sigma_i^2/(sigma_i^2 + lambda^2),
  which removes the integrator (finite DC gain, steady-state error); both readings
  coincide when lambda = 0. Both are implemented in :func:`direct_controller_response`
  and compared in the tests.
* Order of gain and filter for a time-varying J: gain first, q_fb = C(s)[J_DLS^+(t) e],
  so the filter (with its integrator) lives in joint space, and the unobservable
  joint's integrator never charges.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

import vsdrake.jit as jit
from vsdrake.control.kernels import dls_gain_kernel, features_lost_kernel, filter_step_kernel
from vsdrake.control.youla import inner_loop_T, model_linearization_design, second_order_T
from vsdrake.errors import InvalidArgumentError

__all__ = [
    "DEFAULT_LAMBDA_MAX",
    "DEFAULT_DELTA",
    "DEFAULT_SIGMA_TH",
    "FEATURE_GUARD",
    "DLS_MEASURES",
    "check_dls_measure",
    "features_lost",
    "smooth_damping",
    "DlsInverse",
    "dls_inverse",
    "outer_loop_filter",
    "outer_loop_filter_polynomials",
    "AdaptiveYoulaLaw",
    "gain_filter_response",
    "direct_controller_response",
]

#: eq. (6.35)
DEFAULT_LAMBDA_MAX = 0.01
#: eq. (6.35)
DEFAULT_DELTA = 0.01
#: sigma_th on the normalised scale sigma/sigma_1 (not given in the dissertation; stated here)
DEFAULT_SIGMA_TH = 1e-3
#: Guard for a feature Jacobian that is near-singular for a camera reason (e.g. markers along one viewing ray)
#: while the arm is not: with ``damping_sigma`` given, eq. (6.34) is also applied to J's own sigma_min / sigma_1
#: with this (sigma_th, delta), and the larger lambda is used. 1e-3 is five times below J's smallest value at any
#: working pose of the reference scene (J_H 0.0052-0.0057, J_Psi 0.0074), so it acts only on degenerate views.
FEATURE_GUARD = (1e-4, 9e-4)
#: What eq. (6.34)'s sigma_min is taken from (errata X4): the arm's singularity measure, or J's own.
DLS_MEASURES = ("kinematic", "features")


def check_dls_measure(value: str) -> str:
    """``value`` if it names one of :data:`DLS_MEASURES`, else an InvalidArgumentError saying which are valid."""
    if value not in DLS_MEASURES:
        raise InvalidArgumentError(
            f"dls_measure must be 'kinematic' (the arm's singularity measure) or 'features' (the "
            f"feature Jacobian's sigma_min / sigma_1, errata X4); got {value!r}"
        )
    return value


def features_lost(features, valid) -> bool:
    """True if any ``valid`` entry is < 0.5 or any feature is NaN / inf (the controller then holds)."""
    if jit.ENABLED and type(features) is np.ndarray and type(valid) is np.ndarray:
        if features.dtype == np.float64 and valid.dtype == np.float64 and features.ndim == valid.ndim == 1:
            return features_lost_kernel(features, valid)
    return bool(np.any(np.asarray(valid) < 0.5) or not np.all(np.isfinite(features)))


def _check_positive(name, value, allow_zero=False):
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InvalidArgumentError(f"{name} must be a finite number {'>=' if allow_zero else '>'} 0; got {value!r}")
    return v


def smooth_damping(
    sigma_min: float,
    *,
    lambda_max: float = DEFAULT_LAMBDA_MAX,
    delta: float = DEFAULT_DELTA,
    sigma_th: float = DEFAULT_SIGMA_TH,
) -> float:
    """Eq. (6.34): 0 above sigma_th + delta, lambda_max below sigma_th, linear in between."""
    lambda_max = _check_positive("lambda_max", lambda_max, allow_zero=True)
    delta = _check_positive("delta", delta)
    sigma_th = _check_positive("sigma_th", sigma_th, allow_zero=True)
    s = float(sigma_min)
    if not np.isfinite(s):
        raise InvalidArgumentError(f"sigma_min must be finite; got {sigma_min!r}")
    if s > sigma_th + delta:
        return 0.0
    if s <= sigma_th:
        return lambda_max
    return lambda_max * (1.0 - (s - sigma_th) / delta)


@dataclass(frozen=True)
class DlsInverse:
    """The regularised inverse of J and what it was built from.

    Attributes
    ----------
    J_pinv : (n_in, n_out) the DLS inverse V_r diag(g_i) U_r^T (eq. 6.33)
    U, singular_values, Vt : full SVD of J
    rank : structural rank used (directions beyond it get zero gain)
    sigma_min : smallest of the first ``rank`` singular values, normalised by the scale
    damping_sigma : the value eq. (6.34) was evaluated at (sigma_min, or the caller's measure)
    lam : damping lambda of eq. (6.34) (normalised scale)
    scale : the singular-value scale (sigma_1 by default), px/rad
    gains : g_i = sigma_i / (sigma_i^2 + (lam scale)^2), length rank
    rho : sigma_i g_i (1 = undamped), length rank
    """

    J_pinv: np.ndarray
    U: np.ndarray
    singular_values: np.ndarray
    Vt: np.ndarray
    rank: int
    sigma_min: float
    damping_sigma: float
    lam: float
    scale: float
    gains: np.ndarray
    rho: np.ndarray

    @property
    def unobserved_directions(self) -> np.ndarray:
        """Joint-space directions with zero feedback gain (columns), (n_in, n_in - rank)."""
        return self.Vt[self.rank :].T


def dls_inverse(
    J,
    *,
    rank: int | None = None,
    lambda_max: float = DEFAULT_LAMBDA_MAX,
    delta: float = DEFAULT_DELTA,
    sigma_th: float = DEFAULT_SIGMA_TH,
    sigma_scale: float | None = None,
    damping_sigma: float | None = None,
) -> DlsInverse:
    """SVD of J (eq. 6.30) and the smooth DLS inverse (eqs. 6.32-6.34).

    Parameters
    ----------
    J : (n_out, n_in) with n_out >= n_in
    rank : int, optional
        Structural rank (5 for the two on-axis tool markers). Default: n_in.
    sigma_scale : float, optional
        Scale for eq. (6.34)'s thresholds; default sigma_1 of this J.
    damping_sigma : float, optional
        The (normalised) sigma_min that eq. (6.34) is evaluated at, e.g. the arm's
        :func:`~vsdrake.kinematics.singularity_measure`; default this J's sigma_min / scale. When given,
        J's own sigma_min / scale still damps below :data:`FEATURE_GUARD` (a degenerate view).
    """
    J = np.asarray(J, float)
    if J.ndim != 2 or J.shape[0] < J.shape[1]:
        raise InvalidArgumentError(f"J must be a 2-D (n_out, n_in) matrix with n_out >= n_in; got shape {J.shape}")
    if not np.all(np.isfinite(J)):
        raise InvalidArgumentError("J has non-finite entries")
    n_in = J.shape[1]
    r = n_in if rank is None else int(rank)
    if not 1 <= r <= n_in:
        raise InvalidArgumentError(f"rank must be in 1..{n_in}; got {rank!r}")
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    scale = float(s[0]) if sigma_scale is None else _check_positive("sigma_scale", sigma_scale)
    if scale == 0:
        raise InvalidArgumentError("J is zero: no direction is observable")
    s_r = s[:r]
    sigma_min = float(s_r[-1] / scale)
    measure = sigma_min if damping_sigma is None else float(damping_sigma)
    if not (np.isfinite(measure) and measure >= 0):
        raise InvalidArgumentError(f"damping_sigma must be None or a finite number >= 0; got {damping_sigma!r}")
    lam = smooth_damping(measure, lambda_max=lambda_max, delta=delta, sigma_th=sigma_th)
    if damping_sigma is not None:  # the camera-side guard (FEATURE_GUARD)
        guard_th, guard_delta = FEATURE_GUARD
        lam = max(lam, smooth_damping(sigma_min, lambda_max=lambda_max, delta=guard_delta, sigma_th=guard_th))
    lam_abs = lam * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        gains = np.where(s_r > 0, s_r / (s_r**2 + lam_abs**2), 0.0)  # eq. (6.32); 0/0 -> 0
    J_pinv = Vt[:r].T @ (gains[:, None] * U[:, :r].T)
    return DlsInverse(J_pinv, U, s, Vt, r, sigma_min, measure, lam, scale, gains, s_r * gains)


def outer_loop_filter_polynomials(zeta: float, omega_n: float, tau_in: float):
    """(num, den) of C(s) = wn^2 (tau s + 1)^3 / ((3 tau s + 1) s (s + 2 zeta wn)), highest power first."""
    zeta = _check_positive("zeta", zeta)
    wn = _check_positive("omega_n", omega_n)
    tau = _check_positive("tau_in", tau_in)
    if not 1.0 / wn > tau:
        raise InvalidArgumentError(
            f"the outer loop must be slower than the inner one: 1/omega_n = {1 / wn:g} s <= tau_in = {tau:g} s"
        )
    num = wn**2 * np.polymul(np.polymul([tau, 1.0], [tau, 1.0]), [tau, 1.0])
    den = np.polymul([3 * tau, 1.0], [1.0, 2 * zeta * wn, 0.0])
    return num, den


def outer_loop_filter(zeta: float, omega_n: float, tau_in: float) -> control.TransferFunction:
    """The common channel filter C(s) (unit plant gain) as a python-control transfer function."""
    return control.tf(*outer_loop_filter_polynomials(zeta, omega_n, tau_in))


class AdaptiveYoulaLaw:
    """Discrete-time gain x filter controller: q_fb = C_d(z)[J_DLS^+(q) (p_des - p)].

    The filter C(s) is discretised by zero-order hold at ``period`` and realised
    once (block diagonal over the ``n_in`` joint channels); only the matrix gain
    changes with the operating point.
    """

    def __init__(
        self,
        *,
        zeta: float = 1.5,
        omega_n: float = 10.0,
        tau_in: float = 0.01,
        period: float = 0.002,
        n_in: int = 6,
        lambda_max: float = DEFAULT_LAMBDA_MAX,
        delta: float = DEFAULT_DELTA,
        sigma_th: float = DEFAULT_SIGMA_TH,
        sigma_scale: float | None = None,
    ):
        self.period = _check_positive("period", period)
        if self.period > 0.1 / omega_n:
            raise InvalidArgumentError(
                f"period {period} s is too long for omega_n = {omega_n} rad/s (need <= {0.1 / omega_n:g} s)"
            )
        self.zeta, self.omega_n, self.tau_in = float(zeta), float(omega_n), float(tau_in)
        self.n_in = int(n_in)
        self.dls_options = dict(lambda_max=lambda_max, delta=delta, sigma_th=sigma_th, sigma_scale=sigma_scale)
        #: the options as the compiled gain reads them, once validated (None: invalid, the reference path raises)
        try:
            smooth_damping(0.0, lambda_max=lambda_max, delta=delta, sigma_th=sigma_th)
            scale = -1.0 if sigma_scale is None else _check_positive("sigma_scale", sigma_scale)
            self._kernel_options = (float(lambda_max), float(delta), float(sigma_th), scale)
        except InvalidArgumentError:
            self._kernel_options = None
        num, den = outer_loop_filter_polynomials(zeta, omega_n, tau_in)
        ss = control.tf2ss(control.tf(num, den))
        ssd = control.c2d(ss, self.period, method="zoh")
        A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (ssd.A, ssd.B, ssd.C, ssd.D))
        self.filter_siso = (A, B, C, D)
        eye = np.eye(self.n_in)
        self.A, self.B, self.C, self.D = (np.kron(eye, M) for M in (A, B, C, D))
        self.n_states = self.A.shape[0]

    def gain(self, J, rank: int | None = None, damping_sigma: float | None = None) -> DlsInverse:
        J = np.asarray(J, float)
        if J.shape[1] != self.n_in:
            raise InvalidArgumentError(f"J must have {self.n_in} columns; got {J.shape}")
        return dls_inverse(J, rank=rank, damping_sigma=damping_sigma, **self.dls_options)

    def gain_terms(self, J, rank: int | None = None, damping_sigma: float | None = None):
        """(J_pinv, sigma_min, damping_sigma, lambda) of :meth:`gain`, without building the DlsInverse: the
        compiled kernel where available (same equations; tests/control/test_adaptive.py compares them)."""
        if (
            jit.ENABLED
            and self._kernel_options is not None
            and type(J) is np.ndarray
            and J.ndim == 2
            and J.dtype == np.float64
            and J.shape[1] == self.n_in
            and J.shape[0] >= self.n_in
        ):
            r = self.n_in if rank is None else rank
            if isinstance(r, (int, np.integer)) and 1 <= r <= self.n_in:
                lam_max, delta, sigma_th, scale = self._kernel_options
                has = damping_sigma is not None
                J_pinv, sigma_min, measure, lam, ok = dls_gain_kernel(
                    J, int(r), lam_max, delta, sigma_th, scale, has, float(damping_sigma) if has else 0.0, FEATURE_GUARD
                )
                if ok:
                    return J_pinv, sigma_min, measure, lam
        inv = self.gain(J, rank, damping_sigma)
        return inv.J_pinv, inv.sigma_min, inv.damping_sigma, inv.lam

    def advance(self, x, J_pinv, error, correction=None):
        """(q_feedback, x_next) of one update with the gain ``J_pinv`` (None: no measurement, zero input)."""
        if jit.ENABLED and type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (self.n_states,):
            lost = J_pinv is None
            has = correction is not None
            return filter_step_kernel(
                self.A,
                self.B,
                self.C,
                self.D,
                x,
                self._no_gain if lost else J_pinv,
                self._no_error if lost else np.asarray(error, float),
                lost,
                np.asarray(correction, float) if has else self._no_correction,
                has,
            )
        u = np.zeros(self.n_in) if J_pinv is None else J_pinv @ np.asarray(error, float)
        y = self.C @ x + self.D @ u
        return y, self.A @ x + self.B @ self.conditioned_input(u, correction)

    @property
    def _no_gain(self):
        return np.zeros((self.n_in, 1))

    @property
    def _no_error(self):
        return np.zeros(1)

    @property
    def _no_correction(self):
        return np.zeros(self.n_in)

    def step(self, x, J, error, rank: int | None = None, damping_sigma: float | None = None, correction=None):
        """One update: returns (x_next, q_feedback, DlsInverse); ``damping_sigma``: see :func:`dls_inverse`.

        ``correction``: the realised minus the commanded q_feedback of the last update (limits: the
        reference governor's and the actuators' share), which conditions the filter against windup
        (:mod:`vsdrake.control.antiwindup`: the state advances with u + D^-1 correction).
        """
        inv = self.gain(J, rank, damping_sigma)
        u = inv.J_pinv @ np.asarray(error, float)
        y = self.C @ x + self.D @ u
        return self.A @ x + self.B @ self.conditioned_input(u, correction), y, inv

    def conditioned_input(self, u, correction=None):
        """u + D^-1 correction (the filter's input that would have given the realised output)."""
        if correction is None:
            return u
        d = np.diag(self.D)
        return np.asarray(u, float) + np.asarray(correction, float) / d


# ----------------------------------------------------------------------------- frequency responses


def _polyval(p, s):
    return np.polyval(p, s)


def gain_filter_response(J, s_points, *, zeta, omega_n, tau_in, rank=None, **dls):
    """Gc(s) = J_DLS^+ C(s) at complex frequencies, shape (len(s), n_in, n_out)."""
    inv = dls_inverse(J, rank=rank, **dls)
    num, den = outer_loop_filter_polynomials(zeta, omega_n, tau_in)
    c = _polyval(num, np.asarray(s_points)) / _polyval(den, np.asarray(s_points))
    return c[:, None, None] * inv.J_pinv[None]


def direct_controller_response(J, s_points, *, zeta, omega_n, tau_in, rank=None, damping: str = "control_law", **dls):
    """Gc(s) from SVD -> per-channel Youla -> eqs. (6.16)-(6.19), evaluated at complex ``s_points``.

    Independent of :func:`gain_filter_response`: every channel is designed with
    ``vsdrake.control.youla.model_linearization_design`` (python-control, the
    SISO Youla machinery of chapter 5) for the plant sigma_i T_in(s), and the
    matrices U, V of eqs. (6.10)-(6.12) are recombined frequency by frequency.

    damping : {"control_law", "youla"}
        ``"control_law"``: the DLS gain replaces 1/sigma_i in each channel's
        controller. ``"youla"``: it replaces 1/sigma_i in M_Y (eq. 6.15), and
        T, S and Gc follow literally from (6.16)-(6.19) (S = I - T is n_out x n_out,
        invertible because the padded channels have T = 0, S = 1).
    """

    if damping not in ("control_law", "youla"):
        raise InvalidArgumentError(f"damping must be 'control_law' or 'youla'; got {damping!r}")
    J = np.asarray(J, float)
    n_out, n_in = J.shape
    inv = dls_inverse(J, rank=rank, **dls)
    U, s, Vt, r = inv.U, inv.singular_values, inv.Vt, inv.rank
    s_points = np.asarray(s_points, complex)
    T_in = inner_loop_T(tau_in)

    def ev(tf, x):
        return np.asarray(tf(x), complex).reshape(())

    out = np.zeros((len(s_points), n_in, n_out), complex)
    T2 = second_order_T(zeta, omega_n)
    for k, x in enumerate(s_points):
        Gp = J * ev(T_in, x)  # eq. (6.5) / (6.30)
        if damping == "control_law":
            Mc = np.zeros((n_in, n_out), complex)
            for i in range(r):
                if s[i] == 0:
                    continue
                Gc_i = model_linearization_design(zeta, s[i], tau_in=tau_in, omega_n=omega_n).Gc
                Mc[i, i] = ev(Gc_i, x) * s[i] * inv.gains[i]  # 1/sigma_i -> sigma_i/(sigma_i^2 + lambda^2)
            out[k] = Vt.T @ Mc @ U.T
        else:
            M_Y = np.zeros((n_in, n_out), complex)  # eq. (6.15), padded (eq. 6.33)
            for i in range(r):
                M_Y[i, i] = inv.gains[i] * ev(T2, x) / ev(T_in, x)
            Y = Vt.T @ M_Y @ U.T  # eq. (6.16) with U_R^T = V, U_L^T = U^T
            T = Gp @ Y  # eq. (6.17)
            S = np.eye(n_out) - T  # eq. (6.18)
            out[k] = Y @ np.linalg.inv(S)  # eq. (6.19)
    return out
