"""The ``integration:`` option (docs/performance.md): presets, validation, the discrete plant's feedback
linearisation, the discrete inner loop against an independent recursion, and the default against the reference."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from vsdrake.config import ConfigError
from vsdrake.diagrams.inner_loop import build_inner_loop
from vsdrake.diagrams.simulation import (
    INTEGRATION_PRESETS,
    Integration,
    make_simulator,
    resolve_integration,
    simulator_config,
)
from vsdrake.models.scene import load_scene


def test_the_continuous_preset_is_the_simulator_config_of_before():
    """The preset "continuous" is the integrator the MIMO runs used before the option (so the golden metrics stay)."""
    before, now = simulator_config(1e-3), resolve_integration("continuous").simulator_config(1e-3)
    for field in ("integration_scheme", "max_step_size", "accuracy", "use_error_control"):
        assert getattr(now, field) == getattr(before, field), field
    assert resolve_integration("continuous").plant_options() == dict(
        time_step=0.0, contact_approximation="sap", youla_period=None
    )
    assert resolve_integration("reference").simulator_config().accuracy == 1e-9
    assert resolve_integration(INTEGRATION_PRESETS["discrete"]) is INTEGRATION_PRESETS["discrete"]


@pytest.mark.parametrize(
    "spec, match",
    [
        ("fast", "integration must be one of"),
        (3, "preset name or an Integration"),
        (dict(integrator="rk4"), "integration.integrator must be one of"),
        (dict(accuracy=0.0), "integration.accuracy must be > 0"),
        (dict(max_step=-1e-3), "integration.max_step must be > 0"),
        (dict(plant_time_step=-1e-3), "plant_time_step must be >= 0"),
        (dict(youla_period=float("nan")), "youla_period must be a finite number"),
        (dict(contact_approximation="cenic"), "contact_approximation must be one of"),
        (dict(error_control=1), "error_control must be true or false"),
    ],
)
def test_bad_integration_settings_say_what_is_valid(spec, match):
    with pytest.raises(ConfigError, match=match):
        resolve_integration(Integration(**spec) if isinstance(spec, dict) else spec)


def test_the_option_is_validated_in_the_scenarios():
    from vsdrake.scenarios.mimo import tool_scenario, visual_scenario

    assert tool_scenario("tool-scenario-1", integration="discrete").integration == "discrete"
    with pytest.raises(ConfigError, match="integration must be one of"):
        tool_scenario("tool-scenario-1", integration="fast")
    with pytest.raises(ConfigError, match="integration.plant_time_step"):
        visual_scenario("visual-scenario-1", integration={"plant_time_step": -1.0})
    with pytest.raises(ConfigError, match="youla_period .* needs limits: ideal"):
        tool_scenario("tool-scenario-1", integration={"youla_period": 1e-3}, limits="irb4600")
    from vsdrake.scenarios.sequence import SequenceConfig

    assert SequenceConfig(integration="reference").integration == "reference"
    with pytest.raises(ConfigError, match="integration must be one of"):
        SequenceConfig(integration="fast")


def _stepped_loop(dt: float, youla_period=None, contact_approximation="sap", q_error_deg=20.0):
    """The two-arm inner loop on a plant stepped at ``dt``: (diagram, context, tool robot's q_ref, start)."""
    scene = load_scene()
    builder = DiagramBuilder()
    loop = builder.AddNamedSystem(
        "inner_loop",
        build_inner_loop(scene, time_step=dt, contact_approximation=contact_approximation, youla_period=youla_period),
    )
    q_V, q_T = scene.q_V_nominal(), scene.q_T_target()
    for name, v in (
        ("camera_robot.q_ref", q_V),
        ("tool_robot.q_ref", q_T),
        ("camera_robot.d_q", np.zeros(6)),
        ("tool_robot.d_q", np.zeros(6)),
    ):
        builder.Connect(builder.AddSystem(ConstantVectorSource(v)).get_output_port(), loop.GetInputPort(name))
    log = LogVectorOutput(loop.GetOutputPort("tool_robot.state"), builder, dt)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    q0 = q_T + np.deg2rad(q_error_deg) * np.array([1.0, -0.5, 0.5, 1.0, 0.5, 1.0])
    plant = loop.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), np.r_[q_V, q0])
    return diagram, context, loop, log, q_T, q0


@pytest.mark.parametrize("approximation", ["sap", "tamsi", "similar", "lagged"])
def test_the_stepped_plants_feedback_linearisation_gives_q_ddot_equal_v(approximation):
    """Eq. (5.6) for one step of the discrete plant: (v_next - v) / dt = v_cmd (the Youla output), to 1e-9
    relative. The SAP-based solvers step the damping implicitly: without the dt D v_cmd term their step would
    fall short by dt B N^2 / M, ~0.14 % at 1 ms; TAMSI steps it explicitly (with the term it overshot by 0.14 %)."""
    dt = 1e-3
    diagram, context, loop, _, _, _ = _stepped_loop(dt, contact_approximation=approximation)
    plant = loop.GetSubsystemByName("plant")
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.SetVelocities(pc, np.linspace(-0.5, 0.5, 12))  # Coriolis, damping and gravity all at work
    youla = loop.GetSubsystemByName("youla_controller")
    v_cmd = youla.get_output_port().Eval(youla.GetMyContextFromRoot(context))
    x = plant.GetPositionsAndVelocities(pc)
    simulator = make_simulator(diagram, context, resolve_integration("continuous").simulator_config())
    simulator.AdvanceTo(0.5 * dt)  # the plant's step at t = 0 (its next is at dt)
    x_next = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(context))
    accel = (x_next[12:] - x[12:]) / dt
    assert np.max(np.abs(v_cmd)) > 1e3  # a real test: large commanded accelerations
    np.testing.assert_allclose(accel, v_cmd, rtol=1e-9, atol=1e-9 * np.max(np.abs(v_cmd)))
    np.testing.assert_allclose(x_next[:12], x[:12] + dt * x_next[12:], rtol=0, atol=1e-14)  # q_next from v_next


def _tustin_youla_step(dt: float, tau: float, e0: np.ndarray, steps: int) -> np.ndarray:
    """Independent recursion: Gc = (3 tau s + 1) / (tau^3 s + 3 tau^2) by Tustin's s = k (z - 1)/(z + 1),
    k = 2/dt, on the plant q_ddot = v stepped as the discrete plant does (v_next = v + dt u, q_next = q + dt v_next).
    Returns the error q_ref - q at the steps (one row per step)."""
    k = 2.0 / dt
    b0, b1 = 3 * tau * k + 1.0, 1.0 - 3 * tau * k
    a0, a1 = tau**3 * k + 3 * tau**2, 3 * tau**2 - tau**3 * k
    e, v = e0.astype(float).copy(), np.zeros_like(e0, dtype=float)
    e_prev, u_prev = np.zeros_like(e), np.zeros_like(e)
    out = []
    for _ in range(steps):
        out.append(e.copy())
        u = (b0 * e + b1 * e_prev - a1 * u_prev) / a0
        e_prev, u_prev = e.copy(), u
        v = v + dt * u
        e = e - dt * v  # q_ref is constant: e_next = e - dt v_next
    return np.array(out)


def test_the_discrete_inner_loop_is_the_tustin_recursion_on_the_stepped_double_integrator():
    """The preset "discrete" (plant and inner Youla at 1 ms) on the full two-arm plant equals the scalar
    recursion above to 1e-9 rad at every step (the controller reads q_n in the step that makes q_{n+1}), so what
    docs/performance.md measures is the sampling itself: the step response stays within 4.06 % of the step of
    T_inner's (RK2 at 1 ms: 0.28 %, errata I1), a lag of about half a sample, with T_inner's 24.9 % overshoot."""
    from vsdrake.scenarios.inner_loop import t_inner_step

    dt, tau = 1e-3, 0.01
    diagram, context, loop, log, q_T, q0 = _stepped_loop(dt, youla_period=dt)
    simulator = make_simulator(diagram, context, resolve_integration("discrete").simulator_config(1e-3))
    simulator.AdvanceTo(0.15)
    q = log.FindLog(context).data().T[:, :6]
    expected = _tustin_youla_step(dt, tau, q_T - q0, len(q))
    np.testing.assert_allclose(q_T - q, expected, rtol=0, atol=1e-9)
    t = np.arange(len(q)) * dt
    response = 1.0 - expected[:, 0] / expected[0, 0]  # the unit step response
    deviation = np.abs(response - t_inner_step(t, tau)).max()
    print(f"\ndiscrete 1 ms: max deviation from T_inner {100 * deviation:.2f} % of the step")
    assert abs(100 * deviation - 4.06) < 0.01
    assert abs(response.max() - (1 + 5 * np.exp(-3))) < 0.002  # T_inner's peak 1 + 5 e^-3 (errata I1)


def test_the_default_integration_agrees_with_the_reference_on_a_short_run():
    """The accuracy-first choice of docs/performance.md on tool-scenario-1's first 0.3 s (it settles at 0.15 s):
    the default setting's final error within 0.01 mm and its settling time within 1 ms of the reference's (RK5,
    accuracy 1e-9), as the table requires of a default."""
    from vsdrake.diagrams.tool_system import ToolScenario
    from vsdrake.scenarios.mimo import run

    default = ToolScenario.__dataclass_fields__["integration"].default
    m = {k: run("tool-scenario-1", duration=0.3, integration=k) for k in (default, "reference")}
    d_final = m[default]["final_position_error_mm"] - m["reference"]["final_position_error_mm"]
    d_settle = m[default]["settling_time_s"] - m["reference"]["settling_time_s"]
    print(f"\n{default} vs reference: final error {d_final:+.2e} mm, settling {d_settle:+.4f} s")
    assert abs(d_final) <= 0.01
    assert abs(d_settle) <= 0.001
