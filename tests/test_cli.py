"""The `vsdrake` command: list, view (headless, never blocking), errors."""

import subprocess
import sys
import time
from pathlib import Path

import pytest
from pydrake.geometry import Meshcat

from vsdrake import cli

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def test_list_prints_commands_and_scenarios(capsys):
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert "commands:" in out and "scenarios:" in out
    for name in ("list", "view", "scene", "models/scene.yaml"):
        assert name in out


def test_view_runs_headless_and_writes_html(tmp_path, capsys, meshcat):
    html = tmp_path / "scene.html"
    start = time.monotonic()
    assert cli.main(["view", "--duration", "0.5", "--html", str(html)], meshcat=meshcat) == 0
    assert time.monotonic() - start < 10  # returns without a browser
    out = capsys.readouterr().out
    assert f"Meshcat: {meshcat.web_url()}" in out
    assert "recorded 16 frames over 0.5 s" in out
    text = html.read_text()
    assert text.lstrip().lower().startswith("<!doctype html") or "<html" in text[:2000].lower()
    assert "set_animation" in text


def test_view_starts_its_own_meshcat(capsys):
    # No Meshcat passed: the command starts one on localhost, prints its URL and returns.
    assert cli.main(["view", "--duration", "0.5", "--third-marker"]) == 0
    assert "Meshcat: http://" in capsys.readouterr().out


def test_view_wait_serves_until_ctrl_c(monkeypatch, capsys, meshcat):
    def interrupt(_):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli.time, "sleep", interrupt)
    assert cli.main(["view", "--duration", "0.2", "--wait"], meshcat=meshcat) == 0
    assert "press Ctrl-C" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, match",
    [
        (["view", "--duration", "0"], "--duration must be in (0, 600] s; got 0.0"),
        (["view", "--fps", "-3"], "--fps must be in (0, 240]"),
        (["view", "--scene", "no/such/scene.yaml"], "no such file"),
        (["view", "--duration", "abc"], "invalid float value: 'abc'"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        ([], "the following arguments are required: COMMAND"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(argv, match, capsys, meshcat):
    with pytest.raises(SystemExit) as e:
        cli.main(argv, meshcat=meshcat)
    assert e.value.code == 2
    assert match in capsys.readouterr().err


def test_bad_scene_file_is_reported(tmp_path, capsys, meshcat):
    bad = tmp_path / "scene.yaml"
    bad.write_text("L_VT: -1\n")
    with pytest.raises(SystemExit) as e:
        cli.main(["view", "--scene", str(bad)], meshcat=meshcat)
    assert e.value.code == 2
    assert "L_VT must be > 0 m" in capsys.readouterr().err


def test_subcommands_are_registered_once():
    assert list(cli.SUBCOMMANDS)[:2] == ["list", "view"]
    with pytest.raises(ValueError, match="already registered"):
        cli.subcommand("view", "again")(lambda args: 0)


def test_python_dash_m_vsdrake():
    result = subprocess.run(
        [sys.executable, "-m", "vsdrake", "list"], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert "view" in result.stdout


# -- vsdrake run ---------------------------------------------------------------------------
def test_run_inner_loop_step_writes_outputs(tmp_path, capsys):
    import json

    from vsdrake.cli import main

    out = tmp_path / "inner"
    assert main(["run", "inner-loop-step", "--duration", "0.05", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("settling_time_s", "overshoot_pct", "steady_state_error", "stable", "wall_time_s", "sim_time_s"):
        assert key in metrics
    assert metrics["sim_time_s"] == 0.05
    assert (out / "timeseries.csv").is_file() and (out / "joints.png").is_file()
    assert "inner-loop-step:" in capsys.readouterr().out


def test_run_siso_scenario_with_zeta_family(tmp_path):
    import json

    from vsdrake.cli import main

    out = tmp_path / "siso"
    assert (
        main(
            [
                "run",
                "siso-visual-case1",
                "--zeta",
                "0.5",
                "1.0",
                "--method",
                "ml",
                "--duration",
                "1.0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stable"] is True


def test_set_duration_is_duration_for_mimo_scenarios(tmp_path):
    """``--set duration=T`` once crashed with a TypeError (duration passed twice) for the MIMO scenarios."""
    import json

    from vsdrake.cli import main

    out = tmp_path / "t1"
    assert main(["run", "tool-scenario-1", "--set", "duration=0.1", "--no-plots", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["sim_time_s"] == pytest.approx(0.1)


@pytest.mark.parametrize(
    "argv, match",
    [
        (
            ["run", "tool-scenario-1", "--duration", "0.1", "--set", "duration=0.2"],
            r"conflicting options: --duration 0.1 and --set duration=0.2",
        ),
        (["run", "no-such-scenario"], "unknown scenario 'no-such-scenario'; available"),
        (
            ["run", "inner-loop-step", "--set", "bogus=1"],
            r"unknown option\(s\) \['bogus'\]; valid options are \['accuracy'",
        ),
        (
            ["run", "inner-loop-step", "--zeta", "1"],
            r"--zeta does not apply to inner-loop-step \(it has no 'zetas' option\)",
        ),
        (["run", "tool-scenario-1", "--feedback-only"], r"--feedback-only does not apply to tool-scenario-1"),
        (["run", "camera-search", "--duration", "1"], r"--duration does not apply to camera-search"),
        (["run", "inner-loop-step", "--set", "tau=-1"], "tau must be a positive number"),
        (["run", "siso-visual-case1", "--zeta", "-1"], r"every zeta must be > 0; got \[-1.0\]"),
    ],
)
def test_run_bad_input_exits_2_with_message(argv, match, tmp_path, capsys):
    import re

    from vsdrake.cli import main

    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path / "x")])
    assert exc.value.code == 2
    assert re.search(match, capsys.readouterr().err)


def test_a_scenario_file_is_overridden_by_the_flags_and_may_name_its_scenario(tmp_path):
    """--scenario-file FILE: a mapping of options (an old inner-loop-step.yaml with its `name:` still works);
    --set and the shorthand flags override it."""
    from vsdrake.cli import build_parser, scenario_options

    f = tmp_path / "step.yaml"
    f.write_text("name: inner-loop-step\nduration: 2.0\ntau: 0.02\n")
    args = build_parser().parse_args(["run", "inner-loop-step", "--scenario-file", str(f), "--duration", "0.05"])
    options = scenario_options(args)
    assert options == {"name": "inner-loop-step", "duration": 0.05, "tau": 0.02}
    from vsdrake.scenarios.registry import get_scenario

    config = get_scenario("inner-loop-step").configure(options)
    assert (config.duration, config.tau, config.name) == (0.05, 0.02, "inner-loop-step")
    with pytest.raises(ValueError, match="name is fixed by the catalog entry"):
        get_scenario("inner-loop-step").configure({"name": "other"})


def test_the_python_api_takes_none_for_the_default_duration_and_features(tmp_path):
    import vsdrake

    r = vsdrake.run("inner-loop-step", out=tmp_path / "r", duration=None, features=None, tau=0.01)
    assert r.config.duration == 0.3 and r.metrics["sim_time_s"] == 0.3
