"""The sweep file: typed loading, validation messages, expansion, seeds, task keys (no Dask)."""

import math

import numpy as np
import pytest
import yaml

from vsdrake.sweeps.spec import SweepError, expand, load_sweep, parse_path, sweep_from_dict, task_hash

VERSION = "test-version"


def tool_sweep(**kw):
    data = {"scenario": "tool-scenario-1", "base": {"duration": 0.3}}
    data.update(kw)
    return sweep_from_dict(data)


def test_grid_list_and_times_expand_as_a_product():
    sweep = tool_sweep(
        parameters={
            "plant_tool_robot_scale.L2": {"grid": {"start": 0.5, "stop": 1.3, "num": 9}},
            "zeta": [1.0, 1.5],
            "d_q_deg": {"grid": {"start": 0, "stop": 2, "step": 0.5}, "times": [0.1, 0.5, 0.2, 0.3, -0.1, 0.3]},
        }
    )
    dut = expand(sweep, VERSION)
    assert len(dut) == 9 * 2 * 5
    scales = sorted({t.params["plant_tool_robot_scale.L2"] for t in dut})
    assert scales == [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]  # rounded: no 0.6000000000000001
    t = next(t for t in dut if t.params == {"plant_tool_robot_scale.L2": 0.7, "zeta": 1.0, "d_q_deg": 1.5})
    assert t.kwargs["plant_tool_robot_scale"] == {"L2": 0.7}
    assert t.kwargs["d_q_deg"] == [0.15, 0.75, 0.3, 0.45, -0.15, 0.45]  # x * times, the column holds x
    assert t.kwargs["duration"] == 0.3 and t.kwargs["zeta"] == 1.0
    assert len({t.key for t in dut}) == len(dut)


def test_zip_pairs_axes_and_rejects_unequal_lengths():
    dut = expand(tool_sweep(combine="zip", parameters={"zeta": [1.0, 1.5, 2.0], "omega_n": [5, 10, 20]}), VERSION)
    assert [(t.params["zeta"], t.params["omega_n"]) for t in dut] == [(1.0, 5.0), (1.5, 10.0), (2.0, 20.0)]
    with pytest.raises(SweepError, match=r"combine: zip needs equally long axes; got \{'zeta': 3, 'omega_n': 2\}"):
        expand(tool_sweep(combine="zip", parameters={"zeta": [1.0, 1.5, 2.0], "omega_n": [5, 10]}), VERSION)


def test_nested_and_indexed_parameters_start_from_the_scenario_defaults():
    sweep = sweep_from_dict(
        {"scenario": "tool-scenario-2", "parameters": {"d_q_deg[1]": [2.0], "scene.camera.position[2]": [1.4]}}
    )
    (dut,) = expand(sweep, VERSION)
    assert dut.kwargs["d_q_deg"] == [0.0, 2.0, 0.0, 0.0, 0.0, 0.0]  # tool-scenario-2's own default is zero
    assert dut.kwargs["scene"]["camera"] == {"position": [1.6, 0.0, 1.4], "look_at": [2.87, 0.0, 0.05]}


def test_random_parameters_are_seeded_by_name_and_sample_not_by_order():
    spec = {
        "plant_tool_robot_scale.L2": {"grid": {"start": 0.9, "stop": 1.1, "num": 3}},
        "plant_tool_robot_scale.L4": {"normal": {"mean": 1.0, "std": 0.05, "low": 0.9, "high": 1.1}},
    }
    a = expand(tool_sweep(seed=3, samples=4, parameters=spec), VERSION)
    b = expand(tool_sweep(seed=3, samples=4, parameters=dict(reversed(list(spec.items())))), VERSION)
    c = expand(tool_sweep(seed=4, samples=4, parameters=spec), VERSION)
    draws = lambda tasks: sorted(
        (t.params["plant_tool_robot_scale.L2"], t.sample, t.params["plant_tool_robot_scale.L4"]) for t in tasks
    )
    assert draws(a) == draws(b)  # the order parameters are listed in does not matter
    assert draws(a) != draws(c)  # the sweep seed does
    l4 = np.array([d[2] for d in draws(a)])
    assert np.all((l4 >= 0.9) & (l4 <= 1.1)) and len(set(l4)) == 4  # common random numbers: 4 draws, reused per L2
    independent = expand(tool_sweep(seed=3, samples=4, common_random_numbers=False, parameters=spec), VERSION)
    assert len({t.params["plant_tool_robot_scale.L4"] for t in independent}) == 12
    # more samples keep the first ones (a resumed, enlarged study reuses finished tasks)
    more = expand(tool_sweep(seed=3, samples=6, parameters=spec), VERSION)
    assert {t.key for t in a} < {t.key for t in more}


def test_scenario_seed_is_derived_per_sample_and_recorded():
    sweep = sweep_from_dict(
        {
            "scenario": "camera-search",
            "seed": 11,
            "samples": 3,
            "base": {"field": "random"},
            "parameters": {"k_est": [1, 5]},
        }
    )
    dut = expand(sweep, VERSION)
    assert len(dut) == 6
    by_sample = {}
    for t in dut:
        assert t.kwargs["seed"] == t.seed and 0 <= t.seed < 2**31
        by_sample.setdefault(t.sample, set()).add(t.seed)
    assert all(len(s) == 1 for s in by_sample.values())  # the same field for every k_est (common random numbers)
    assert len({next(iter(s)) for s in by_sample.values()}) == 3
    explicit = expand(sweep_from_dict({"scenario": "camera-search", "parameters": {"seed": [0, 1, 2]}}), VERSION)
    assert sorted(t.seed for t in explicit) == [0, 1, 2]


def test_task_key_covers_parameters_metrics_and_code_version():
    kwargs = {"zeta": 1.5, "duration": 0.3}
    key = task_hash("tool-scenario-1", kwargs, ["stable"], "v1")
    assert key == task_hash("tool-scenario-1", {"duration": 0.3, "zeta": 1.5}, ["stable"], "v1")
    assert len(key) == 24
    assert key != task_hash("tool-scenario-1", {"zeta": 1.5000001, "duration": 0.3}, ["stable"], "v1")
    assert key != task_hash("tool-scenario-1", kwargs, ["stable", "overshoot_pct"], "v1")
    assert key != task_hash("tool-scenario-1", kwargs, ["stable"], "v2")
    a = expand(tool_sweep(parameters={"zeta": [1, 2]}), VERSION)
    b = expand(tool_sweep(parameters={"zeta": [1.0, 2.0]}), VERSION)
    assert [t.key for t in a] == [t.key for t in b]  # typed first: 1 and 1.0 are one zeta


def test_studies_pool_their_tasks_and_share_identical_runs():
    sweep = sweep_from_dict(
        {
            "scenario": "camera-search",
            "base": {"k_est": 5.0, "k_sd": 50.0},
            "studies": [
                {"name": "K_est", "parameters": {"k_est": [1, 5]}},
                {"name": "K_sd", "parameters": {"k_sd": [50, 10]}},
            ],
        }
    )
    dut = expand(sweep, VERSION)
    assert len(dut) == 3  # k_est = 5 with k_sd = 50 is one run of both studies
    shared = [t for t in dut if len(t.studies) == 2]
    assert len(shared) == 1 and shared[0].kwargs["k_est"] == 5.0 and shared[0].kwargs["k_sd"] == 50.0
    assert len(expand(sweep, VERSION, studies=["K_sd"])) == 2
    with pytest.raises(SweepError, match=r"unknown study name\(s\) \['nope'\]; the sweep has \['K_est', 'K_sd'\]"):
        expand(sweep, VERSION, studies=["nope"])


def test_grid_points():
    from vsdrake.sweeps.spec import GridSpec

    assert GridSpec(0.5, 1.3, step=0.1).points() == [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]
    assert GridSpec(1.0, 100.0, num=3, log=True).points() == [1.0, 10.0, 100.0]
    assert GridSpec(2.0, 2.0, num=1).points() == [2.0]
    assert GridSpec(1.0, 0.0, step=-0.5).points() == [1.0, 0.5, 0.0]


@pytest.mark.parametrize(
    "data, match",
    [
        (
            {"scenario": "tool-scenario-1", "bogus": 1},
            r"unknown key\(s\) \['bogus'\]; valid keys are \['base', 'combine', 'common_random_numbers', 'description', "
            r"'metrics', 'name', 'parameters', 'report', 'retries', 'samples', 'scenario', 'seed', 'studies', 'task_timeout_s'\]",
        ),
        ({"base": {}}, r"scenario: required key is missing"),
        ({"scenario": "nope"}, r"scenario 'nope' cannot be swept; sweepable scenarios are \['camera-search', "),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": {"grid": {"start": 1, "stop": 2}}}},
            r"parameters\.zeta\.grid: give exactly one of num and step",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": {"grid": {"start": 1, "stop": 2, "num": 0}}}},
            r"parameters\.zeta\.grid: empty grid: num must be >= 1; got 0",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": {"grid": {"start": 1, "stop": 0, "step": 0.1}}}},
            r"parameters\.zeta\.grid: empty grid: no step of 0\.1 leads from 1\.0 to 0\.0",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": []}},
            r"parameters\.zeta: empty grid: values is an empty list",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": {"values": [1], "uniform": [0, 1]}}},
            r"parameters\.zeta: give exactly one of \['values', 'grid', 'uniform', 'loguniform', 'normal', 'choice'\]; "
            r"got \['values', 'uniform'\]",
        ),
        (
            {
                "scenario": "tool-scenario-1",
                "parameters": {"zeta": {"grid": {"start": 1, "stop": 2, "num": 2, "stpe": 1}}},
            },
            r"parameters\.zeta\.grid: unknown key\(s\) \['stpe'\]; valid keys are \['log', 'num', 'start', 'step', 'stop'\]",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": {"uniform": [2, 1]}}},
            r"parameters\.zeta: uniform needs low < high; got \[2\.0, 1\.0\]",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": [1]}, "studies": [{"name": "a"}]},
            r"give parameters or studies, not both",
        ),
        ({"scenario": "tool-scenario-1", "metrics": []}, r"metrics is an empty list"),
        ({"scenario": "tool-scenario-1", "samples": "many"}, r"samples: expected an integer, got str 'many'"),
        (
            {"scenario": "tool-scenario-1", "report": {"curves": [{"x": "zeta"}]}},
            r"report\.curves\[0\]\.y: required key",
        ),
    ],
)
def test_invalid_sweep_files_name_the_key_and_the_valid_names(data, match):
    with pytest.raises(SweepError, match=match):
        sweep_from_dict(data)


@pytest.mark.parametrize(
    "parameters, match",
    [
        (
            {"plant_tool_robot_scale.L9": [1.0]},
            r"unknown length\(s\) \['L9'\]; valid names are \['L1', 'L2', 'L3', 'L4', 'Lt', 'a1'\]",
        ),
        ({"zeta": ["fast"]}, r"point \{\"zeta\":\"fast\"\}: zeta: expected a number, got str 'fast'"),
        ({"d_q_deg[7]": [1.0]}, r"d_q_deg\[7\]: index 7 is out of range for a list of 6"),
        ({"d_q_deg": [[1.0, 2.0]]}, r"d_q_deg must be 6 finite angles"),
        (
            {"scene.camera.positio": [[1, 2, 3]]},
            r"scene\.camera: unknown key\(s\) \['positio'\]; valid keys are "
            r"\['look_at', 'position'\]",
        ),
        ({"features": ["drawn"]}, r"features must be one of \['model', 'rendered'\]; got 'drawn'"),
        ({"zeta..x": [1]}, r"parameter name 'zeta\.\.x' is not option\(\.key \| \[index\]\)\*"),
    ],
)
def test_unknown_or_invalid_parameters_are_rejected_at_load_time(parameters, match):
    with pytest.raises(SweepError, match=match):
        expand(tool_sweep(parameters=parameters), VERSION)


def test_an_unknown_parameter_lists_the_scenario_s_options():
    import dataclasses
    import re

    from vsdrake.diagrams.tool_system import ToolScenario

    extra = {"features", "scene_file", "start_offset_deg", "start_pose", "start_deg", "bolt"}
    valid = sorted({f.name for f in dataclasses.fields(ToolScenario)} - {"q_start_deg"} | extra)
    with pytest.raises(
        SweepError,
        match=re.escape(f"parameters: unknown parameter(s) ['zetaa'] for tool-scenario-1; valid names are {valid}"),
    ):
        expand(tool_sweep(parameters={"zetaa": [1.0]}), VERSION)


def test_samples_of_a_deterministic_run_are_rejected():
    with pytest.raises(SweepError, match=r"samples = 3 would repeat one deterministic run per point"):
        expand(tool_sweep(samples=3, parameters={"zeta": [1.0]}), VERSION)


def test_load_sweep_file_errors(tmp_path):
    with pytest.raises(SweepError, match=r"no such file"):
        load_sweep(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: [unclosed\n")
    with pytest.raises(SweepError, match=r"bad\.yaml: not valid YAML"):
        load_sweep(bad)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(SweepError, match=r"a sweep file is a mapping; got list"):
        load_sweep(listy)
    good = tmp_path / "my-sweep.yaml"
    good.write_text(yaml.safe_dump({"scenario": "camera-search", "parameters": {"k_est": [1, 2]}}))
    assert load_sweep(good).name == "my-sweep"


def test_parse_path():
    assert parse_path("zeta") == ("zeta", [])
    assert parse_path("scene.camera.position[2]") == ("scene", ["camera", "position", 2])
    assert parse_path("plant_tool_robot_scale.L2") == ("plant_tool_robot_scale", ["L2"])


def test_python_function_targets_use_the_signature(tmp_path):
    sweep = sweep_from_dict(
        {
            "scenario": "python:vsdrake_sweep_fixtures:quadratic",
            "parameters": {"x": {"grid": {"start": -1, "stop": 1, "num": 3}}},
            "samples": 2,
        }
    )
    dut = expand(sweep, VERSION)
    assert len(dut) == 6 and all(t.kwargs["seed"] == t.seed for t in dut)
    with pytest.raises(
        SweepError,
        match=r"unknown parameter\(s\) \['y'\] for python:vsdrake_sweep_fixtures:"
        r"quadratic; valid names are \['fail_above', 'seed', 'sleep_s', 'x'\]",
    ):
        expand(
            sweep_from_dict({"scenario": "python:vsdrake_sweep_fixtures:quadratic", "parameters": {"y": [1]}}), VERSION
        )
    with pytest.raises(SweepError, match=r"expected python:package\.module:function"):
        sweep_from_dict({"scenario": "python:vsdrake_sweep_fixtures:nope"})
    assert math.isfinite(dut[0].kwargs["x"])
