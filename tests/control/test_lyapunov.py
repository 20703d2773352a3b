"""Section 5.6: beta_est (eq. 5.97), zeta_opt (eq. 5.98) and the brute-force zeta_opt."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.control.lyapunov import (
    LEMMA2_LIMIT,
    beta_est,
    brute_force_zeta_opt,
    lambda_max,
    ln_sec_bound,
    reduced_loop_rhs,
    zeta_opt_estimate,
)
from vsdrake.control.youla import ParameterRangeError

WN = 10.0
PHI20, PHI60 = math.radians(20), math.radians(60)


def test_ln_sec_bound_of_eq_5_85():
    # printed 0.825; the max of ln(sec x)/x^2 on |x| <= 76.8 deg is 0.822
    assert ln_sec_bound() == pytest.approx(0.8220, abs=1e-4)
    x = np.linspace(1e-3, LEMMA2_LIMIT, 2000)
    assert np.all(np.log(1 / np.cos(x)) <= ln_sec_bound() * x**2 + 1e-15)


def test_lambda_max_is_the_largest_eigenvalue_of_P():
    for z in (0.1, 0.7, 2.0):
        P = np.array([[2 * z**2 * WN**2, z * WN], [z * WN, 1]])
        assert lambda_max(z, WN) == pytest.approx(np.linalg.eigvalsh(P).max(), rel=1e-12)


def test_min_in_eq_5_97_always_picks_zeta_wn():
    # cos^2(phi) wn^2 >= 1 for |phi| <= acos(1/wn) = 84.26 deg > 76.8 deg (Lemma 2's region)
    phi = np.linspace(-LEMMA2_LIMIT, LEMMA2_LIMIT, 101)
    for z in (0.1, 0.5, 1.0):
        expected = z * WN / (lambda_max(z, WN) + 1.71 * np.cos(phi) ** 2 * WN**2)
        assert_allclose(beta_est(z, phi), expected, rtol=1e-14)


def test_zeta_opt_from_eq_5_98():
    est = zeta_opt_estimate(np.array([PHI20, PHI60]))
    print(f"\neq. 5.98 (1.71): zeta_opt(20 deg) = {est[0]:.4f}, zeta_opt(60 deg) = {est[1]:.4f}")
    assert_allclose(est, [0.870, 0.465], atol=1e-3)  # ERRATA: ~0.87 and ~0.47
    consistent = zeta_opt_estimate(np.array([PHI20, PHI60]), k2_coefficient=2 * 0.825)
    print(f"eq. 5.98 (1.65 = 2 x 0.825): {consistent[0]:.4f}, {consistent[1]:.4f}")
    assert_allclose(consistent, [0.855, 0.457], atol=1e-3)
    # it is a maximum of beta_est (d beta / d zeta = 0)
    h = 1e-5
    for p, z in zip((PHI20, PHI60), est):
        d = (beta_est(z + h, p) - beta_est(z - h, p)) / (2 * h)
        assert abs(d) < 1e-6
        assert beta_est(z, p) > beta_est(0.8 * z, p) and beta_est(z, p) > beta_est(1.2 * z, p)


def test_brute_force_zeta_opt_at_20_and_60_deg():
    # dissertation: "zeta_opt ~ 1 in case 1 (20 deg) and ~ 0.5 in case 2 (60 deg)" (from six zetas)
    r = brute_force_zeta_opt(phi=[PHI20, PHI60])  # zeta grid [0.1:0.01:1], RK4, dt = 1 ms, 8 s
    est = zeta_opt_estimate(np.array([PHI20, PHI60]))
    print(
        f"\nbrute force: shortest 2% settling at zeta = {r.zeta_opt_settling}, "
        f"smallest zeta with overshoot <= 0.1% = {r.zeta_opt_no_overshoot}; eq. 5.98: {est.round(3)}"
    )
    # measured, not tuned (see docs/errata.md section 9)
    assert_allclose(r.zeta_opt_settling, [0.74, 0.42], atol=0.011)
    assert_allclose(r.zeta_opt_no_overshoot, [0.86, 0.47], atol=0.011)
    # the no-overshoot boundary agrees with eq. 5.98 to 0.01; the fastest-settling zeta is 0.05-0.13 lower
    assert np.all(np.abs(r.zeta_opt_no_overshoot - est) <= 0.011)
    assert np.all(r.zeta_opt_settling < est - 0.04)
    # zeta >= the boundary: no overshoot, monotone slower with zeta
    i = int(np.argmin(np.abs(r.zeta - 0.9)))
    assert r.overshoot_pct[0, i:].max() <= 0.1


def test_reduced_loop_rhs_is_the_linearisation_near_zero():
    # near the equilibrium: zeta_eff = zeta / cos(phi), wn_eff = wn cos(phi)
    x1, x2 = 1e-6, 0.0
    _, a = reduced_loop_rhs(x1, x2, 0.5, PHI60, WN)
    assert a == pytest.approx(-((math.cos(PHI60) * WN) ** 2) * x1, rel=1e-9)


def test_bad_inputs():
    with pytest.raises(ParameterRangeError, match=r"phi must be in \[-76.8 deg, 76.8 deg\]"):
        beta_est(0.5, math.radians(80))
    with pytest.raises(ParameterRangeError, match=r"zeta \(damping ratio\) must be > 0"):
        beta_est(0.0, PHI20)
    with pytest.raises(ParameterRangeError, match="omega_n must be > 0"):
        beta_est(0.5, PHI20, omega_n=-1)
    with pytest.raises(ParameterRangeError, match=r"phi must be in \[-76.8 deg, 76.8 deg\]"):
        zeta_opt_estimate(math.radians(90))
    with pytest.raises(ParameterRangeError, match=r"zeta \(damping ratio\) must be > 0"):
        brute_force_zeta_opt(phi=[PHI20], zeta=[-0.1, 0.5])
