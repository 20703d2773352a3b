"""Youla designs of chapter 5 (eqs. 5.9-5.17, 5.22, 5.39-5.43, 5.52-5.55, 5.76)."""

import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.control.metrics import overshoot_pct, settling_time
from vsdrake.control.youla import (
    ParameterRangeError,
    YoulaError,
    camera_gain_C1,
    feedback_linearization_design,
    feedforward_filter,
    inner_loop_design,
    inner_loop_printed_controller,
    inner_loop_T,
    model_linearization_tool_design,
    model_linearization_visual_design,
    realize,
    tool_gain_K1,
    youla_design,
)
from vsdrake.systems.linear import inner_loop_model_system, to_linear_system

TAU = 0.01  # section 5.1
s = control.TransferFunction.s
G_DOUBLE_INTEGRATOR = control.tf([1], [1, 0, 0])


def clusters(roots, tol=1e-3):
    """Group numerically split multiple roots: [(mean, multiplicity)], sorted."""
    out = []
    for r in sorted(np.atleast_1d(roots), key=lambda z: (z.real, z.imag)):
        for g in out:
            if abs(r - np.mean(g)) <= tol * max(1.0, abs(r)):
                g.append(r)
                break
        else:
            out.append([r])
    return sorted(((complex(np.mean(g)), len(g)) for g in out), key=lambda x: (x[0].real, x[0].imag))


def assert_same_roots(a, b, atol):
    ca, cb = clusters(a), clusters(b)
    assert [m for _, m in ca] == [m for _, m in cb], (ca, cb)
    assert_allclose([r for r, _ in ca], [r for r, _ in cb], atol=atol, rtol=0)


def freq(tf, w):
    return np.asarray(tf(1j * w)).ravel()


W = np.logspace(-2, 4, 121)

DESIGNS = {
    "inner": inner_loop_design(TAU),
    **{f"fl_zeta{z}": feedback_linearization_design(z) for z in (0.3, 0.7, 1.0, 2.0)},
    **{
        f"ml_visual_phi{p}_zeta{z}": model_linearization_visual_design(z, math.radians(p))
        for p, z in ((20, 0.5), (20, 1.0), (60, 0.5), (60, 2.0))
    },
    "ml_tool_case1": model_linearization_tool_design(0.7, math.radians(-5)),
    "ml_tool_case2": model_linearization_tool_design(1.0, math.radians(-65), L_VT=1.0),
}


@pytest.mark.parametrize("name", list(DESIGNS))
def test_design_closes_to_exactly_its_T(name):
    dut = DESIGNS[name]
    cl = dut.closed_loop()
    # closed-loop poles within 1e-6 of T's poles (multiple roots compared by cluster mean)
    assert_same_roots(cl.poles(), dut.T.poles(), atol=1e-6)
    assert_allclose(freq(cl, W), freq(dut.T, W), rtol=1e-9)
    # every closed-loop mode = T's poles + the stable pole-zero pairs Gc cancels in G (hidden modes)
    hidden = dut.hidden_modes()
    assert np.all(hidden.real < 0)
    assert_same_roots(dut.closed_loop_poles(), np.concatenate([dut.T.poles(), hidden]), atol=1e-6)
    assert dut.is_internally_stable()


@pytest.mark.parametrize("name", list(DESIGNS))
def test_T_S_Y_against_independent_python_control(name):
    dut = DESIGNS[name]
    L = dut.Gc * dut.G
    T_ind = control.feedback(L, 1)
    S_ind = control.feedback(1, L)
    Y_ind = control.feedback(dut.Gc, dut.G)  # Gc / (1 + Gc G): reference -> plant input
    assert_allclose(freq(dut.T, W), freq(T_ind, W), rtol=1e-9)
    assert_allclose(freq(dut.S, W), freq(S_ind, W), rtol=1e-8)
    assert_allclose(freq(dut.Y, W), freq(Y_ind, W), rtol=1e-9)
    assert_allclose(freq(dut.S, W) + freq(dut.T, W), 1.0, atol=1e-12)


def test_inner_loop_controller_is_the_corrected_eq_5_17():
    dut = inner_loop_design(TAU)
    expected = control.tf([3 * TAU, 1], [TAU**3, 3 * TAU**2])
    assert_allclose(freq(dut.Gc, W), freq(expected, W), rtol=1e-12)
    # minimal: one pole, one zero (s^2 and (tau s + 1)^3 cancelled)
    assert len(dut.Gc.poles()) == 1 and len(dut.Gc.zeros()) == 1
    # Y and S as eqs. 5.15-5.16 (with 3 tau s + 1 in Y)
    assert_allclose(freq(dut.Y, W), freq(s**2 * (3 * TAU * s + 1) / (TAU * s + 1) ** 3, W), rtol=1e-12)
    assert_allclose(freq(dut.S, W), freq(s**2 * (TAU**3 * s + 3 * TAU**2) / (TAU * s + 1) ** 3, W), rtol=1e-10)


def test_printed_eq_5_17_is_unstable_and_corrected_is_not():
    printed = inner_loop_printed_controller(TAU)
    poles = control.feedback(printed * G_DOUBLE_INTEGRATOR, 1).poles()
    rhp = poles[poles.real > 0]
    assert_allclose(sorted(rhp, key=lambda p: p.imag), [4.736 - 56.647j, 4.736 + 56.647j], atol=1e-3)
    corrected = inner_loop_design(TAU).closed_loop_poles()
    assert_same_roots(corrected, [-1 / TAU] * 3, atol=1e-6)


def _drake_unity_feedback_step(controller_tf, duration):
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, ConstantVectorSource, Gain, LogVectorOutput

    b = DiagramBuilder()
    ref = b.AddSystem(ConstantVectorSource([1.0]))
    neg = b.AddSystem(Gain(-1.0, 1))
    err = b.AddSystem(Adder(2, 1))
    ctrl = b.AddSystem(to_linear_system(controller_tf))
    plant = b.AddSystem(to_linear_system(control.tf([1], [1, 0, 0])))
    b.Connect(ref.get_output_port(), err.get_input_port(0))
    b.Connect(neg.get_output_port(), err.get_input_port(1))
    b.Connect(err.get_output_port(), ctrl.get_input_port())
    b.Connect(ctrl.get_output_port(), plant.get_input_port())
    b.Connect(plant.get_output_port(), neg.get_input_port())
    log = LogVectorOutput(plant.get_output_port(), b, 1e-4)
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(duration)
    lg = log.FindLog(sim.get_context())
    return lg.sample_times(), lg.data()[0]


def test_printed_and_corrected_inner_loops_in_drake():
    t, y = _drake_unity_feedback_step(inner_loop_design(TAU).Gc, 0.2)
    _, y_T = control.step_response(inner_loop_T(TAU), t)
    assert_allclose(y, y_T, atol=1e-6)
    t, y = _drake_unity_feedback_step(inner_loop_printed_controller(TAU), 1.0)
    # growth rate Re(p) = 4.74/s: the oscillation grows by e^4.74 ~ 114 per second
    assert np.max(np.abs(y[t > 0.8])) > 20


def test_T_inner_step_overshoots_24_9_percent():
    # T = (3 tau s + 1)/(tau s + 1)^3: y = 1 - e^-x (1 + x - x^2), x = t/tau; peak 1 + 5 e^-3 at x = 3
    dut = to_linear_system(inner_loop_T(TAU))
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    b = DiagramBuilder()
    sys = b.AddSystem(dut)
    b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(), sys.get_input_port())
    log = LogVectorOutput(sys.get_output_port(), b, 1e-5)
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.15)
    lg = log.FindLog(sim.get_context())
    t, y = lg.sample_times(), lg.data()[0]
    x = t / TAU
    assert_allclose(y, 1 - np.exp(-x) * (1 + x - x**2), atol=1e-6)
    assert overshoot_pct(y, 1.0, 0.0) == pytest.approx(500 * math.exp(-3), abs=1e-3)  # 24.894 %
    assert t[np.argmax(y)] == pytest.approx(3 * TAU, abs=2e-5)
    from scipy.optimize import brentq

    x_settle = brentq(lambda x: math.exp(-x) * (x * x - x - 1) - 0.02, 5, 12)  # last exit from the 2 % band
    assert x_settle == pytest.approx(7.9, abs=0.05)
    assert settling_time(t, y, 1.0, 0.0) == pytest.approx(x_settle * TAU, abs=2e-5)  # 0.0790 s


def test_feedforward_filter_inverts_T_inner():
    ff = feedforward_filter(TAU)  # tau_forward = 0.1 tau_in (eq. 5.23)
    assert_allclose(freq(ff * inner_loop_T(TAU), W), freq(1 / (0.1 * TAU * s + 1) ** 2, W), rtol=1e-10)
    num, den = ff.num[0][0], ff.den[0][0]
    assert len(num) == len(den) == 4  # biproper
    assert num[0] / den[0] == pytest.approx(TAU**3 / (3 * TAU * (0.1 * TAU) ** 2))  # 33.3: the step spike
    assert_allclose(np.sort(ff.poles().real), [-1 / (0.1 * TAU)] * 2 + [-1 / (3 * TAU)], rtol=1e-6)


def test_ml_gains_eq_5_49_and_5_74():
    assert camera_gain_C1(math.radians(60), 2.8) == pytest.approx(4 * 2.8)
    # K1 = dv/dq_T at q_T = 0 (finite differences of eq. 3.187)
    from vsdrake.maps.siso import siso_camera_and_tool

    qV, h = math.radians(-65), 1e-7
    fd = (siso_camera_and_tool(h, qV, 1.0, 0.135, 2.8) - siso_camera_and_tool(-h, qV, 1.0, 0.135, 2.8)) / (2 * h)
    assert tool_gain_K1(qV, 1.0, 0.135, 2.8) == pytest.approx(fd, rel=1e-7)
    d = model_linearization_visual_design(0.7, math.radians(20))
    Gc = (1 / camera_gain_C1(math.radians(20), 2.8)) * (TAU * s + 1) ** 3 / (3 * TAU * s + 1) * 100 / (s**2 + 14 * s)
    assert_allclose(freq(d.Gc, W), freq(Gc, W), rtol=1e-10)  # eq. 5.55


def test_fl_controller_eq_5_43():
    z, wn, te = 0.7, 10.0, 0.01
    d = feedback_linearization_design(z)
    Gc = ((wn**2 * te + 2 * z * wn) * s + wn**2) / (te * s + 2 * z * wn * te + 1)
    assert_allclose(freq(d.Gc, W), freq(Gc, W), rtol=1e-12)
    S = s**2 * (te * s + 2 * z * wn * te + 1) / ((s**2 + 2 * z * wn * s + wn**2) * (te * s + 1))  # eq. 5.42
    assert_allclose(freq(d.S, W), freq(S, W), rtol=1e-10)


def test_unstable_pole_and_rhp_zero_plants():
    d = youla_design(control.tf([1], [1, -1]), control.tf([3, 1], [1, 2, 1]))  # T(1) = 1
    assert d.is_internally_stable()
    assert_allclose(freq(d.closed_loop(), W), freq(d.T, W), rtol=1e-9)
    d = youla_design(control.tf([-1, 1], [1, 4, 4]), control.tf([-1, 1], [1, 2, 1]))  # T keeps the zero at 1
    assert d.is_internally_stable()
    assert np.all(d.Y.poles().real < 0)


def test_to_linear_system_is_minimal_and_block_diagonal():
    tf = inner_loop_design(TAU).Gc
    dut = to_linear_system(tf, n_channels=3)
    A, B, C, D = dut.A(), dut.B(), dut.C(), dut.D()
    assert A.shape == (3, 3) and B.shape == (3, 3) and D.shape == (3, 3)
    for w in (1.0, 50.0, 3e3):
        H = C @ np.linalg.solve(1j * w * np.eye(3) - A, B) + D
        assert_allclose(H, np.eye(3) * complex(tf(1j * w)), rtol=1e-12, atol=1e-12)
    # the inner loop, T_forward and the ML controller: states = denominator degree
    for tf in (inner_loop_T(TAU), feedforward_filter(TAU), DESIGNS["ml_visual_phi20_zeta0.5"].Gc):
        A, *_ = realize(tf)
        assert A.shape[0] == len(tf.den[0][0]) - 1
    # discrete realisation
    dd = to_linear_system(inner_loop_T(TAU), time_period=1e-3)
    assert dd.time_period() == 1e-3
    ref = control.c2d(inner_loop_T(TAU), 1e-3)  # zoh
    for w in (1.0, 100.0, 1000.0):
        z = np.exp(1j * w * 1e-3)
        H = dd.C() @ np.linalg.solve(z * np.eye(3) - dd.A(), dd.B()) + dd.D()
        assert complex(H[0, 0]) == pytest.approx(complex(ref(z)), rel=1e-9)


def test_inner_loop_model_with_rate_has_no_feedthrough():
    dut = inner_loop_model_system(TAU, n_channels=2, with_rate=True)
    assert dut.get_output_port().size() == 4 and not np.any(dut.D())
    # q_dot row = C A: its transfer function is s T_inner
    A, B, C = dut.A(), dut.B(), dut.C()
    w = 30.0
    H = C @ np.linalg.solve(1j * w * np.eye(6) - A, B)
    T = complex(inner_loop_T(TAU)(1j * w))
    assert_allclose(H, np.vstack([np.eye(2) * T, np.eye(2) * 1j * w * T]), rtol=1e-10)


# ----------------------------------------------------------------------------- bad input


def test_non_proper_design_rejected():
    with pytest.raises(YoulaError, match="not proper: T has relative degree 1 < 2 of G"):
        youla_design(G_DOUBLE_INTEGRATOR, control.tf([2, 1], [1, 2, 1]))  # satisfies 5.10-5.11
    with pytest.raises(YoulaError, match="T is not proper"):
        youla_design(G_DOUBLE_INTEGRATOR, control.tf([1, 2, 1], [1, 1]))
    with pytest.raises(YoulaError, match="non-proper"):
        realize(control.tf([1, 0, 0], [1, 1]))


def test_interpolation_violation_rejected():
    with pytest.raises(
        YoulaError,
        match=r"interpolation conditions \(eqs. 5.10-5.11\) at G's unstable pole s = 0 "
        r"of multiplicity 2.*T\^\(1\)\(0\) = 0 \(got -0.02\)",
    ):
        youla_design(G_DOUBLE_INTEGRATOR, control.tf([1], [TAU**2, 2 * TAU, 1]))
    with pytest.raises(YoulaError, match=r"T\(1\) = 1 \(got 0.5\)"):
        youla_design(control.tf([1], [1, -1]), control.tf([1], [1, 1]))
    with pytest.raises(YoulaError, match="unstable zero s = 1"):
        youla_design(control.tf([-1, 1], [1, 4, 4]), control.tf([1], [1, 2, 1]))
    with pytest.raises(YoulaError, match="T must be stable"):
        youla_design(G_DOUBLE_INTEGRATOR, control.tf([1], [1, -1]))


@pytest.mark.parametrize("bad", [0.0, -0.01, math.nan, math.inf])
def test_bad_tau_rejected(bad):
    with pytest.raises(ParameterRangeError, match="tau must be a finite number > 0"):
        inner_loop_design(bad)
    with pytest.raises(ParameterRangeError, match="tau_in must be a finite number > 0"):
        feedforward_filter(bad)


@pytest.mark.parametrize("bad", [0.0, -0.5, math.nan])
def test_bad_zeta_rejected(bad):
    with pytest.raises(ParameterRangeError, match=r"zeta \(damping ratio\) must be a finite number > 0"):
        feedback_linearization_design(bad)
    with pytest.raises(ParameterRangeError, match=r"zeta \(damping ratio\) must be a finite number > 0"):
        model_linearization_visual_design(bad, math.radians(20))


def test_bad_omega_n_and_phi_rejected():
    with pytest.raises(ParameterRangeError, match="omega_n must be a finite number > 0 rad/s"):
        feedback_linearization_design(0.7, omega_n=0.0)
    with pytest.raises(ParameterRangeError, match=r"valid range is \(-90 deg, 90 deg\)"):
        model_linearization_visual_design(0.7, math.radians(90))
    with pytest.raises(ParameterRangeError, match=r"q_V_bar .* valid range is \(-90 deg, 90 deg\)"):
        model_linearization_tool_design(0.7, math.radians(-100))
    with pytest.raises(ParameterRangeError, match="L_t < L_VT"):
        tool_gain_K1(0.0, 0.1, 0.135, 2.8)
    with pytest.raises(ValueError, match="n_channels must be a positive integer"):
        to_linear_system(inner_loop_T(TAU), 0)
