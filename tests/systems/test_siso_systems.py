"""SISO LeafSystems: plants, estimator, feedforward inverses, FL interface (R, G), bumpless switch."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LinearSystem, LogVectorOutput

from vsdrake.control.feedback_linearization import (
    ToolFLModel,
    VisualFLModel,
    derive_R_G,
    tool_R_G,
    visual_R_G,
)
from vsdrake.control.youla import ParameterRangeError
from vsdrake.maps.siso import siso_bearing, siso_camera_and_tool, siso_camera_on_robot
from vsdrake.systems.linear import state_transformation_system
from vsdrake.systems.siso import (
    BumplessSwitch,
    FeatureEstimator,
    FeedbackLinearizationInterface,
    SisoCameraAndTool,
    SisoCameraAndToolInverse,
    SisoCameraOnRobot,
    SisoCameraOnRobotInverse,
)

F, TAU, ALPHA = 2.8, 0.01, math.radians(120)
QV2, LVT2, LT = math.radians(-65), 1.0, 0.135  # tool case 2 geometry


def _eval(dut, port, **inputs):
    ctx = dut.CreateDefaultContext()
    for name, v in inputs.items():
        dut.GetInputPort(name).FixValue(ctx, np.atleast_1d(v))
    return dut.GetOutputPort(port).Eval(ctx)


# ----------------------------------------------------------------------------- plants


@pytest.mark.parametrize("q_deg", [-40.0, -20.0, 0.0, 30.0, 45.0])
def test_camera_on_robot_plant(q_deg):
    phi, q = math.radians(20), math.radians(q_deg)
    dut = SisoCameraOnRobot(phi, F, ALPHA)
    assert _eval(dut, "image_features", q=q)[0] == pytest.approx(float(siso_camera_on_robot(q, phi, F)), rel=1e-13)
    assert _eval(dut, "bearing", q=q)[0] == pytest.approx(phi + q)
    margin = _eval(dut, "view_margin", q=q)[0]
    assert margin == pytest.approx(ALPHA / 2 - abs(phi + q))
    assert _eval(dut, "features_valid", q=q)[0] == (1.0 if margin >= 0 else 0.0)


@pytest.mark.parametrize("q_deg", [-170.0, 0.0, 35.21, 50.0, 120.0])
def test_camera_and_tool_plant(q_deg):
    q = math.radians(q_deg)
    dut = SisoCameraAndTool(QV2, LVT2, LT, F, ALPHA)
    assert _eval(dut, "image_features", q=q)[0] == pytest.approx(
        float(siso_camera_and_tool(q, QV2, LVT2, LT, F)), rel=1e-12, abs=1e-12
    )
    assert _eval(dut, "bearing", q=q)[0] == pytest.approx(float(siso_bearing(q, QV2, LVT2, LT)), abs=1e-14)
    X, Y = _eval(dut, "p_VI", q=q)
    # eq. 3.184's camera coordinates from p_VI
    Yc = LT * math.sin(q - QV2) + LVT2 * math.sin(QV2)
    Zc = -LT * math.cos(q - QV2) + LVT2 * math.cos(QV2)
    assert X * math.cos(QV2) + Y * math.sin(QV2) == pytest.approx(Zc, abs=1e-14)
    assert X * math.sin(QV2) - Y * math.cos(QV2) == pytest.approx(Yc, abs=1e-14)


def test_tool_case_2_view_interval_reproduces_section_5_5():
    # with L_t/L_VT = 0.135 the tool is in view exactly for q_T in [35.21, 134.79] deg (section 5.5)
    dut = SisoCameraAndTool(QV2, LVT2, LT, F, ALPHA)
    for q_deg, inside in ((35.15, False), (35.25, True), (134.75, True), (134.85, False), (0.0, False)):
        assert _eval(dut, "features_valid", q=math.radians(q_deg))[0] == float(inside), q_deg


def test_feedforward_inverses_round_trip():
    phi = math.radians(60)
    v = float(siso_camera_on_robot(math.radians(-60), phi, F))
    assert _eval(SisoCameraOnRobotInverse(phi, F), "q", desired_features=v)[0] == pytest.approx(math.radians(-60))
    v = float(siso_camera_and_tool(math.radians(50), QV2, LVT2, LT, F))
    dut = SisoCameraAndToolInverse(QV2, LVT2, LT, F)
    assert _eval(dut, "q", desired_features=v)[0] == pytest.approx(math.radians(50), abs=1e-12)


def test_feature_estimator():
    dut = FeatureEstimator(QV2, LVT2, LT, F)
    for q in np.radians([0.0, 20.0, 50.0]):
        est = _eval(dut, "estimated_features", q=q)[0]
        assert est == pytest.approx(float(siso_camera_and_tool(q, QV2, LVT2, LT, F)), rel=1e-12)
    # it equals the measurement when d = 0 and misses it by H(q + d) - H(q) otherwise
    plant = SisoCameraAndTool(QV2, LVT2, LT, F, ALPHA)
    q, d = math.radians(30), math.radians(15)
    assert _eval(dut, "estimated_features", q=q)[0] == pytest.approx(_eval(plant, "image_features", q=q)[0])
    gap = _eval(plant, "image_features", q=q + d)[0] - _eval(dut, "estimated_features", q=q)[0]
    expected = float(siso_camera_and_tool(q + d, QV2, LVT2, LT, F) - siso_camera_and_tool(q, QV2, LVT2, LT, F))
    assert gap == pytest.approx(expected, rel=1e-12)
    assert gap == pytest.approx(0.3196, abs=1e-4)  # mm: what a hard switch would inject here


def test_plant_parameter_errors():
    with pytest.raises(ParameterRangeError, match=r"alpha must be in \(0 deg, 180 deg\)"):
        SisoCameraOnRobot(0.1, F, math.radians(200))
    with pytest.raises(ParameterRangeError, match="need L_t < L_VT"):
        SisoCameraAndTool(QV2, 0.1, 0.135)
    with pytest.raises(ParameterRangeError, match="F must be a finite number > 0"):
        SisoCameraOnRobot(0.1, 0.0)


# ----------------------------------------------------------------------------- R and G


def _w_rhs(x, u, tau):
    W, Wd, Wdd = x
    return np.array([Wd, Wdd, (u - W - 3 * tau * Wd - 3 * tau**2 * Wdd) / tau**3])  # eq. 5.25


def _propagate(x, u, tau, h, n=50):
    dt = h / n
    for _ in range(n):
        k1 = _w_rhs(x, u, tau)
        k2 = _w_rhs(x + dt / 2 * k1, u, tau)
        k3 = _w_rhs(x + dt / 2 * k2, u, tau)
        k4 = _w_rhs(x + dt * k3, u, tau)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _y_ddot_fd(model, x, u, d, h=1e-5):
    """Second derivative of y = h(3 tau W' + W + d) along the W dynamics, by central differences."""
    y = [model.output(3 * TAU * xx[1] + xx[0] + d) for xx in (_propagate(x, u, TAU, -h), x, _propagate(x, u, TAU, h))]
    return (y[0] - 2 * y[1] + y[2]) / h**2


MODELS = {
    "visual": VisualFLModel(math.radians(20), F, TAU),
    "tool_case1": ToolFLModel(math.radians(-5), 4.2, LT, F, TAU),
    "tool_case2": ToolFLModel(QV2, LVT2, LT, F, TAU),
}


@pytest.mark.parametrize("name", list(MODELS))
def test_R_G_match_finite_differences(name):
    model = MODELS[name]
    rng = np.random.default_rng(1)
    for _ in range(6):
        x = np.array([rng.uniform(0.1, 0.6), rng.uniform(-2, 2), rng.uniform(-30, 30)])
        d, u = rng.uniform(-0.2, 0.2), rng.uniform(-1, 1)
        R, G = model.R_G(*x, d)
        fd = _y_ddot_fd(model, x, u, d)
        assert R + G * u == pytest.approx(fd, rel=2e-5, abs=1e-6 * abs(G))
        # G = d(y'')/du
        fd2 = _y_ddot_fd(model, x, u + 0.5, d)
        assert G == pytest.approx((fd2 - fd) / 0.5, rel=1e-4)


def _printed_tool_R(W, Wd, Wdd, *, q_V_bar, d, L_VT, L_t, F, tau):
    """Eq. 5.67 / (D27) as printed: the B term multiplies theta', not theta'^2."""
    theta, thd = 3 * tau * Wd + W + d, 3 * tau * Wdd + Wd
    sigma = math.atan2(L_t * math.sin(theta), L_VT - L_t * math.cos(theta))
    D = L_t**2 + L_VT**2 - 2 * L_t * L_VT * math.cos(theta)
    A = (L_VT * L_t * math.cos(theta) - L_t**2) / D
    B = L_t * L_VT * math.sin(theta) * (L_t**2 - L_VT**2) / D**2
    b = sigma + q_V_bar
    sec2 = 1 / math.cos(b) ** 2
    return (
        2 * F * sec2 * math.tan(b) * thd**2 * A**2
        + F * sec2 * thd * B
        - F * sec2 * (8 * Wdd + 9 * Wd / tau + 3 * W / tau**2) * A
    )


def test_printed_eq_5_67_misses_a_square():
    model = MODELS["tool_case2"]
    x, d, u = np.array([0.6, 3.0, 20.0]), 0.2, 0.0
    fd = _y_ddot_fd(model, x, u, d)
    R, _ = model.R_G(*x, d)
    printed = _printed_tool_R(*x, q_V_bar=QV2, d=d, L_VT=LVT2, L_t=LT, F=F, tau=TAU)
    assert R == pytest.approx(fd, rel=2e-5)
    thd = 3 * TAU * x[2] + x[1]  # theta' = 3.6 rad/s: the printed term is off by a factor 1/theta'
    # the printed term is wrong by F sec^2 B (theta' - theta'^2): far beyond the finite-difference error
    assert abs(printed - fd) > 100 * abs(R - fd)
    assert printed - R == pytest.approx(
        model.F
        / math.cos(
            math.atan2(LT * math.sin(x[0] + 3 * TAU * x[1] + d), LVT2 - LT * math.cos(x[0] + 3 * TAU * x[1] + d)) + QV2
        )
        ** 2
        * (thd - thd**2)
        * tool_B(x[0] + 3 * TAU * x[1] + d),
        rel=1e-9,
    )


def tool_B(theta):
    D = LT**2 + LVT2**2 - 2 * LT * LVT2 * math.cos(theta)
    return LT * LVT2 * math.sin(theta) * (LT**2 - LVT2**2) / D**2


@pytest.mark.parametrize("kind", ["visual", "tool"])
def test_R_G_match_sympy_derivation(kind):
    sp = pytest.importorskip("sympy")
    R, G, S = derive_R_G(kind)
    args = list(S.values())
    fR, fG = sp.lambdify(args, R, "math"), sp.lambdify(args, G, "math")
    rng = np.random.default_rng(2)
    for _ in range(5):
        vals = dict(
            W=rng.uniform(-0.5, 0.8),
            Wd=rng.uniform(-2, 2),
            Wdd=rng.uniform(-20, 20),
            u=0.0,
            tau=TAU,
            F=F,
            d=rng.uniform(-0.3, 0.3),
        )
        if kind == "visual":
            vals["phi"] = 0.35
            r, g = visual_R_G(vals["W"], vals["Wd"], vals["Wdd"], phi=0.35, d=vals["d"], F=F, tau=TAU)
        else:
            vals.update(q_V=QV2, L_VT=LVT2, L_t=LT)
            r, g = tool_R_G(
                vals["W"], vals["Wd"], vals["Wdd"], q_V_bar=QV2, d=vals["d"], L_VT=LVT2, L_t=LT, F=F, tau=TAU
            )
        a = [vals[k] for k in S]
        assert fR(*a) == pytest.approx(r, rel=1e-11, abs=1e-9)
        assert fG(*a) == pytest.approx(g, rel=1e-12)


def test_fl_interface_system():
    model = MODELS["tool_case2"]
    dut = FeedbackLinearizationInterface(model, "measured")
    W = np.array([0.4, 0.8, -5.0])
    d = math.radians(15)
    y = float(model.output(3 * TAU * W[1] + W[0] + d))  # the measurement
    R, G = model.R_G(*W, d)
    assert _eval(dut, "disturbance_estimate", virtual_input=2.0, w_states=W, image_features=y)[0] == pytest.approx(d)
    assert _eval(dut, "q_feedback", virtual_input=2.0, w_states=W, image_features=y)[0] == pytest.approx((2 - R) / G)
    zero = FeedbackLinearizationInterface(model, "zero")
    R0, G0 = model.R_G(*W, 0.0)
    assert _eval(zero, "q_feedback", virtual_input=2.0, w_states=W, image_features=y)[0] == pytest.approx((2 - R0) / G0)
    with pytest.raises(ValueError, match="'measured' or 'zero'"):
        FeedbackLinearizationInterface(model, "oracle")


def test_state_transformation_recovers_W_exactly():
    # T_inner realised in W coordinates (state [W, W', W''], outputs [q, q_dot]) vs eqs. 5.44-5.46
    A = np.array([[0, 1, 0], [0, 0, 1], [-1 / TAU**3, -3 / TAU**2, -3 / TAU]])
    B = np.array([[0], [0], [1 / TAU**3]])
    C = np.array([[1, 3 * TAU, 0], [0, 1, 3 * TAU]])

    from pydrake.systems.primitives import Sine

    b = DiagramBuilder()
    src = b.AddSystem(Sine(1.0, 40.0, 0.3, 1))
    inner = b.AddSystem(LinearSystem(A, B, np.vstack([C, np.eye(3)]), np.zeros((5, 1))))
    from pydrake.systems.primitives import Demultiplexer

    demux = b.AddSystem(Demultiplexer([2, 3]))
    dut = b.AddSystem(state_transformation_system(TAU))
    b.Connect(src.get_output_port(0), inner.get_input_port())
    b.Connect(inner.get_output_port(), demux.get_input_port())
    b.Connect(demux.get_output_port(0), dut.get_input_port())
    log_true = LogVectorOutput(demux.get_output_port(1), b, 1e-3)
    log_dut = LogVectorOutput(dut.get_output_port(), b, 1e-3)
    sim = Simulator(b.Build())
    from pydrake.systems.analysis import ResetIntegratorFromFlags

    ResetIntegratorFromFlags(sim, "runge_kutta5", 1e-3)
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    sim.AdvanceTo(0.5)
    ctx = sim.get_context()
    assert_allclose(log_dut.FindLog(ctx).data(), log_true.FindLog(ctx).data(), atol=1e-7)


# ----------------------------------------------------------------------------- bumpless switch


class _Signals(LeafSystem):
    """measured = 1 + sin t, estimated = sin t (gap 1), view_margin = 0.5 - |t - 1| (in view on (0.5, 1.5))."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("measured", 1, lambda c, o: o.SetAtIndex(0, 1 + math.sin(c.get_time())))
        self.DeclareVectorOutputPort("estimated", 1, lambda c, o: o.SetAtIndex(0, math.sin(c.get_time())))
        self.DeclareVectorOutputPort("margin", 1, lambda c, o: o.SetAtIndex(0, 0.5 - abs(c.get_time() - 1)))


def _simulate_switch(tc=0.05, t_end=2.0, period=1e-4, switch_period=None):
    b = DiagramBuilder()
    src = b.AddSystem(_Signals())
    dut = b.AddSystem(BumplessSwitch(1, tc, switch_period))
    b.Connect(src.GetOutputPort("measured"), dut.GetInputPort("measured_features"))
    b.Connect(src.GetOutputPort("estimated"), dut.GetInputPort("estimated_features"))
    b.Connect(src.GetOutputPort("margin"), dut.GetInputPort("view_margin"))
    ly = LogVectorOutput(dut.GetOutputPort("image_features"), b, period)
    la = LogVectorOutput(dut.GetOutputPort("active_source"), b, period)
    sim = Simulator(b.Build())
    sim.get_mutable_context().SetAccuracy(1e-8)
    sim.Initialize()
    sim.AdvanceTo(t_end)
    ctx = sim.get_context()
    t = ly.FindLog(ctx).sample_times()
    return dut, t, ly.FindLog(ctx).data()[0], la.FindLog(ctx).data()[0]


def test_bumpless_switch_has_no_step_at_a_switch():
    tc = 0.05
    dut, t, y, active = _simulate_switch(tc)
    # two switches, at the margin's zero crossings t = 0.5 (enter) and 1.5 (leave)
    times = [e[0] for e in dut.switch_log]
    assert_allclose(times, [0.5, 1.5], atol=1e-6)
    assert [(e[1], e[2]) for e in dut.switch_log] == [(0.0, 1.0), (1.0, 0.0)]
    assert max(e[3] for e in dut.switch_log) < 1e-12  # output before == after, at the event
    assert (
        active[t < 0.499].max() == 0 and active[(t > 0.501) & (t < 1.499)].min() == 1 and active[t > 1.501].max() == 0
    )
    # in the log (1e-4 s samples) the largest sample-to-sample change is bounded by the slope
    # (|cos t| + gap/time_constant) dt = 2.1e-3: no step, against the unit gap a hard switch injects
    assert np.max(np.abs(np.diff(y))) < (1 + 1 / tc) * 1e-4 * 1.01
    # bumpless transfer by offset decay: y = new source + gap * exp(-(t - t_s)/tc)
    for ts, sign, src in ((0.5, -1.0, lambda tt: 1 + np.sin(tt)), (1.5, 1.0, lambda tt: np.sin(tt))):
        k = (t > ts + 1e-3) & (t < ts + 0.4)
        assert_allclose(y[k], src(t[k]) + sign * np.exp(-(t[k] - ts) / tc), atol=1e-6)


def test_sampled_bumpless_switch_matches_the_continuous_one_at_its_samples():
    """period = h: the switch happens at the first sample with margin >= 0 (< 0), and then the
    offset decays exactly as exp(-(t - t_s)/tc), so at the samples the output equals the
    continuous switch's output had it switched at that sample."""
    tc, h = 0.05, 0.002
    dut, t, y, active = _simulate_switch(tc, switch_period=h, period=h)
    times = [e[0] for e in dut.switch_log]
    # first samples with margin >= 0 and with margin < 0: t = 0.5 (margin 0 exactly, up to rounding) and 1.502
    assert len(times) == 2 and abs(times[0] - 0.5) <= h + 1e-9 and abs(times[1] - 1.502) <= h + 1e-9
    assert max(e[3] for e in dut.switch_log) < 1e-12  # bumpless at the event
    for ts, sign, src in ((times[0], -1.0, lambda tt: 1 + np.sin(tt)), (times[1], 1.0, lambda tt: np.sin(tt))):
        # the output a sample after the switch: decay computed from the value held at the switch
        k = (t > ts + 1.5 * h) & (t < ts + 0.4)
        gap = 1.0  # |measured - estimated|
        # a log sample at t_s + n h is published before that sample's update: the offset then has
        # decayed n - 1 times since the reset at t_s
        n = np.round((t[k] - ts) / h)
        assert_allclose(y[k], src(t[k]) + sign * gap * np.exp(-(n - 1) * h / tc), atol=1e-9)
    with pytest.raises(ValueError, match="period must be None"):
        BumplessSwitch(1, 0.05, 0.0)


def test_bumpless_switch_initial_source_and_ports():
    dut = BumplessSwitch(2, 0.1)
    ctx = dut.CreateDefaultContext()
    dut.GetInputPort("measured_features").FixValue(ctx, [1.0, 2.0])
    dut.GetInputPort("estimated_features").FixValue(ctx, [3.0, 4.0])
    dut.GetInputPort("view_margin").FixValue(ctx, [-0.1])
    sim = Simulator(dut, ctx)
    sim.Initialize()
    assert dut.GetOutputPort("active_source").Eval(ctx)[0] == 0.0
    assert_allclose(dut.GetOutputPort("image_features").Eval(ctx), [3.0, 4.0])
    dut.GetInputPort("view_margin").FixValue(ctx, [0.2])
    sim.Initialize()
    assert dut.GetOutputPort("active_source").Eval(ctx)[0] == 1.0
    assert_allclose(dut.GetOutputPort("image_features").Eval(ctx), [1.0, 2.0])
    with pytest.raises(ValueError, match="time_constant must be a finite number of seconds > 0"):
        BumplessSwitch(1, 0.0)
    with pytest.raises(ValueError, match="size must be a positive integer"):
        BumplessSwitch(0)


class _LateDetection(LeafSystem):
    """view_margin crosses zero at t = 0.02 s, but the detector finds marker 1 only from t = 0.05 s."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort(
            "measured", 2, lambda c, o: o.SetFromVector([np.nan if c.get_time() < 0.05 else 1.0, 2.0])
        )
        self.DeclareVectorOutputPort("estimated", 2, lambda c, o: o.SetFromVector([3.0, 4.0]))
        self.DeclareVectorOutputPort("margin", 1, lambda c, o: o.SetAtIndex(0, c.get_time() - 0.02))


def test_bumpless_switch_waits_for_a_complete_measurement():
    """Sampled switch: a measurement with a missing (NaN) marker is not switched to; the switch waits and
    hands over without a step once the measurement is complete (no NaN offset that would never decay).
    (The continuous switch refuses too but retries only at the next crossing.)"""
    period = 0.002
    b = DiagramBuilder()
    src = b.AddSystem(_LateDetection())
    dut = b.AddSystem(BumplessSwitch(2, 0.05, period))
    for a, c in (("measured", "measured_features"), ("estimated", "estimated_features"), ("margin", "view_margin")):
        b.Connect(src.GetOutputPort(a), dut.GetInputPort(c))
    log = LogVectorOutput(dut.GetOutputPort("image_features"), b, 0.001)
    sim = Simulator(b.Build())
    sim.get_mutable_context().SetAccuracy(1e-8)
    sim.AdvanceTo(0.2)
    y = log.FindLog(sim.get_context()).data()
    assert len(dut.switch_log) == 1
    t_switch, old, new, jump = dut.switch_log[0]
    assert (old, new) == (0.0, 1.0) and 0.05 <= t_switch <= 0.05 + period + 1e-9
    assert jump < 1e-12
    assert np.all(np.isfinite(y))  # never NaN, before or after the hand-over
