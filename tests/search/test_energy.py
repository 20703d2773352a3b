"""Section 4.2.4: closed-form joint response and energy cost."""

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.control.metrics import trapezoid
from vsdrake.diagrams.energy import mass_matrix_diagonals, simulate_move_energy, table_4_1
from vsdrake.search.energy import (
    EnergyModel,
    energy_cost,
    energy_matrix,
    response_integrals,
    table_4_1_move,
    unit_response,
)

TAU = 0.01


@pytest.mark.parametrize("tau_d", [0.0, 0.005, 0.01, 0.05, 0.2, 1.0])
def test_closed_form_response_matches_python_control(tau_d):
    t = np.linspace(0, 12 * TAU + 8 * tau_d, 3001)
    G = control.tf([3 * TAU, 1], [TAU**3, 3 * TAU**2, 3 * TAU, 1])
    if tau_d > 0:
        G = G * control.tf([1], [tau_d, 1])
    _, q_ref = control.step_response(G, t)
    _, qd_ref = control.impulse_response(G, t)
    _, v_ref = control.impulse_response(G * control.tf([1, 0], [1]), t)
    q, qd, v = unit_response(t, TAU, tau_d)
    tol = 1e-9
    assert_allclose(q, q_ref, atol=tol)
    assert_allclose(qd, qd_ref, atol=tol * np.abs(qd_ref).max())
    assert_allclose(v, v_ref, atol=tol * np.abs(v_ref).max())


def test_printed_coefficients_of_4_44_and_4_45_agree_with_the_derivation():
    tau, td = TAU, 0.2
    t = np.linspace(0, 2, 2001)
    k = tau - td
    Av = 1 / tau - (-td) / (tau * k)
    Bv = -5 / tau - (7 * tau * td - 5 * td**2) / (tau * k**2)
    Cv = 3 / tau - td * (-8 * tau**2 + 9 * tau * td - 3 * td**2) / (tau * k**3)
    Dv = -(3 * tau * td - td**2) / k**3
    e, ed = np.exp(-t / tau), np.exp(-t / td)
    v_printed = Av / tau**3 * t**2 * e + Bv / tau**2 * t * e + Cv / tau * e + Dv / td * ed
    AQ = tau + tau * td / k
    BQ = -tau - (3 * tau**2 * td - tau * td**2) / k**2
    CQ = -tau - (-3 * tau**2 * td**2 + tau * td**3) / k**3
    DQ = -(3 * tau * td**3 - td**4) / k**3
    q_printed = AQ / tau**3 * t**2 * e + BQ / tau**2 * t * e + CQ / tau * e + DQ / td * ed + 1
    q, qd, v = unit_response(t, tau, td)
    assert_allclose(v_printed, v, atol=1e-9 * np.abs(v).max())
    assert_allclose(q_printed, q, atol=1e-12)
    # eq. 4.46 as printed re-uses 4.45's A_Q..D_Q: that is not q_dot
    qd_printed = AQ / tau**4 * t**2 * e + BQ / tau**3 * t * e + CQ / tau**2 * e + DQ / td**2 * ed
    assert np.abs(qd_printed - qd).max() > 1.0


@pytest.mark.parametrize("tau_d", [0.0, 0.2])
def test_response_integrals_are_exact(tau_d):
    t = np.linspace(0, 12 * TAU + 12 * tau_d, 400001)
    _, qd, v = unit_response(t, TAU, tau_d)
    Ivv, Iqq = response_integrals(TAU, tau_d)
    assert_allclose(Ivv, trapezoid(v**2, t), rtol=1e-3)
    assert_allclose(Iqq, trapezoid(qd**2, t), rtol=1e-6)
    if tau_d == 0:
        assert_allclose([Ivv, Iqq], [1.75 / TAU**3, 0.75 / TAU], rtol=1e-12)


def test_table_4_1_energy_monotone_in_tau_delay():
    rows = table_4_1()
    E = [r[1] for r in rows]
    ts = [r[2] for r in rows]
    assert all(a > b for a, b in zip(E, E[1:]))  # energy falls with tau_delay, as Table 4.1
    assert all(a < b for a, b in zip(ts, ts[1:]))  # settling time rises
    # measured: 1.08e10 ... 4.6e5 W s, 9 to 7.5 orders of magnitude above the printed 10.895 ... 0.009
    assert_allclose(E[0], 1.080e10, rtol=2e-3)
    assert_allclose(E[-1], 4.615e5, rtol=2e-3)
    assert_allclose(ts, [0.0789, 0.781, 1.564, 2.347, 3.129, 3.912], atol=2e-3)  # printed 0.07 ... 3.49
    printed = [r[3] for r in rows]
    assert all(e / p > 1e7 for e, p in zip(E, printed))


def test_energy_matrix_is_the_vectorised_energy_cost(coarse_space):
    q = coarse_space.q
    m = EnergyModel(tau_delay=0.4)
    E = energy_matrix(q, m)
    i, j = 3, len(q) - 2
    assert_allclose(E[i, j], energy_cost(q[i], q[j], m), rtol=1e-12)
    assert_allclose(E, E.T, rtol=1e-12)
    assert_allclose(np.diag(E), 0.0, atol=0)
    assert_allclose(energy_matrix(q, m, rows=[i])[0], E[i], rtol=1e-12)


def _closed_vs_drake(tau_d, duration=None):
    q_a, q_b = table_4_1_move()
    M = mass_matrix_diagonals([q_a, q_b])
    m = EnergyModel(tau_delay=tau_d)
    closed = energy_cost(q_a, q_b, m, M_diag_a=M[0], M_diag_b=M[1])
    rotor_only = energy_cost(q_a, q_b, m)
    sim = simulate_move_energy(q_a, q_b, tau_d, duration=duration)
    return closed, rotor_only, sim


def test_closed_form_matches_the_drake_inner_loop_step():
    closed, rotor_only, sim = _closed_vs_drake(0.0, duration=0.2)
    # measured: 1.0799e10 (closed, M diagonal) vs 1.0797e10 W s (Drake, gravity torque removed)
    assert_allclose(closed, sim["motion"], rtol=5e-3)
    assert_allclose(rotor_only, sim["motion"], rtol=2e-2)
    assert sim["final_error_rad"] < 1e-4


@pytest.mark.slow
def test_closed_form_matches_the_drake_inner_loop_delayed():
    closed, rotor_only, sim = _closed_vs_drake(0.2)
    assert_allclose(closed, sim["motion"], rtol=5e-3)  # measured 1.11703e7 vs 1.11684e7
    assert_allclose(rotor_only, sim["motion"], rtol=2e-2)


def test_bad_taus():
    with pytest.raises(ValueError, match="tau_delay"):
        EnergyModel(tau_delay=-0.1)
    with pytest.raises(ValueError, match="tau_in"):
        unit_response([0.0], tau=0.0)
    with pytest.raises(ValueError, match="model"):
        EnergyModel(model="magic")


def test_calibration_factor_range_is_what_the_docstring_says():
    """E9: the physical model is 9.9e8 (tau_d = 0) ... 5.1e7 (tau_d = 1 s) times Table 4.1 (E6's 10^9 ... 5 10^7),
    not the 10^4 ... 10^9 the calibrated_scale docstring used to say."""
    from vsdrake.diagrams.energy import calibrated_scale

    ratios = {td: E / printed for td, E, _, printed, _ in table_4_1()}
    assert_allclose(ratios[0.0], 9.9e8, rtol=0.02)
    assert_allclose(ratios[1.0], 5.1e7, rtol=0.02)
    assert min(ratios.values()) == ratios[1.0] and max(ratios.values()) == ratios[0.0]
    for td, r in ratios.items():  # calibrated_scale is the reciprocal
        assert_allclose(calibrated_scale(EnergyModel(tau_delay=td)), 1 / r, rtol=1e-9)
    doc = " ".join(calibrated_scale.__doc__.split())
    assert "9.9e8" in doc and "5.1e7" in doc and "10^4" not in doc
