"""A built diagram run again with another true plant (vsdrake.diagrams.reuse) is the fresh build, bit for bit.

The reference is an independent computation: the same scenario built afresh (``simulate_tool`` /
``simulate_visual``). Every numeric parameter of the true plant's context and every logged sample must be
equal (no tolerance), and the parameter changes must matter (the runs differ from each other).
"""

import inspect

import numpy as np
import pytest

from vsdrake.diagrams.reuse import BuiltSystems, structure_key
from vsdrake.diagrams.tool_system import build_tool_system, simulate_tool
from vsdrake.diagrams.visual_system import simulate_visual
from vsdrake.kinematics import IRB4600
from vsdrake.scenarios import mimo
from vsdrake.scenarios.mimo import tool_scenario, visual_scenario
from vsdrake.scenarios.registry import get_scenario
from vsdrake.sweeps import targets

DURATION = 0.1  # s: 50 controller updates, enough for a different true plant to move the logged series

TOOL_PLANTS = [
    {"plant_tool_robot_scale": {"L2": 0.9}},  # the first run builds
    {"plant_tool_robot_scale": {"L2": 1.2, "L4": 0.6}},
    {"plant_mass_scale": 1.4, "plant_rotor_inertia_scale": 0.5},
]
VISUAL_PLANTS = [
    {"plant_camera_robot_scale": {"L4": 0.8}},
    {"plant_camera_robot_scale": {"L2": 1.1}, "plant_mass_scale": 0.7},
]


def _plant_parameters(system, context) -> list:
    plant_context = system.plant.GetMyContextFromRoot(context)
    return [
        plant_context.get_numeric_parameter(i).get_value().copy()
        for i in range(plant_context.num_numeric_parameter_groups())
    ]


def _assert_same_run(fresh, reused):
    (dut_a, series_a, _), (dut_b, series_b, _) = fresh, reused
    assert series_a.keys() == series_b.keys()
    for name in series_a:
        assert np.array_equal(series_a[name], series_b[name], equal_nan=True), name
    assert dut_b.plant_tool_params == dut_a.plant_tool_params if hasattr(dut_a, "plant_tool_params") else True


def _check(simulate_fresh, simulate_reused, scenarios):
    runs = []
    for scenario in scenarios:
        fresh = simulate_fresh(scenario)
        reused = simulate_reused(scenario)
        _assert_same_run(fresh, reused)
        runs.append(fresh[1])
    # the true plant matters: every run's trajectory differs from the others'
    finals = [r[next(k for k in r if k.endswith("robot.state"))][-1] for r in runs]
    for i in range(len(finals)):
        for j in range(i):
            assert not np.array_equal(finals[i], finals[j])


def test_tool_runs_equal_fresh_builds():
    systems = BuiltSystems()
    # the last one also simulates for another time (duration is not part of the build)
    scenarios = [
        tool_scenario("tool-scenario-1", duration=DURATION if i < len(TOOL_PLANTS) - 1 else 0.6 * DURATION, **p)
        for i, p in enumerate(TOOL_PLANTS)
    ]
    _check(lambda s: simulate_tool(s), lambda s: systems.simulate_tool(s), scenarios)
    assert (systems.builds, systems.reuses) == (1, len(TOOL_PLANTS) - 1)


def test_limited_runs_log_the_peak_voltage_and_equal_fresh_builds():
    """With actuator limits a run also logs the drives' peak voltage; the reused root must log it too (it logged
    only the ideal outputs, and a limited sweep task failed with "root logs other outputs")."""
    systems = BuiltSystems()
    scenarios = [
        tool_scenario("tool-scenario-1", duration=0.2 * DURATION, limits="irb4600", **p) for p in TOOL_PLANTS[:2]
    ]
    _check(lambda s: simulate_tool(s), lambda s: systems.simulate_tool(s), scenarios)
    assert (systems.builds, systems.reuses) == (1, 1)
    assert "peak_voltage" in systems.simulate_tool(scenarios[0])[1]


def test_visual_runs_equal_fresh_builds():
    systems = BuiltSystems()
    scenarios = [visual_scenario("visual-scenario-1", duration=DURATION, **p) for p in VISUAL_PLANTS]
    _check(lambda s: simulate_visual(s), lambda s: systems.simulate_visual(s), scenarios)
    assert (systems.builds, systems.reuses) == (1, len(VISUAL_PLANTS) - 1)


def test_every_plant_parameter_equals_the_fresh_builds():
    """The context parameters written into the reused diagram are the fresh build's, all of them."""
    systems = BuiltSystems()
    first = tool_scenario("tool-scenario-1", duration=DURATION, plant_tool_robot_scale={"L2": 0.7})
    other = tool_scenario(
        "tool-scenario-1", duration=DURATION, plant_tool_robot_scale={"L4": 1.3, "Lt": 1.1}, plant_mass_scale=0.8
    )
    systems.simulate_tool(first)
    (entry,) = systems._systems.values()
    reused_context = entry.root.diagram.CreateDefaultContext()
    systems._prepare(entry.system, other, IRB4600, other.plant_tool_params)(reused_context)
    fresh = build_tool_system(other)
    fresh_context = fresh.diagram.CreateDefaultContext()
    a = _plant_parameters(entry.system, reused_context)
    b = _plant_parameters(fresh, fresh_context)
    assert len(a) == len(b) > 0
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))
    # and the diagram's own default context still holds the first build's plant (a run writes its own context)
    first_params = _plant_parameters(entry.system, entry.root.diagram.CreateDefaultContext())
    assert not all(np.array_equal(x, y, equal_nan=True) for x, y in zip(first_params, b))


def test_what_is_not_a_plant_parameter_builds_again():
    a = tool_scenario("tool-scenario-1", duration=DURATION)
    assert structure_key(a, "model") == structure_key(
        tool_scenario("tool-scenario-1", duration=DURATION, plant_tool_robot_scale={"L2": 0.5}), "model"
    )
    assert structure_key(a, "model") == structure_key(tool_scenario("tool-scenario-1", duration=1.0), "model")
    for change in ({"zeta": 2.0}, {"tau_in": 0.02}, {"d_q_deg": [0.0] * 6}):
        assert structure_key(tool_scenario("tool-scenario-1", duration=DURATION, **change), "model") != structure_key(
            a, "model"
        )
    assert structure_key(a, "model") != structure_key(a, "rendered")


def test_the_sweep_worker_reuses_and_can_be_told_not_to(monkeypatch):
    target = targets.get_target("tool-scenario-1")
    systems = BuiltSystems()
    monkeypatch.setattr(mimo, "BUILT_SYSTEMS", systems)
    monkeypatch.delenv(targets.REUSE_ENV, raising=False)
    kw = {"duration": DURATION, "features": "model"}
    a = target.run({**kw, "plant_tool_robot_scale": {"L2": 0.8}})
    b = target.run({**kw, "plant_tool_robot_scale": {"L2": 1.1}})
    assert (systems.builds, systems.reuses) == (1, 1)
    monkeypatch.setenv(targets.REUSE_ENV, "0")
    assert not targets.reuse_built_diagrams()
    fresh = target.run({**kw, "plant_tool_robot_scale": {"L2": 1.1}})
    assert (systems.builds, systems.reuses) == (1, 1)
    timing = {"real_time_factor", "wall_time_s"}
    assert {k: v for k, v in b.items() if k not in timing} == {k: v for k, v in fresh.items() if k not in timing}
    assert a["final_position_error_mm"] != b["final_position_error_mm"]


@pytest.mark.parametrize("name", ["tool-scenario-1", "visual-scenario-1"])
def test_the_scenarios_take_the_built_systems(name):
    assert "reuse" in inspect.signature(get_scenario(name).run).parameters


def test_a_second_thread_builds_afresh():
    """While one run holds the built system (its true map points at that run's model), another gets a fresh build."""
    systems = BuiltSystems()
    scenario = tool_scenario("tool-scenario-1", duration=0.01)
    systems.simulate_tool(scenario)
    with systems._lock:
        systems.simulate_tool(scenario)
    assert (systems.builds, systems.reuses) == (1, 0)
