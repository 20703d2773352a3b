"""Issue 14's run/view/API findings, one regression test each (named after the case), and the option bounds.

Each case is the probe's input; the test asserts the specific vsdrake error and what its message names.
"""

import math
import socket
from pathlib import Path

import numpy as np
import pytest
from input_helpers import BOMB, run_options

from vsdrake import cli
from vsdrake.bounds import OPTION_BOUNDS
from vsdrake.config import MAX_YAML_BYTES, ConfigError, OutOfBoundsError, parse_yaml, read_yaml_file
from vsdrake.errors import InvalidArgumentError, VsdrakeError
from vsdrake.kinematics.dh import forward_kinematics
from vsdrake.kinematics.ik import InvalidPoseError, ik_branches, inverse_kinematics
from vsdrake.models.scene import load_scene
from vsdrake.scenarios.registry import MAX_SET_CHARS, catalog, get_scenario, parse_set
from vsdrake.sweeps.spec import SweepError, load_sweep

MIMO = [n for n, e in catalog().items() if e["kind"] in ("tool", "visual")]


# -- 9: --set reaches the dataclasses converted -------------------------------------------------------
@pytest.mark.parametrize("name", MIMO)
def test_set_duration_is_converted_for_every_mimo_scenario(name):
    assert run_options([name, "--set", "duration=0.2"]).duration == 0.2


def test_set_yaml_1_2_float_is_a_number():
    assert parse_set(["zeta=1e-9", "omega_n=2E+1"]) == {"zeta": 1e-9, "omega_n": 20.0}
    assert run_options(["tool-scenario-1", "--set", "tau_in=1e-2"]).tau_in == 0.01


def test_set_unbalanced_bracket_names_the_key():
    with pytest.raises(ConfigError, match=r"--set zeta: not valid YAML: .*expected ',' or '\]'.*\(line 1, column 3\)"):
        parse_set(["zeta=[1"])


def test_set_scene_scalar_names_the_key():
    with pytest.raises(ConfigError, match=r"tool-scenario-1\.scene: .*expected a mapping for Scene, got int 1"):
        run_options(["tool-scenario-1", "--set", "scene=1"])


def test_set_word_for_a_number_names_the_key():
    with pytest.raises(ConfigError, match=r"tool-scenario-1\.zeta: expected a number, got str 'abc'"):
        run_options(["tool-scenario-1", "--set", "zeta=abc"])


def test_set_huge_zeta_is_refused_by_its_bound():
    with pytest.raises(OutOfBoundsError, match=r"tool-scenario-1\.zeta must be in \(0, 100\] .*got 1e\+300"):
        run_options(["tool-scenario-1", "--set", "zeta=1.0e+300"])


# -- 10: upper bounds ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "item, match",
    [
        ("controller_period=1.0e-9", r"controller_period must be in \[1e-05, 0\.1\] s"),
        ("camera_fps=1e6", r"camera_fps must be in \(0, 1000\] fps"),
        ("duration=1e5", r"duration must be in \(0, 3600\] s"),
    ],
)
def test_controller_period_fps_and_duration_are_bounded(item, match):
    with pytest.raises(OutOfBoundsError, match=match):
        run_options(["tool-scenario-1", "--set", item])


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--fps", "1e9"], r"--fps must be in \(0, 240\]"),
        (["--duration", "100", "--fps", "240"], r"24000 frames, more than the 20000"),
        (["--port", "99999"], r"--port must be an unprivileged TCP port in \[1024, 65535\]; got 99999"),
        (["--port", "80"], r"--port must be an unprivileged TCP port .*got 80"),
    ],
)
def test_view_fps_duration_and_port_are_bounded(argv, match, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["view", *argv])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("vsdrake view: error: ") and len(err.splitlines()) == 1
    import re

    assert re.search(match, err)


def test_view_port_in_use_is_named():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(InvalidArgumentError, match=rf"--port {port}: Meshcat cannot serve there"):
            cli.run_view(port=port, duration=0.1)


def _with_option(name):
    """A registered scenario with option ``name``, and its default value there (a list option: its length)."""
    for n in catalog():
        scenario = get_scenario(n)
        if name in scenario.options():
            default = getattr(scenario.configure(), name)
            hint = str(scenario.options()[name])
            length = (
                len(default) if isinstance(default, (list, tuple)) else (6 if "list" in hint or "tuple" in hint else 0)
            )
            return scenario, default, length
    raise AssertionError(f"no scenario has the bounded option {name!r}")


@pytest.mark.parametrize("name", sorted(OPTION_BOUNDS))
def test_every_bound_refuses_values_past_it(name):
    """Each bounded option, in a scenario that has it: a value past either end is refused with a vsdrake error
    (the bound's own, naming the bound and its reason, unless the config's more specific check comes first)."""
    scenario, _, length = _with_option(name)
    bound = OPTION_BOUNDS[name]
    below = bound.low - (abs(bound.low) or 1.0) if bound.closed_low else bound.low
    for x in (bound.high * 2 + 1, below):
        x = int(x) if isinstance(bound.high, int) else float(x)
        with pytest.raises(VsdrakeError) as e:
            scenario.configure({name: [x] * length if length else x})
        if isinstance(e.value, OutOfBoundsError):
            assert f"{name} must be in {bound.text()} ({bound.why})" in str(e.value)


def test_every_default_and_shipped_value_is_within_its_bound():
    for n in catalog():
        scenario = get_scenario(n)
        config = scenario.configure()
        for name in set(scenario.options()) & set(OPTION_BOUNDS):
            value = getattr(config, name)
            assert value is None or all(
                OPTION_BOUNDS[name].holds(x) for x in np.ravel(np.asarray(value, dtype=float))
            ), (n, name, value)


# -- 11: the API -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bottom", [[math.nan] * 4, [1, 2, 3, 4], [0, 0, 0, 2], [1e-3, 0, 0, 1]])
@pytest.mark.parametrize("solver", [inverse_kinematics, ik_branches])
def test_ik_refuses_a_pose_whose_bottom_row_is_not_0001(bottom, solver):
    X = forward_kinematics(np.full(6, 0.3))
    X[3] = bottom
    with pytest.raises(InvalidPoseError, match="non-finite|bottom row must be \\[0, 0, 0, 1\\]"):
        solver(X)
    X[3] = [0, 0, 0, 1 + 1e-12]  # rounding is not a malformed pose
    solver(X)


# -- 12: conflicting options -------------------------------------------------------------------------------
def test_set_features_and_features_flag_conflict_is_refused():
    for argv in (
        ["--set", "features=rendered", "--features", "model"],
        ["--features", "model", "--set", "features=rendered"],
    ):
        with pytest.raises(ConfigError, match="conflicting options: --features model and --set features=rendered"):
            run_options(["tool-scenario-1", *argv])


def test_same_set_key_twice_must_agree():
    with pytest.raises(ConfigError, match=r"conflicting options: --set features='rendered' and --set features='model'"):
        run_options(["tool-scenario-1", "--set", "features=rendered", "--set", "features=model"])
    assert run_options(["tool-scenario-1", "--set", "zeta=2", "--set", "zeta=2.0"]).zeta == 2.0


def test_scenario_file_replaced_by_a_flag_is_said(tmp_path, capsys):
    path = tmp_path / "s.yaml"
    path.write_text("features: rendered\nzeta: 2.0\n")
    config = run_options(["tool-scenario-1", "--scenario-file", str(path), "--features", "model"])
    assert config.features == "model" and config.zeta == 2.0
    assert "features='model' from the command line replaces --scenario-file's features: 'rendered'" in (
        capsys.readouterr().err
    )


# -- 13: vague errors ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "data, match",
    [
        (b"\xff\xfe\x00b\x00a\x00d", "not UTF-8 text"),
        (b"features: model\n\x00\x01\x02", "binary data"),
        (b"zeta: \xe9\n", "not UTF-8 text"),
    ],
)
def test_binary_or_non_utf8_yaml_names_the_file(tmp_path, data, match):
    path = tmp_path / "bad.yaml"
    path.write_bytes(data)
    for load in (
        lambda: load_scene(path),
        lambda: load_sweep(path),
        lambda: run_options(["tool-scenario-1", "--scenario-file", str(path)]),
    ):
        with pytest.raises(ConfigError, match=rf"{path}: {match}"):
            load()


def test_infinite_length_names_the_option():
    with pytest.raises(ConfigError, match=r"siso-tool-case2\.L_VT: expected a finite number, got inf"):
        run_options(["siso-tool-case2", "--set", "L_VT=.inf"])


# -- 5: alias bombs and sizes ----------------------------------------------------------------------------------
def test_alias_bomb_in_a_sweep_file_is_refused(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(f"scenario: camera-search\n{BOMB}\n")
    with pytest.raises(SweepError, match=rf"{path}: the YAML document expands to more than 100000 nodes"):
        load_sweep(path)


def test_alias_bomb_in_set_is_refused_with_a_short_message():
    with pytest.raises(ConfigError, match="expands to more than 100000 nodes") as e:
        parse_set(["scene={" + BOMB.replace("\n", ", ").replace(": &", ": &") + "}"])
    assert len(str(e.value)) < 300


def test_alias_bomb_in_a_scene_file_is_refused(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text(BOMB + "\n")
    with pytest.raises(ConfigError, match="expands to more than 100000 nodes"):
        load_scene(path)


def test_recursive_alias_is_refused():
    with pytest.raises(ConfigError, match="refers to its own anchor"):
        parse_yaml("a: &a [1, *a]")


def test_small_aliases_still_work():
    assert parse_yaml("a: &x [1, 2]\nb: *x\n") == {"a": [1, 2], "b": [1, 2]}
    assert len(catalog()) >= 20  # the catalog itself uses aliases


def test_oversized_yaml_and_set_values_are_refused(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("x: [" + "1, " * (MAX_YAML_BYTES // 3) + "1]\n")
    with pytest.raises(ConfigError, match=rf"{path}: \d+ bytes exceed the limit of {MAX_YAML_BYTES} bytes"):
        read_yaml_file(path)
    with pytest.raises(ConfigError, match=rf"--set zeta: a value of {MAX_SET_CHARS + 1} characters exceeds"):
        parse_set(["zeta=" + "9" * (MAX_SET_CHARS + 1)])


def test_every_error_here_is_a_vsdrake_error():
    for error in (ConfigError, OutOfBoundsError, SweepError, InvalidPoseError, InvalidArgumentError):
        assert issubclass(error, VsdrakeError)


def test_docs_reliability_lists_every_bound():
    text = (Path(__file__).resolve().parents[2] / "docs" / "reliability.md").read_text()
    for name, bound in OPTION_BOUNDS.items():
        row = next((line for line in text.splitlines() if f"`{name}`" in line and line.startswith("|")), None)
        assert row is not None, name
        assert f"| {bound.text()} | {bound.why} |" in row, name
