"""``vsdrake run --set`` takes the sweeps' parameter names (option paths such as ``plant_camera_robot_scale.L4``),
resolved by the one function the sweeps use (:func:`vsdrake.config.apply_option_paths`), with the same messages.

Nothing is simulated: every case stops at the validated configuration (``vsdrake run`` configures before it runs).
"""

import pytest

from vsdrake import cli
from vsdrake.config import ConfigError, apply_option_paths, parse_option_path
from vsdrake.scenarios.registry import get_scenario, parse_set
from vsdrake.sweeps.spec import expand, sweep_from_dict


def run_options(argv):
    """``vsdrake run``'s validated config for ``argv`` (what it configures before anything runs)."""
    args = cli.build_parser().parse_args(["run", *argv])
    return get_scenario(args.name).configure(cli.scenario_options(args))


def test_set_takes_a_dotted_name_the_sweeps_take():
    config = run_options(["visual-scenario-1", "--set", "plant_camera_robot_scale.L4=0.6"])
    assert config.plant_camera_robot_scale == {"L4": 0.6}
    assert run_options(["tool-scenario-1", "--set", "plant_tool_robot_scale.L2=0.7"]).plant_tool_robot_scale == {
        "L2": 0.7
    }


def test_set_resolves_a_path_as_the_sweep_does():
    """The same names give the CLI the options a sweep's task gets (a path into the mapping option, an index into
    the list option starting from the scenario's own value)."""
    argv = ["visual-scenario-1", "--set", "plant_camera_robot_scale.L4=0.6", "--set", "d_q_deg[1]=0.5"]
    args = cli.build_parser().parse_args(["run", *argv])
    options = cli.scenario_options(args)
    (task,) = expand(
        sweep_from_dict(
            {
                "scenario": "visual-scenario-1",
                "parameters": {"plant_camera_robot_scale.L4": [0.6], "d_q_deg[1]": [0.5]},
            }
        ),
        "test-version",
    )
    assert options == {"plant_camera_robot_scale": {"L4": 0.6}, "d_q_deg": [0.0, 0.5, 0.0, 0.0, 0.0, 0.0]}
    assert {k: task.kwargs[k] for k in options} == options


def test_a_path_adds_to_the_whole_option_given_beside_it():
    config = run_options(
        ["visual-scenario-1", "--set", "plant_camera_robot_scale={L2: 0.9}", "--set", "plant_camera_robot_scale.L4=0.6"]
    )
    assert config.plant_camera_robot_scale == {"L2": 0.9, "L4": 0.6}


def test_a_path_in_the_python_api_is_resolved_by_configure_too():
    scenario = get_scenario("visual-scenario-1")
    assert scenario.configure({"plant_camera_robot_scale.L2": 0.8}).plant_camera_robot_scale == {"L2": 0.8}
    assert scenario.given({"plant_camera_robot_scale.L2": 0.8}) == {"plant_camera_robot_scale": {"L2": 0.8}}


@pytest.mark.parametrize(
    "item, match",
    [
        # the visual scenario's true robot is the camera robot: the tool robot's lengths are not its options
        (
            "plant_tool_robot_scale.L4=0.6",
            r"visual-scenario-1: unknown option\(s\) \['plant_tool_robot_scale'\] \(in \['plant_tool_robot_scale\.L4'\]\)"
            r"; valid options are \[.*'plant_camera_robot_scale', 'plant_mass_scale'.*\]",
        ),
        (
            "plant_camera_robot_scale.L9=0.6",
            r"visual-scenario-1: unknown length\(s\) \['L9'\]; valid names are \['L1', 'L2', 'L3', 'L4', 'Lt', 'a1'\]",
        ),
        ("d_q_deg[7]=0.5", r"visual-scenario-1: d_q_deg\[7\]: index 7 is out of range for a list of 6"),
        ("zeta.x=1", r"visual-scenario-1: zeta\.x: \.x reaches into a float, not a mapping"),
        ("plant_camera_robot_scale..L4=0.6", r"--set key 'plant_camera_robot_scale\.\.L4' is not option\(\.key"),
        ("9x=1", r"--set key '9x' is not option\(\.key \| \[index\]\)\*, e.g. zeta, plant_tool_robot_scale\.L2"),
    ],
)
def test_a_wrong_dotted_name_is_a_config_error_listing_what_is_valid(item, match):
    with pytest.raises(ConfigError, match=match):
        run_options(["visual-scenario-1", "--set", item])


def test_a_wrong_dotted_name_exits_2_with_the_message(tmp_path, capsys):
    argv = ["run", "visual-scenario-1", "--set", "plant_tool_robot_scale.L4=0.6", "--out", str(tmp_path / "r")]
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unknown option(s) ['plant_tool_robot_scale']" in err and "'plant_camera_robot_scale'" in err
    assert not (tmp_path / "r").exists()  # refused before anything is written


def test_the_shared_parser_and_setter():
    assert parse_option_path("scene.camera.position[2]") == ("scene", ["camera", "position", 2])
    assert parse_set(["plant_camera_robot_scale.L4=0.6"]) == {"plant_camera_robot_scale.L4": 0.6}
    start = {"d_q_deg": [0.0, 0.0]}
    out = apply_option_paths(start, {"d_q_deg[1]": 2.0, "m.a": 1}, lambda root, kw: None, lambda p: p)
    assert out == {"d_q_deg": [0.0, 2.0], "m": {"a": 1}} and start == {"d_q_deg": [0.0, 0.0]}  # a copy
