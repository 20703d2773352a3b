"""Diagram-level checks of ``limits: irb4600``: the drives saturate on the plant side, the references stay within
the limits, and the conditioned controllers recover from saturation (docs/limits.md)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vsdrake.diagrams.inner_loop import build_inner_loop
from vsdrake.models.limits import IRB4600_LIMITS as L
from vsdrake.scenarios.registry import get_scenario


def _names(diagram):
    return sorted(s.get_name() for s in diagram.GetSystems() if "SharedPointerSystem@" not in s.get_name())


def test_ideal_limits_build_the_dissertations_inner_loop():
    assert _names(build_inner_loop(limits="ideal")) == _names(build_inner_loop())
    limited = _names(build_inner_loop(limits="irb4600"))
    for name in ("actuator_saturation", "camera_robot_reference_governor", "tool_robot_reference_governor"):
        assert name in limited


@pytest.fixture(scope="module")
def inner_steps():
    scenario = get_scenario("inner-loop-step")
    ideal = scenario.run(scenario.configure({}))
    limited = scenario.run(scenario.configure({"limits": "irb4600", "duration": 2.0}))
    return ideal.metrics, limited.metrics


def test_the_ideal_step_asks_far_beyond_an_irb4600(inner_steps):
    """The issue's numbers: 2.8e8 N m and 6.2e5 V on section 5.1's step, 27x the axis speed."""
    ideal, _ = inner_steps
    assert ideal["limits"] == "ideal"
    assert ideal["peak_torque_fraction"] * L.torque[0] == pytest.approx(2.8e8, rel=0.01)
    assert ideal["peak_voltage_fraction"] * L.voltage[0] == pytest.approx(6.2e5, rel=0.01)
    assert ideal["peak_speed_fraction"] > 20


def test_the_governed_step_stays_within_the_limits_and_settles_cleanly(inner_steps):
    _, m = inner_steps
    assert m["limits"] == "irb4600"
    # the references are within 80 % of the speed/acceleration limits: the drives never saturate
    assert m["peak_torque_fraction"] < 0.9 and m["peak_speed_fraction"] < 0.8 and m["peak_voltage_fraction"] < 1
    assert m["overshoot_pct"] < 0.5
    # 30-90 deg moves at ~5 rad/s^2: the motors' time (the ideal loop takes 0.12 s)
    assert 0.8 < m["time_to_0_1deg_s"] < 1.5
    assert m["stable"]


def test_a_raw_saturating_step_is_bounded_by_the_drives(tmp_path):
    """Without the governor the inner loop's step saturates every drive; the plant never gets more than the
    limits (they act on the plant side), the conditioned loop stays bounded."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from vsdrake.diagrams.simulation import make_simulator, simulator_config
    from vsdrake.models.limits import limit_fractions

    inner = build_inner_loop(limits="irb4600", governed=())
    builder = DiagramBuilder()
    loop = builder.AddSystem(inner)
    logs = {n: LogVectorOutput(loop.GetOutputPort(n), builder, 1e-3) for n in ("tool_robot.state", "actuation")}
    for n in ("camera_robot.q_ref", "tool_robot.q_ref", "camera_robot.d_q", "tool_robot.d_q"):
        builder.ExportInput(loop.GetInputPort(n), n)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant = inner.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), np.zeros(12))
    step = np.deg2rad([30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
    for robot in ("camera_robot", "tool_robot"):
        diagram.GetInputPort(f"{robot}.q_ref").FixValue(context, step)
        diagram.GetInputPort(f"{robot}.d_q").FixValue(context, np.zeros(6))
    make_simulator(diagram, context, simulator_config(1e-4)).AdvanceTo(1.0)
    x = logs["tool_robot.state"].FindLog(context).data().T
    u = logs["actuation"].FindLog(context).data().T[:, 6:]
    f = limit_fractions(x[:, 6:], u, L)
    assert max(f["current"]) == pytest.approx(1.0)  # it saturates ...
    assert max(f["current"]) <= 1 + 1e-9 and max(f["voltage"]) <= 1 + 1e-9  # ... and never beyond
    assert np.all(np.isfinite(x)) and np.abs(x[:, :6]).max() < np.pi


@pytest.mark.slow
def test_conditioning_keeps_the_mimo_controller_from_winding_up():
    """visual-scenario-2's 1 deg step disturbance saturates the drives at t = 0: conditioned on the inner loops'
    saturation share the adaptive controller recovers; without it its filter winds up and the camera runs away."""
    scenario = get_scenario("visual-scenario-2")
    with_aw = scenario.run(scenario.configure({"limits": "irb4600", "duration": 1.6})).metrics
    without = scenario.run(scenario.configure({"limits": "irb4600", "anti_windup": False, "duration": 1.6})).metrics
    assert with_aw["peak_current_fraction"] == pytest.approx(1.0)  # the drives did saturate
    assert with_aw["stable"] and with_aw["final_feature_error_px"] <= 0.5
    assert with_aw["time_to_0_5px_s"] < 1.6
    assert without["final_position_error_mm"] > 100.0


@pytest.mark.slow
def test_the_tool_scenario_reaches_the_bolt_with_real_limits():
    scenario = get_scenario("tool-scenario-1")
    m = scenario.run(scenario.configure({"limits": "irb4600"})).metrics
    assert m["feedforward_move"]["planner"] == "ruckig" and m["feedforward_move"]["duration_s"] > 0.5
    assert m["final_position_error_mm"] < 0.1 and m["time_to_1mm_s"] < 1.5
    assert m["peak_speed_fraction"] <= 1.0 and m["peak_current_fraction"] <= 1.0 + 1e-9
    # with L kept (eq. 3.100) the steps in the current command slew at the full supply (docs/errata.md LM7)
    assert m["peak_voltage_fraction"] == 1.0
    assert not m["exceeds_joint_speed_limits"]


def test_siso_loops_with_limits_are_stable_and_the_feedforward_follows_the_move():
    from vsdrake.scenarios.siso import siso_configs
    from vsdrake.scenarios.siso_response import response_metrics, simulate_response

    cfg = replace(siso_configs()["siso-visual-case1"], limits="irb4600", duration=2.0)
    ml = response_metrics(simulate_response(cfg, "ml", 1.0))
    assert ml["stable"] and ml["converged"] and ml["overshoot_pct"] < 1.0
    assert ml["peak_current_fraction"] <= 1 + 1e-9
    ff = response_metrics(simulate_response(cfg, "ml_ff", 1.0))
    assert ff["stable"] and ff["converged"] and ff["overshoot_pct"] < 1.0
    assert ff["peak_speed_fraction"] < 0.8 + 1e-3  # the planned move's margin


def test_saturated_search_moves_cost_far_less_than_the_unlimited_closed_form():
    """The closed form of eq. (4.19) is the unlimited tau_in = 10 ms response; the drives cannot deliver it."""
    from vsdrake.diagrams.search import make_problem
    from vsdrake.scenarios.search import saturated_path_energy

    problem = make_problem(resolution=0.05)
    row = problem.energy[problem.start]
    path = [problem.start, int(np.argsort(row)[len(row) // 2])]  # a median move from the start
    out = saturated_path_energy(problem, path, "irb4600")
    (move,) = out["moves"]
    assert 0 < move["simulated_physical_ws"] < 1e-2 * move["closed_form_physical_ws"]
    assert move["time_to_0_1deg_s"] > 0.12  # slower than the ideal move
