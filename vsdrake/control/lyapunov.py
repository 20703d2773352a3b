"""Lyapunov analysis of the model-linearised SISO visual loop (section 5.6).

With Gc of eq. 5.55 in series with T_inner the (stable) inner-loop poles and
zero cancel exactly, and the loop with the nonlinear camera model reduces to
(eqs. 5.65-5.70, d = 0, state shifted so the target is 0)::

    x1' = x2
    x2' = -2 zeta wn x2 - cos^2(phi) wn^2 tan(x1),      x(0) = (phi, 0)

x1 = phi + q_V is the camera's bearing to the reference point (O_z^C of
section 5.4). The dissertation bounds the decay rate of ||x|| by

    beta_est = min(zeta wn cos^2 phi wn^2, zeta wn) / (lambda_max + 1.71 cos^2 phi wn^2)   (eq. 5.97)

and defines zeta_opt(phi) as the maximiser of beta_est over zeta (eq. 5.98).
Two remarks (docs/errata.md section 9):

* For wn = 10 rad/s the ``min`` is zeta wn whenever cos^2(phi) wn^2 >= 1, i.e.
  for every |phi| <= 84.3 deg, so phi enters beta_est only through the
  denominator; zeta_opt(20 deg) = 0.869 and zeta_opt(60 deg) = 0.462.
* 1.71 should be 2 x 0.825 = 1.65 (k2 = lambda_max/2 + 0.825 cos^2 phi wn^2,
  eq. 5.90); the max of ln(sec x)/x^2 on |x| <= 76.8 deg is 0.822.
  ``k2_coefficient`` selects either.

:func:`brute_force_zeta_opt` integrates the reduced loop for a grid of (phi,
zeta) in one vectorised fixed-step RK4 run and reports, per phi, the zeta
with the shortest 2 % settling time and the smallest zeta without overshoot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsdrake.control.youla import DEFAULT_OMEGA_N, ParameterRangeError

__all__ = [
    "LEMMA2_LIMIT",
    "PRINTED_K2_COEFFICIENT",
    "ln_sec_bound",
    "lambda_max",
    "beta_est",
    "zeta_opt_estimate",
    "reduced_loop_rhs",
    "BruteForceResult",
    "brute_force_zeta_opt",
]

#: Lemma 2's region |x1| <= 76.8 deg (rad).
LEMMA2_LIMIT = math.radians(76.8)
#: Coefficient of cos^2(phi) wn^2 in eq. 5.97's denominator as printed (2 x 0.825 would be 1.65).
PRINTED_K2_COEFFICIENT = 1.71


def ln_sec_bound(x_max: float = LEMMA2_LIMIT) -> float:
    """max over 0 < |x| <= x_max of ln(sec x) / x^2 (eq. 5.85 prints 0.825 for 76.8 deg).

    ln(sec x)/x^2 increases with |x|, so the max is at x_max.
    """
    if not (0 < x_max < math.pi / 2):
        raise ParameterRangeError(f"x_max must be in (0, 90 deg); got {math.degrees(x_max):.4g} deg")
    return math.log(1.0 / math.cos(x_max)) / x_max**2


def _check(zeta, phi, omega_n):
    z = np.asarray(zeta, float)
    p = np.asarray(phi, float)
    if not np.all(np.isfinite(z) & (z > 0)):
        raise ParameterRangeError(f"zeta (damping ratio) must be > 0; got {zeta!r}")
    if not np.all(np.isfinite(p) & (np.abs(p) <= LEMMA2_LIMIT)):
        raise ParameterRangeError(
            f"phi must be in [-76.8 deg, 76.8 deg] (Lemma 2's region, rad); got {np.rad2deg(p)} deg"
        )
    if not (np.isfinite(omega_n) and omega_n > 0):
        raise ParameterRangeError(f"omega_n must be > 0 rad/s; got {omega_n!r}")
    return z, p


def lambda_max(zeta, omega_n: float = DEFAULT_OMEGA_N):
    """Largest eigenvalue of P = [[2 zeta^2 wn^2, zeta wn], [zeta wn, 1]] (eq. 5.83)."""
    a = 2 * np.asarray(zeta, float) ** 2 * omega_n**2
    return (1 + a + np.sqrt(1 + a**2)) / 2


def beta_est(zeta, phi, *, omega_n: float = DEFAULT_OMEGA_N, k2_coefficient: float = PRINTED_K2_COEFFICIENT):
    """Estimated exponential decay rate (1/s) of eq. 5.97.

    Parameters
    ----------
    zeta : float or array
        Damping ratio, > 0.
    phi : float or array
        Initial bearing (rad), |phi| <= 76.8 deg.
    omega_n : float
        Outer-loop natural frequency (rad/s).
    k2_coefficient : float
        1.71 as printed; 2 * 0.825 = 1.65 is what eq. 5.90's k2 gives.
    """
    z, p = _check(zeta, phi, omega_n)
    c = np.cos(p) ** 2 * omega_n**2
    k3 = np.minimum(z * omega_n * c, z * omega_n)
    return k3 / (lambda_max(z, omega_n) + k2_coefficient * c)


def zeta_opt_estimate(
    phi,
    *,
    omega_n: float = DEFAULT_OMEGA_N,
    k2_coefficient: float = PRINTED_K2_COEFFICIENT,
    zeta_bounds: tuple[float, float] = (1e-3, 20.0),
):
    """zeta maximising beta_est at fixed phi (eq. 5.98: d beta_est / d zeta = 0)."""
    from scipy.optimize import minimize_scalar

    phis = np.atleast_1d(np.asarray(phi, float))
    _check(1.0, phis, omega_n)
    out = np.empty_like(phis)
    for i, p in enumerate(phis):
        r = minimize_scalar(
            lambda z: -float(beta_est(z, p, omega_n=omega_n, k2_coefficient=k2_coefficient)),
            bounds=zeta_bounds,
            method="bounded",
            options={"xatol": 1e-10},
        )
        out[i] = r.x
    return out if np.ndim(phi) else float(out[0])


def reduced_loop_rhs(x1, x2, zeta, phi, omega_n: float = DEFAULT_OMEGA_N):
    """Right-hand side of eqs. 5.69-5.70 (vectorised)."""
    return x2, -2 * zeta * omega_n * x2 - np.cos(phi) ** 2 * omega_n**2 * np.tan(x1)


@dataclass
class BruteForceResult:
    """Brute-force zeta_opt over a (phi, zeta) grid.

    Attributes
    ----------
    phi, zeta : ndarray
        Grids (rad, -).
    settling_time_s, overshoot_pct : ndarray, shape (len(phi), len(zeta))
        2 % settling time of x1 (phi -> 0) and overshoot beyond 0 in % of phi.
    zeta_opt_settling : ndarray
        Per phi, the zeta with the shortest 2 % settling time.
    zeta_opt_no_overshoot : ndarray
        Per phi, the smallest zeta with overshoot <= ``overshoot_tol_pct`` (NaN if none).
    overshoot_tol_pct : float
    """

    phi: np.ndarray
    zeta: np.ndarray
    settling_time_s: np.ndarray
    overshoot_pct: np.ndarray
    zeta_opt_settling: np.ndarray
    zeta_opt_no_overshoot: np.ndarray
    overshoot_tol_pct: float


def brute_force_zeta_opt(
    phi=None,
    zeta=None,
    *,
    omega_n: float = DEFAULT_OMEGA_N,
    duration: float = 8.0,
    dt: float = 1e-3,
    band: float = 0.02,
    overshoot_tol_pct: float = 0.1,
) -> BruteForceResult:
    """Simulate the reduced nonlinear loop for every (phi, zeta) and pick zeta_opt(phi).

    Defaults are the dissertation's grids: phi in [1:1:60] deg, zeta in [0.1:0.01:1].
    One vectorised RK4 integration with step ``dt`` over ``duration`` seconds.
    """
    phi = np.deg2rad(np.arange(1, 61, 1.0)) if phi is None else np.atleast_1d(np.asarray(phi, float))
    zeta = np.round(np.arange(0.10, 1.0 + 1e-9, 0.01), 10) if zeta is None else np.atleast_1d(np.asarray(zeta, float))
    _check(zeta, phi, omega_n)
    if not (dt > 0 and duration > dt):
        raise ParameterRangeError(f"need 0 < dt < duration; got dt = {dt}, duration = {duration}")
    P, Z = np.meshgrid(phi, zeta, indexing="ij")
    x1 = P.copy()
    x2 = np.zeros_like(P)
    lo = x1.copy()  # running minimum of x1 (overshoot below 0)
    tol = band * np.abs(P)
    last_out = np.zeros(P.shape, int)  # last step index with |x1| > band
    n = int(round(duration / dt))
    for k in range(1, n + 1):
        a1, a2 = reduced_loop_rhs(x1, x2, Z, P, omega_n)
        b1, b2 = reduced_loop_rhs(x1 + 0.5 * dt * a1, x2 + 0.5 * dt * a2, Z, P, omega_n)
        c1, c2 = reduced_loop_rhs(x1 + 0.5 * dt * b1, x2 + 0.5 * dt * b2, Z, P, omega_n)
        d1, d2 = reduced_loop_rhs(x1 + dt * c1, x2 + dt * c2, Z, P, omega_n)
        x1 = x1 + dt / 6 * (a1 + 2 * b1 + 2 * c1 + d1)
        x2 = x2 + dt / 6 * (a2 + 2 * b2 + 2 * c2 + d2)
        np.minimum(lo, x1, out=lo)
        last_out[np.abs(x1) > tol] = k
    # same convention as control.metrics.settling_time: the sample after the last one outside the band
    settling = np.where(last_out >= n, np.inf, (last_out + 1) * dt)
    overshoot = np.maximum(0.0, -lo) / np.abs(P) * 100.0
    z_settle = zeta[np.argmin(settling, axis=1)]
    ok = overshoot <= overshoot_tol_pct
    z_noos = np.array([zeta[np.argmax(r)] if r.any() else np.nan for r in ok])
    return BruteForceResult(phi, zeta, settling, overshoot, z_settle, z_noos, overshoot_tol_pct)
