"""One task, in this process: the row of a real run, of a modelling failure, of a missing metric."""

import pytest

from vsdrake.sweeps.spec import expand, sweep_from_dict
from vsdrake.sweeps.targets import get_target
from vsdrake.sweeps.task import CodeVersionMismatch, flatten_scalars, run_task, select_metrics


def payloads(data):
    tasks = expand(sweep_from_dict(data))
    return [t.payload(get_target(t.scenario).code_version()) for t in tasks]


def test_tool_run_row_matches_a_direct_scenario_run():
    from vsdrake.scenarios import mimo

    (payload,) = payloads(
        {
            "scenario": "tool-scenario-1",
            "base": {"duration": 0.1},
            "parameters": {"plant_tool_robot_scale.L2": [0.8]},
            "metrics": ["steady_state_error_x_pct", "per_axis.x.step_m", "final_position_error_xyz_mm[2]", "stable"],
        }
    )
    dut = run_task(payload)
    assert dut["status"] == "ok" and dut["error_type"] is None
    assert dut["param.plant_tool_robot_scale.L2"] == 0.8
    direct = mimo.run("tool-scenario-1", duration=0.1, plant_tool_robot_scale={"L2": 0.8})
    # the same numbers, bit for bit: the task maps its parameters onto run()'s keywords
    assert dut["metric.steady_state_error_x_pct"] == direct["steady_state_error_x_pct"]
    assert dut["metric.per_axis.x.step_m"] == direct["per_axis"]["x"]["step_m"]
    assert dut["metric.final_position_error_xyz_mm[2]"] == direct["final_position_error_xyz_mm"][2]
    assert dut["metric.stable"] is True
    assert dut["wall_time_s"] > 0 and ":" in dut["worker"]


def test_unreachable_camera_pose_is_a_failure_row_with_its_message():
    (payload,) = payloads(
        {
            "scenario": "visual-scenario-1",
            "base": {"duration": 0.1},
            "parameters": {"scene.camera.position": [[0.2, 0.0, 3.6]]},
        }
    )
    dut = run_task(payload)
    assert dut["status"] == "failed"
    assert dut["error_type"] == "UnreachablePoseError"
    assert "outside the workspace" in dut["error_message"] and "maximum reach 1.8758 m" in dut["error_message"]
    assert "Traceback" in dut["error_traceback"]
    assert dut["param.scene.camera.position"] == [0.2, 0.0, 3.6]
    assert not any(k.startswith("metric.") for k in dut)


def test_python_target_raises_into_a_failure_row_and_keeps_nested_metrics():
    ok, bad = payloads(
        {
            "scenario": "python:vsdrake_sweep_fixtures:quadratic",
            "base": {"fail_above": 1.5},
            "parameters": {"x": [1.0, 2.0]},
            "metrics": ["y", "nested.abs_x", "series[1]", "ok"],
        }
    )
    row = run_task(ok)
    assert row["status"] == "ok" and row["metric.nested.abs_x"] == 1.0 and row["metric.series[1]"] == 2.0
    row = run_task(bad)
    assert row["status"] == "failed" and row["error_type"] == "ArithmeticError"
    assert row["error_message"] == "diverged: x = 2.0 > 1.5"


def test_missing_metric_lists_the_available_ones():
    (payload,) = payloads(
        {"scenario": "python:vsdrake_sweep_fixtures:quadratic", "parameters": {"x": [1.0]}, "metrics": ["why"]}
    )
    row = run_task(payload)
    assert row["error_type"] == "MissingMetricError"
    assert row["error_message"] == (
        "metric 'why' is not in the results; scalar metrics are ['nested.abs_x', 'noise', 'ok', 'y']"
    )
    with pytest.raises(KeyError, match=r"metric 'series' is a list, not a scalar; pick an element with series\[i\]"):
        select_metrics({"series": [1, 2]}, ["series"])


def test_all_scalar_metrics_are_kept_by_default():
    assert flatten_scalars({"a": 1, "b": {"c": 2.0, "d": [1, 2], "e": {"f": None}}, "g": "x"}) == {
        "a": 1,
        "b.c": 2.0,
        "b.e.f": None,
        "g": "x",
    }


def test_a_worker_with_other_code_refuses_the_task():
    (payload,) = payloads({"scenario": "python:vsdrake_sweep_fixtures:quadratic", "parameters": {"x": [1.0]}})
    payload["code_version"] = "0.0.0+000000000000"
    with pytest.raises(CodeVersionMismatch, match=r"runs vsdrake code version .* the client 0\.0\.0\+000000000000"):
        run_task(payload)


def test_a_siso_case_is_sweepable_and_its_row_matches_a_direct_run():
    """Every registered scenario is a sweep target; a SISO case's options are its config's fields."""
    from vsdrake.scenarios import siso
    from vsdrake.scenarios.registry import get_scenario

    tasks = payloads(
        {
            "scenario": "siso-visual-case1",
            "base": {"zetas": [1.0], "methods": ["fl"], "duration": 0.3},
            "parameters": {"phi_deg": [10.0, 30.0]},
            "metrics": ["settling_time_s", "stable", "runs.fl.1.overshoot_pct"],
        }
    )
    assert [t["kwargs"]["phi_deg"] for t in tasks] == [10.0, 30.0]
    dut = run_task(tasks[1])
    assert dut["status"] == "ok", dut
    direct = siso.run("siso-visual-case1", zetas=[1.0], method="fl", duration=0.3)
    assert direct["config"]["phi_deg"] == 20.0  # the case's own phi; the sweep's row has 30 deg
    config = siso.scenario_config("siso-visual-case1", phi_deg=30.0, zetas=[1.0], methods=["fl"], duration=0.3)
    direct30 = get_scenario("siso-visual-case1").run(config).metrics
    assert dut["metric.settling_time_s"] == direct30["settling_time_s"]
    assert dut["metric.runs.fl.1.overshoot_pct"] == direct30["runs"]["fl"]["1"]["overshoot_pct"]
    with pytest.raises(Exception, match=r"unknown parameter\(s\) \['phi'\] for siso-visual-case1"):
        payloads({"scenario": "siso-visual-case1", "parameters": {"phi": [10.0]}})


def test_metric_names_reach_keys_with_digits_and_dots():
    """A SISO family's runs are keyed by zeta ("1", "0.5"): the names flatten_scalars lists all resolve."""
    metrics = {"runs": {"fl": {"0.5": {"overshoot_pct": 3.0}, "1": {"overshoot_pct": 1.0}}}, "x": [1.0, 2.0]}
    assert sorted(flatten_scalars(metrics)) == ["runs.fl.0.5.overshoot_pct", "runs.fl.1.overshoot_pct"]
    picked = select_metrics(metrics, ["runs.fl.0.5.overshoot_pct", "runs.fl.1.overshoot_pct", "x[1]"])
    assert picked == {"runs.fl.0.5.overshoot_pct": 3.0, "runs.fl.1.overshoot_pct": 1.0, "x[1]": 2.0}
