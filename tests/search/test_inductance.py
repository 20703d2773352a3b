"""The armature inductance in section 4.2.4's closed-form move (eqs. 3.100, 4.25-4.27; docs/errata.md E8)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import simpson, solve_ivp
from scipy.signal import fftconvolve

from vsdrake.diagrams.energy import mass_matrix_diagonals
from vsdrake.search.energy import (
    EnergyModel,
    energy_cost,
    move_current,
    move_energy,
    move_voltage,
    peak_voltage,
    table_4_1_move,
    unit_jerk,
    unit_response,
)

TAU = 0.01
#: docs/errata.md E8: peak |V| with L di/dt over peak |V| without, Table 4.1's move (link inertias), per tau_d.
PEAK_RATIO = {0.2: 1.29192, 0.4: 1.28003, 0.6: 1.27610, 0.8: 1.27413, 1.0: 1.27296}
#: ... and at tau_d = 0 after the step's jump (t > 0; the jump itself needs an unbounded voltage with L).
PEAK_RATIO_AFTER_STEP = 0.20345


@pytest.fixture(scope="module")
def move():
    q_a, q_b = table_4_1_move()
    M = mass_matrix_diagonals([q_a, q_b])
    return q_a, q_b, {"M_diag_a": M[0], "M_diag_b": M[1]}


@pytest.mark.parametrize("tau_d", [0.0, 0.005, 0.01, 0.2])
def test_unit_jerk_is_the_derivative_of_v(tau_d):
    t = np.linspace(1e-4, 12 * TAU + 8 * tau_d, 2001)
    h = 1e-7  # central difference: error ~ h^2 v''' / 6, below 1e-8 of the peak jerk here
    numeric = (unit_response(t + h, TAU, tau_d)[2] - unit_response(t - h, TAU, tau_d)[2]) / (2 * h)
    jerk = unit_jerk(t, TAU, tau_d)
    assert_allclose(jerk, numeric, atol=1e-6 * np.abs(numeric).max())


def test_the_voltage_with_l_drives_the_same_current_through_the_rl_circuit(move):
    """Eq. (3.100): integrating L di/dt = V_L - R i - K_m N q_dot from the move's own V_L gives back its current."""
    q_a, q_b, M = move
    m = EnergyModel(tau_delay=0.2)
    a = m.actuator
    T = 0.1
    t = np.linspace(0, T, 2001)

    def rhs(s, i):
        V, _ = move_voltage(np.array([s]), q_a, q_b, m, **M)
        qd = unit_response(s, m.tau_in, m.tau_delay)[1] * (q_b - q_a)
        return (V[0] - a.R * i - a.K_m * a.N * qd) / a.L

    sol = solve_ivp(rhs, (0, T), np.zeros(6), t_eval=t, method="LSODA", rtol=1e-10, atol=1e-6)
    i, _ = move_current(t, q_a, q_b, m, **M)
    assert_allclose(sol.y.T, i, atol=1e-7 * np.abs(i).max())


@pytest.mark.parametrize("tau_d", [0.0, 0.2, 1.0])
def test_the_inductance_adds_half_l_delta_i_squared_to_the_energy(move, tau_d):
    """int (V_L - V) i dt = L/2 (i(t)^2 - i(0)^2), numerically, mid-move and over the whole move; rest to rest 0."""
    q_a, q_b, M = move
    m = EnergyModel(tau_delay=tau_d)
    L = m.actuator.L
    T = 12 * TAU + 10 * tau_d
    t = np.linspace(0, T, 400001)
    V_L, i = move_voltage(t, q_a, q_b, m, **M)
    V, _ = move_voltage(t, q_a, q_b, m, **M, inductance=False)
    E = float(energy_cost(q_a, q_b, m, **M))
    assert simpson((V * i).sum(1), x=t) == pytest.approx(E, rel=1e-6)  # the closed form, over [0+, T]
    k = len(t) // 40 + 1  # mid-move (t = T/40), where the current is far from 0
    for n in (k, len(t)):
        extra = simpson(((V_L - V) * i)[:n].sum(1), x=t[:n])
        half_l_di2 = 0.5 * L * float(np.sum(i[n - 1] ** 2 - i[0] ** 2))
        assert extra == pytest.approx(half_l_di2, rel=1e-5, abs=1e-9 * E)
    if tau_d == 0:  # the step: i jumps to i(0+), so [0+, inf) returns the L i(0+)^2 / 2 the jump stored
        assert extra == pytest.approx(-0.5 * L * float(np.sum(i[0] ** 2)), rel=1e-5)
        assert 0.5 * L * float(np.sum(i[0] ** 2)) / E == pytest.approx(0.857, abs=1e-3)
    else:  # v(0) = q_dot(0) = 0: from rest to rest the inductance adds nothing
        assert abs(extra) < 1e-9 * E
    assert move_energy(q_a, q_b, m, **M, inductance=True) == move_energy(q_a, q_b, m, **M, inductance=False) == E


def test_peak_voltage_with_and_without_l_for_table_4_1(move):
    """Issue 16: "the voltage rises by the L di/dt term (about 30 % at its peak for tau_d >= 0.2)": measured
    +27.3 % (tau_d = 1) ... +29.2 % (tau_d = 0.2), every joint within 0.02 % of the same ratio."""
    q_a, q_b, M = move
    for tau_d, ratio in PEAK_RATIO.items():
        m = EnergyModel(tau_delay=tau_d)
        with_l = peak_voltage(q_a, q_b, m, **M)
        without = peak_voltage(q_a, q_b, m, **M, inductance=False)
        assert with_l.max() / without.max() == pytest.approx(ratio, rel=1e-5)
        moving = without > 0
        assert_allclose(with_l[moving] / without[moving], ratio, rtol=3e-4)
        assert 0.25 < ratio - 1 < 0.30
    m = EnergyModel(tau_delay=0.0)
    assert np.all(np.isinf(peak_voltage(q_a, q_b, m, **M)[(q_b - q_a) != 0]))  # the step's current jump
    after = peak_voltage(q_a, q_b, m, **M, after_jump=True).max()
    assert after / peak_voltage(q_a, q_b, m, **M, inductance=False).max() == pytest.approx(PEAK_RATIO_AFTER_STEP, 1e-4)


def test_eq_4_27_as_printed_and_with_eq_4_24s_voltage_does_not_give_the_current():
    """Eq. (4.27) convolves q with 1/L - R/L^2 e^{-Rt/L}; the inverse Laplace transform of s/(Ls + R) in eq. (4.26)
    is delta(t)/L - R/L^2 e^{-Rt/L}. With the corrected kernel and the voltage with L di/dt (move_voltage) the
    convolution gives back the move's current to 1e-6; the printed kernel integrates q (off by 50 % of the peak
    current at 0.3 s, growing linearly), and eq. (4.24)'s voltage (L neglected) in the corrected eq. (4.27) lags the
    current by L/R (off by 47 %). Table 4.1's move at tau_d = 0.2 s, rotor inertia only."""
    q_a, q_b = table_4_1_move()
    m = EnergyModel(tau_delay=0.2)
    a = m.actuator
    dt = 4e-6
    t = np.arange(0, 0.3, dt)
    V_L, i = move_voltage(t, q_a, q_b, m)
    V, _ = move_voltage(t, q_a, q_b, m, inductance=False)
    dq = unit_response(t, m.tau_in, m.tau_delay)[0][:, None] * (q_b - q_a)  # q - q_a: eq. 4.25's zero initial state

    def conv(kernel, x):  # trapezoidal convolution integral over [0, t]
        full = np.stack([fftconvolve(kernel, x[:, j])[: len(t)] for j in range(x.shape[1])], axis=1) * dt
        return full - 0.5 * dt * (kernel[0] * x + kernel[:, None] * x[0])

    e = np.exp(-t * a.R / a.L)
    emf = a.K_m * a.N
    fixed = conv(e / a.L, V_L) - emf * (dq / a.L - conv(a.R / a.L**2 * e, dq))
    printed = conv(e / a.L, V_L) - emf * conv(1 / a.L - a.R / a.L**2 * e, dq)
    mixed = conv(e / a.L, V) - emf * (dq / a.L - conv(a.R / a.L**2 * e, dq))
    peak = np.abs(i).max()
    assert np.abs(fixed - i).max() < 1e-6 * peak
    assert np.abs(printed - i).max() / peak == pytest.approx(0.497, abs=0.005)
    assert np.abs(mixed - i).max() / peak == pytest.approx(0.468, abs=0.005)
