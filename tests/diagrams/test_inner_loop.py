"""The inner joint loop of Fig. 5.1 on the two-robot MultibodyPlant (section 5.1)."""

import dataclasses

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.systems.controllers import InverseDynamics

from vsdrake.config import ConfigError
from vsdrake.diagrams.inner_loop import build_inner_loop, controller_model, scaled_inertia
from vsdrake.models.irb4600 import IRB4600_ACTUATOR
from vsdrake.models.scene import load_scene
from vsdrake.scenarios.inner_loop import t_inner_step
from vsdrake.scenarios.registry import get_scenario
from vsdrake.systems.inner_loop import ActuatorModel, FeedbackLinearization, joint_damping_vector, motor_electrics

SCENE = load_scene()
MODEL = controller_model(SCENE)
rng = np.random.default_rng(3)


def _fl_output(dut, x, v):
    context = dut.CreateDefaultContext()
    dut.get_input_port(0).FixValue(context, x)
    dut.get_input_port(1).FixValue(context, v)
    return dut.get_output_port(0).Eval(context)


def test_feedback_linearization_makes_qddot_equal_v():
    # Physical check: applying u = M v + h to the plant itself gives q_ddot = v (eq. 5.6).
    dut = FeedbackLinearization(MODEL)
    plant_context = MODEL.CreateDefaultContext()
    for _ in range(5):
        x = np.r_[rng.uniform(-1, 1, 12), rng.uniform(-2, 2, 12)]
        v = rng.uniform(-50, 50, 12)
        u = _fl_output(dut, x, v)
        MODEL.SetPositionsAndVelocities(plant_context, x)
        MODEL.get_actuation_input_port().FixValue(plant_context, u)
        qddot = MODEL.EvalTimeDerivatives(plant_context).CopyToVector()[12:]
        assert_allclose(qddot, v, rtol=1e-9, atol=1e-7)


def test_python_and_drake_feedback_linearization_agree():
    dut = FeedbackLinearization(MODEL)
    drake_fl = InverseDynamics(MODEL, InverseDynamics.InverseDynamicsMode.kInverseDynamics)
    for _ in range(5):
        x = np.r_[rng.uniform(-1, 1, 12), rng.uniform(-2, 2, 12)]
        v = rng.uniform(-50, 50, 12)
        a, b = _fl_output(dut, x, v), _fl_output(drake_fl, x, v)
        assert_allclose(a, b, rtol=1e-12, atol=1e-8 * np.abs(a).max())


def test_damping_is_read_from_the_plant():
    # B N^2 with B = B_m + K_m^2 / R (docs/errata.md D3).
    a = IRB4600_ACTUATOR
    assert_allclose(joint_damping_vector(MODEL), (a.B_m + a.K_m**2 / a.R) * a.N**2, rtol=1e-12)


def test_perturbed_controller_model_is_heavier():
    heavy = controller_model(SCENE, mass_scale=1.2)
    c0, c1 = MODEL.CreateDefaultContext(), heavy.CreateDefaultContext()
    M0, M1 = MODEL.CalcMassMatrix(c0), heavy.CalcMassMatrix(c1)
    rotor = IRB4600_ACTUATOR.J_m * IRB4600_ACTUATOR.N**2
    # Link inertia scales by 1.2; the reflected rotor inertia and the payloads (ZED 2,
    # screwdriver) do not, so compare the entries the 395 kg of links dominate.
    links0, links1 = M0 - rotor * np.eye(12), M1 - rotor * np.eye(12)
    big = np.abs(links0) > 5.0
    assert big.sum() >= 8
    assert_allclose(links1[big], 1.2 * links0[big], rtol=1e-2)
    with pytest.raises(ValueError, match="mass_scale must be a positive"):
        scaled_inertia(0.0)


def test_motor_electrics_energy_balance():
    # Torque delivered by the current, N K_m i, equals the plant input minus the back-EMF
    # damping N^2 K_m^2 / R q_dot that the plant models inside its joint damping.
    a = IRB4600_ACTUATOR
    u, qd = rng.uniform(-1e4, 1e4, 6), rng.uniform(-1, 1, 6)
    V, i, P = motor_electrics(u, qd)
    assert_allclose(a.N * a.K_m * i, u - a.N**2 * a.K_m**2 / a.R * qd, rtol=1e-12)
    assert_allclose(P, V * i)
    dut = ActuatorModel(6)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("actuation").FixValue(context, u)
    dut.GetInputPort("state").FixValue(context, np.r_[np.zeros(6), qd])
    assert_allclose(dut.GetOutputPort("electrical_power").Eval(context), P)


def test_t_inner_closed_form_matches_python_control():
    tau = 0.01
    t = np.linspace(0, 0.2, 401)
    T = control.tf([3 * tau, 1], np.polymul(np.polymul([tau, 1], [tau, 1]), [tau, 1]))
    ref = np.asarray(control.step_response(T, t).outputs, float).squeeze()
    assert_allclose(t_inner_step(t, tau), ref, atol=1e-9)
    # ERRATA: T_inner overshoots 24.9% (1 + 5 e^-3) at 3 tau.
    assert t_inner_step(3 * tau, tau) == pytest.approx(1 + 5 * np.exp(-3), rel=1e-12)


def test_inner_loop_step_tracks_T_inner_on_the_full_plant():
    dut = get_scenario("inner-loop-step").run(get_scenario("inner-loop-step").configure()).metrics
    assert dut["stable"]
    # <= 1% of the step at every joint of both robots (fixed-step RK2 at 1 ms: ~0.3%).
    assert dut["max_deviation_from_T_inner_pct_of_step"] < 1.0
    # Settles within 0.1 s (2% band), as section 5.1 claims ...
    assert dut["settling_time_s"] < 0.1
    # ... but overshoots like T_inner itself (24.9%), not "no (or little) overshoot" (docs/errata.md).
    assert dut["overshoot_pct"] == pytest.approx(24.9, abs=0.5)
    assert dut["T_inner_reference"]["peak_time_s"] == pytest.approx(0.03, abs=1e-3)
    for ee in dut["end_effector"].values():
        assert ee["position_settling_time_s"] < 0.1
        assert ee["position_overshoot_pct"] > 15.0
        assert ee["final_position_error_mm"] < 1e-3


@pytest.mark.slow
def test_accurate_integration_matches_T_inner_exactly():
    cfg = dataclasses.replace(get_scenario("inner-loop-step").configure(), integrator="runge_kutta3", accuracy=1e-6)
    dut = get_scenario("inner-loop-step").run(cfg).metrics
    assert dut["max_deviation_from_T_inner_pct_of_step"] < 0.01


@pytest.mark.parametrize("mass_scale", [0.8, 1.2])
def test_inner_loop_is_robust_to_20pct_mass_error(mass_scale):
    cfg = dataclasses.replace(get_scenario("inner-loop-step").configure(), controller_mass_scale=mass_scale)
    dut = get_scenario("inner-loop-step").run(cfg).metrics
    assert dut["stable"]
    assert dut["settling_time_s"] < 0.1
    assert dut["max_deviation_from_T_inner_pct_of_step"] < 2.0


def test_joint_disturbance_shifts_the_final_joint_angles():
    # The loop drives the *measured* q + d_q to q_R, so the true joints end at q_R - d_q.
    cfg = dataclasses.replace(
        get_scenario("inner-loop-step").configure(), d_q_deg=[0.1, 0.5, 0.2, 0.3, -0.1, 0.3], duration=0.25
    )
    dut = get_scenario("inner-loop-step").run(cfg).metrics
    assert dut["steady_state_error"] < 1e-6
    assert dut["stable"]


def test_bad_inputs():
    with pytest.raises(ValueError, match="tau must be > 0"):
        build_inner_loop(SCENE, tau=0.0)
    with pytest.raises(ValueError, match="feedback_linearization must be"):
        build_inner_loop(SCENE, feedback_linearization="matlab")
    with pytest.raises(ConfigError, match="integrator 'euler' is not one of"):
        dataclasses.replace(get_scenario("inner-loop-step").configure(), integrator="euler")
    with pytest.raises(ConfigError, match="controller_mass_scale must be a positive"):
        dataclasses.replace(get_scenario("inner-loop-step").configure(), controller_mass_scale=-1.0)


def test_outputs_are_written(tmp_path):
    cfg = dataclasses.replace(get_scenario("inner-loop-step").configure(), duration=0.05)
    get_scenario("inner-loop-step").run(cfg, out=tmp_path).metrics
    for name in ("metrics.json", "timeseries.csv", "joints.png"):
        assert (tmp_path / name).is_file()
    import json

    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("settling_time_s", "overshoot_pct", "steady_state_error", "stable", "wall_time_s", "sim_time_s"):
        assert key in metrics
