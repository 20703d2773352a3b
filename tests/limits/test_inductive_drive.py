"""The drives with the armature inductance (eq. 3.100 with L kept; docs/limits.md, docs/errata.md LM7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from vsdrake.diagrams.simulation import make_simulator, simulator_config
from vsdrake.models.limits import IRB4600_LIMITS, drive_current, limit_fractions, saturate_motor
from vsdrake.systems.inner_loop import SaturatedJoint

AXIS1 = IRB4600_LIMITS.joints(0)
A = AXIS1.actuator
TAU_E = A.L / A.R  # 3.33 ms


def test_a_current_step_takes_l_delta_i_over_delta_t():
    """A current change di in dt within the supply: V = R di / (1 - exp(-dt/tau_e)) = L di/dt + R di/2 + O(dt)."""
    for dt, di in ((1e-4, 10.0), (1e-3, 500.0)):
        i, V = drive_current(np.array([di]), np.array([0.0]), dt, np.array([0.0]), AXIS1)
        assert i[0] == di
        assert V[0] == pytest.approx(A.R * di / (1 - math.exp(-dt / TAU_E)), rel=1e-12)
        assert V[0] == pytest.approx(A.L * di / dt + A.R * di / 2, rel=(dt / TAU_E) ** 2)
    # with the back emf and a current already flowing: R i + L di/dt + K_m N q_dot
    q_dot, i0, dt, di = 2.0, 1000.0, 1e-5, 1.0
    _, V = drive_current(np.array([i0 + di]), np.array([i0]), dt, np.array([q_dot]), AXIS1)
    assert V[0] == pytest.approx(A.R * (i0 + di / 2) + A.L * di / dt + A.K_m * A.N * q_dot, rel=1e-6)


def test_beyond_the_supply_the_current_follows_the_rl_response_to_the_full_voltage():
    V_max = AXIS1.voltage[0]
    for dt in (1e-4, 1e-3, 2e-3):
        i, V = drive_current(np.array([1e9]), np.array([0.0]), dt, np.array([0.0]), AXIS1)
        assert V[0] == V_max
        assert i[0] == pytest.approx(V_max / A.R * (1 - math.exp(-dt / TAU_E)), rel=1e-12)
        i, V = drive_current(np.array([-1e9]), np.array([100.0]), dt, np.array([3.0]), AXIS1)
        assert V[0] == -V_max
        i_inf = (-V_max - A.K_m * A.N * 3.0) / A.R
        assert i[0] == pytest.approx(i_inf + (100.0 - i_inf) * math.exp(-dt / TAU_E), rel=1e-12)
    # dt = 0: the current cannot move
    i, V = drive_current(np.array([5.0]), np.array([1.0]), 0.0, np.array([0.0]), AXIS1)
    assert i[0] == 1.0 and V[0] == A.R * 1.0


def test_without_an_anchor_the_drive_is_the_static_one_bit_for_bit():
    rng = np.random.default_rng(0)
    u = rng.normal(0, 3e4, (50, 6))
    q_dot = rng.normal(0, 2, (50, 6))
    for uc, qd in zip(u, q_dot):
        static = saturate_motor(uc, qd, IRB4600_LIMITS)
        again = saturate_motor(uc, qd, IRB4600_LIMITS, i_prev=None)
        for x, y in zip(static, again):
            assert np.array_equal(x, y)


def _step_joint(v, duration, max_step=1e-4):
    """A SaturatedJoint (axis 1, at rest, no gravity) fed a constant virtual input v from t = 0."""
    b = DiagramBuilder()
    joint = b.AddSystem(SaturatedJoint(AXIS1, inertia=6486.6))
    src = b.AddSystem(ConstantVectorSource([v]))
    b.Connect(src.get_output_port(), joint.GetInputPort("virtual_input"))
    logs = {n: LogVectorOutput(joint.GetOutputPort(n), b, 1e-5) for n in ("state", "actuation", "peak_voltage")}
    d = b.Build()
    sim = make_simulator(d, d.CreateDefaultContext(), simulator_config(1e-6, max_step_size=max_step))
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    return {n: (lg.FindLog(ctx).sample_times(), lg.FindLog(ctx).data().T) for n, lg in logs.items()}


def test_a_current_step_rises_at_the_rl_law_and_peaks_at_the_supply_voltage():
    """The step asks for the peak current at once: the current rises as V_max/R (1 - exp(-t/tau_e)) (the back emf
    is < 0.2 % of V_max in these 4 ms), reaching i_peak = 3357.5 A after -tau_e ln(1 - R i_peak / V_max) = 2.61 ms;
    the drive's peak voltage is the supply. The static drive (eq. 3.108) had the current at once."""
    k = A.N * A.K_m
    i_peak = AXIS1.current_effective[0]
    V_max = AXIS1.voltage[0]
    t_rise = -TAU_E * math.log(1 - A.R * i_peak / V_max)
    assert t_rise == pytest.approx(2.61e-3, abs=0.01e-3)
    logs = _step_joint(v=100.0, duration=4e-3)  # J v = 6.5e5 N m: far beyond the current limit
    t, x = logs["state"]
    _, u = logs["actuation"]
    i = (u[:, 0] - k**2 / A.R * x[:, 1]) / k
    emf = A.K_m * A.N * x[:, 1]
    rising = t < t_rise - 1e-5
    expected = (V_max - emf[rising]) / A.R * (1 - np.exp(-t[rising] / TAU_E))
    assert np.allclose(i[rising], expected, rtol=2e-3, atol=1.0)
    assert t[np.argmax(i >= i_peak * (1 - 1e-9))] == pytest.approx(t_rise, abs=2e-5)
    assert np.all(i <= i_peak * (1 + 1e-12))
    assert logs["peak_voltage"][1][-1, 0] == pytest.approx(V_max, rel=1e-12)
    assert emf.max() < 2e-3 * V_max


def test_a_small_current_step_is_slewed_then_tracked_exactly():
    """A small step in v (J v = 5000 N m: 371 A) is rate limited for 0.2 ms at most, then tracked; the drive's
    peak voltage is the supply, reached during that slew."""
    logs = _step_joint(v=5000.0 / 6486.6, duration=5e-3)
    k = A.N * A.K_m
    t, x = logs["state"]
    _, u = logs["actuation"]
    i = (u[:, 0] - k**2 / A.R * x[:, 1]) / k
    i_cmd = (5000.0 + A.B_m * A.N**2 * x[:, 1]) / k  # the current the feedback linearisation asks (eq. 5.5)
    slew = -TAU_E * math.log(1 - A.R * i_cmd[0] / AXIS1.voltage[0])
    after = t > slew + 2e-5
    assert np.allclose(i[after], i_cmd[after], rtol=1e-9)
    assert logs["peak_voltage"][1][-1, 0] == pytest.approx(AXIS1.voltage[0], rel=1e-12)


def test_limit_fractions_take_the_drives_own_peak_voltage():
    q_dot = np.zeros((3, 6))
    u = np.full((3, 6), 1e4)
    static = limit_fractions(q_dot, u, IRB4600_LIMITS)
    V = A.R * 1e4 / (A.N * A.K_m)  # eq. 4.24
    assert static["voltage"] == pytest.approx(list(np.full(6, V) / IRB4600_LIMITS.voltage))
    peak = np.arange(1.0, 7.0) * 10.0
    given = limit_fractions(q_dot, u, IRB4600_LIMITS, peak_voltage=peak)
    assert given["voltage"] == pytest.approx(list(peak / IRB4600_LIMITS.voltage))
    assert given["current"] == static["current"] and given["torque"] == static["torque"]
