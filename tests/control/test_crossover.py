"""The "~10 rad/s" crossover of Figs. 5.6, 5.9 and 6.8 (docs/errata.md Y8, X20).

The text defines the crossover as the frequency where |T| and |S| intersect. Since T = L/(1 + L) and
S = 1/(1 + L), |T| = |S| exactly where |L| = 1: the gain crossover of the loop L = Gc G. The figures do not
state their damping ratio, so the crossover is computed for section 5.4's six zetas (and chapter 7's 1.5),
with python-control's ``margin`` and checked against a closed form / an independent polynomial root.
"""

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.control.adaptive import dls_inverse, gain_filter_response
from vsdrake.control.youla import (
    feedback_linearization_design,
    inner_loop_T,
    model_linearization_visual_design,
)
from vsdrake.diagrams.siso import DEFAULT_ZETAS
from vsdrake.kinematics import singularity_measure
from vsdrake.maps.mimo import VisualModel, psi_jacobian
from vsdrake.models.scene import load_scene

OMEGA_N = 10.0
TAU_EXT = 1.0 / (10 * OMEGA_N)  # eq. 5.41
#: what "around 10 rad/s" is taken to mean here: within +-20 %
NEAR_10 = (8.0, 12.0)
#: measured crossovers (rad/s), zeta -> (Fig. 5.6 FL, Fig. 5.9 ML), recorded in docs/errata.md Y8
RECORDED = {
    0.3: (10.857, 9.144),
    0.5: (12.342, 7.862),
    0.7: (14.388, 6.482),
    1.0: (17.910, 4.859),
    1.5: (23.677, 3.313),
    2.0: (28.788, 2.495),
}


def _gain_crossover(L) -> float:
    _, _, _, w_c = control.margin(L)
    return float(w_c)


def _fl_crossover_by_roots(zeta: float) -> float:
    """|L(jw)| = 1 for L = ((wn^2 tau + 2 zeta wn) s + wn^2) / (s^2 (tau s + 2 zeta wn tau + 1)) (eqs. 5.40, 5.42):
    |N|^2 = |D|^2 is a cubic in x = w^2 (independent of python-control)."""
    wn, tau = OMEGA_N, TAU_EXT
    b, c = wn**2 * tau + 2 * zeta * wn, 2 * zeta * wn * tau + 1
    # |N|^2 = b^2 x + wn^4; |D|^2 = x^2 (tau^2 x + c^2)
    x = np.roots([tau**2, c**2, -(b**2), -(wn**4)])
    x = x[(abs(x.imag) < 1e-9) & (x.real > 0)].real
    assert len(x) == 1
    return float(np.sqrt(x[0]))


@pytest.mark.parametrize("zeta", DEFAULT_ZETAS)
def test_siso_crossovers_of_figs_5_6_and_5_9(zeta):
    fl = feedback_linearization_design(zeta, OMEGA_N)
    ml = model_linearization_visual_design(zeta, np.deg2rad(20.0))
    w_fl = _gain_crossover(fl.Gc * fl.G)
    w_ml = _gain_crossover(ml.Gc * ml.G)
    # |T| = |S| at the gain crossover (the text's definition)
    for d, w in ((fl, w_fl), (ml, w_ml)):
        assert abs(d.T(1j * w)) == pytest.approx(abs(d.S(1j * w)), rel=1e-6)
    # Fig. 5.9 (ML): L = wn^2 / (s (s + 2 zeta wn)), |L| = 1 at wn sqrt(sqrt(4 zeta^4 + 1) - 2 zeta^2)
    assert w_ml == pytest.approx(OMEGA_N * np.sqrt(np.sqrt(4 * zeta**4 + 1) - 2 * zeta**2), rel=1e-6)
    # Fig. 5.6 (FL, eqs. 5.40-5.43)
    assert w_fl == pytest.approx(_fl_crossover_by_roots(zeta), rel=1e-6)
    assert (w_fl, w_ml) == pytest.approx(RECORDED[zeta], abs=1e-3)


def test_the_crossover_is_near_10_rad_s_only_at_the_smallest_zeta():
    """Y8: "around 10 rad/s" (+-20 %) holds for FL and ML only at zeta = 0.3 of the six; at zeta_opt = 1
    FL crosses at 17.9 and ML at 4.86 rad/s. ML's -3 dB bandwidth is 10 rad/s at zeta = 0.7 (1/sqrt 2)."""
    near = [z for z, (w_fl, w_ml) in RECORDED.items() if NEAR_10[0] <= w_fl <= NEAR_10[1]]
    assert near == [0.3]
    near = [z for z, (w_fl, w_ml) in RECORDED.items() if NEAR_10[0] <= w_ml <= NEAR_10[1]]
    assert near == [0.3]
    # the ML crossover is below wn for every zeta > 0 and the FL one above it for zeta >= 0.3
    assert all(w_ml < OMEGA_N < w_fl for w_fl, w_ml in RECORDED.values())
    ml = model_linearization_visual_design(1 / np.sqrt(2), np.deg2rad(20.0))
    assert abs(ml.T(1j * OMEGA_N)) == pytest.approx(1 / np.sqrt(2), rel=1e-9)  # |T(j wn)| = 1/sqrt 2 at zeta = 1/sqrt 2
    assert control.bandwidth(ml.T) == pytest.approx(OMEGA_N, rel=2e-3)  # python-control's -3 dB: 9.988 rad/s


def test_fig_6_8_mimo_crossover_at_the_visual_target():
    """X20: the 9 x 9 loop L(jw) = J_Psi Gc(jw) T_inner(jw) at the reference scene's camera target, with
    chapter 7's zeta = 1.5 and eq. 6.34 on the arm's singularity measure (the default, errata X4): six
    singular values cross 1 at 3.31 rad/s (the SISO ML value), the other three are 0 (S = 1, 0 dB, as the
    text says). With eq. 6.34 on J's own sigma_min (``dls_measure=features``) two channels are damped and
    cross at 1.9 and 0.63 rad/s."""
    scene = load_scene()
    q = scene.q_V_nominal()
    J = psi_jacobian(q, VisualModel.from_scene(scene))
    w = np.logspace(-1, 2, 1201)
    T = inner_loop_T(0.01)
    T_in = np.polyval(T.num[0][0], 1j * w) / np.polyval(T.den[0][0], 1j * w)
    expected = {"kinematic": [3.313] * 6, "features": [3.313, 3.313, 3.289, 3.251, 1.905, 0.634]}
    for measure, damping_sigma, lam in (("kinematic", singularity_measure(q), 0.0), ("features", None, 0.0074)):
        assert dls_inverse(J, rank=6, damping_sigma=damping_sigma).lam == pytest.approx(lam, abs=1e-4)
        Gc = gain_filter_response(J, 1j * w, zeta=1.5, omega_n=OMEGA_N, tau_in=0.01, damping_sigma=damping_sigma)
        L = np.einsum("ij,wjk->wik", J, Gc) * T_in[:, None, None]
        sv = np.linalg.svd(L, compute_uv=False)
        crossings = []
        for k in range(6):
            i = int(np.flatnonzero(np.diff(np.sign(sv[:, k] - 1.0)))[0])  # log-log interpolation
            lw = np.interp(0.0, np.log(sv[[i + 1, i], k]), np.log(w[[i + 1, i]]))
            crossings.append(float(np.exp(lw)))
        assert_allclose(crossings, expected[measure], atol=0.01)
        assert sv[:, 6:].max() < 1e-12  # R3's coordinates: uncontrollable, T = 0
        S = np.linalg.inv(np.eye(9)[None] + L)
        assert_allclose(np.linalg.svd(S, compute_uv=False)[:, 2].min(), 1.0, atol=1e-9)  # 0 dB
    assert not NEAR_10[0] <= 3.313 <= NEAR_10[1]
