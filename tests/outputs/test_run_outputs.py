"""What a run writes and says: the file list and claims at the end, progress on long runs, the CSV's units,
and a bad or reused --out (issue 15's "long runs talk" and "bad input")."""

import io
import json
import os

import numpy as np
import pytest

from vsdrake import cli, progress
from vsdrake.api import read_timeseries
from vsdrake.errors import InvalidArgumentError
from vsdrake.scenarios.output import OUTPUTS, SERIES_UNITS, write_metrics, write_timeseries

SHORT = {"duration": 0.1}


def run(name, out, **options):
    stream = io.StringIO()
    progress_stream = io.StringIO()
    result = cli.run_scenario(
        name, out=out, options={**SHORT, **options}, stream=stream, progress_stream=progress_stream
    )
    return result, stream.getvalue(), progress_stream.getvalue()


@pytest.fixture(scope="module")
def tool_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tool")
    return (out, *run("tool-scenario-1", out))


def test_summary_lists_every_written_file_and_the_claims(tool_run):
    out, result, text, _ = tool_run
    listed = json.loads((out / OUTPUTS).read_text())
    assert listed["scenario"] == "tool-scenario-1"
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != OUTPUTS)
    assert listed["files"] == on_disk
    assert f"wrote {len(on_disk)} file(s) to {out} (open index.html for the results page):" in text
    for name in on_disk:
        assert f"\n  {name}\n" in text
    assert "claims:" in text


def test_csv_schema_gives_every_column_a_unit(tool_run):
    out, *_ = tool_run
    header = (out / "timeseries.csv").read_text().split("\n", 1)[0].split(",")
    schema = json.loads((out / "timeseries.schema.json").read_text())["columns"]
    assert [c["name"] for c in schema] == header
    undocumented = [c["name"] for c in schema if not c["unit"]]
    assert not undocumented, f"series without a unit in SERIES_UNITS: {undocumented}"
    by_name = {c["name"]: c for c in schema}
    assert by_name["t"]["unit"] == "s"
    assert by_name["tool_robot.state[0]"]["unit"] == "rad" and by_name["tool_robot.state[6]"]["unit"] == "rad/s"
    assert by_name["image_features[0]"]["unit"] == "px"


@pytest.mark.parametrize("name", ["inner-loop-step", "visual-scenario-1", "siso-tool-case1"])
def test_every_run_kind_has_units_for_its_series(tmp_path, name):
    run(name, tmp_path)
    schema = json.loads((tmp_path / "timeseries.schema.json").read_text())["columns"]
    assert all(c["unit"] for c in schema), [c["name"] for c in schema if not c["unit"]]
    assert set(SERIES_UNITS) >= {
        c["name"].rsplit("/", 1)[-1].split("[")[0] for c in schema if ".state" not in c["name"]
    }


def test_long_run_prints_progress_and_a_short_one_is_silent(tmp_path, monkeypatch):
    *_, quiet = run("inner-loop-step", tmp_path / "quiet", duration=0.05)
    assert quiet == ""  # shorter than PERIOD_S of wall time
    monkeypatch.setattr(progress, "PERIOD_S", 0.02)
    *_, loud = run("inner-loop-step", tmp_path / "loud", duration=0.3)
    lines = [line for line in loud.splitlines() if "simulated t =" in line]
    assert lines and all(line.startswith("[inner-loop-step ") for line in lines)
    fractions = [float(line.split("simulated t = ")[1].split(" of ")[0]) for line in lines]
    assert fractions == sorted(fractions) and 0 < fractions[-1] <= 0.3


def test_unwritable_out_is_refused_before_the_simulation(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr("vsdrake.scenarios.inner_loop.InnerLoopRun.run", lambda *a, **k: calls.append(a))
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    os.chmod(blocked, 0o500)
    try:
        if os.access(blocked, os.W_OK):  # root ignores the mode bits: use a path under a file instead
            target = tmp_path / "file"
            target.write_text("x")
            target = target / "out"
        else:
            target = blocked / "out"
        with pytest.raises(InvalidArgumentError, match=r"--out .* cannot be written"):
            run("inner-loop-step", target)
    finally:
        os.chmod(blocked, 0o700)
    (tmp_path / "plain-file").write_text("x")
    with pytest.raises(InvalidArgumentError, match="is a file; give a directory"):
        run("inner-loop-step", tmp_path / "plain-file")
    assert calls == []


def test_out_of_another_scenario_is_refused_and_the_same_ones_stale_files_removed(tool_run, tmp_path):
    out, *_ = tool_run
    with pytest.raises(InvalidArgumentError, match=r"holds a run of tool-scenario-1, not inner-loop-step"):
        run("inner-loop-step", out)
    target = tmp_path / "again"
    run("inner-loop-step", target)
    first = json.loads((target / OUTPUTS).read_text())["files"]
    assert "joints.png" in first
    mine = target / "my-notes.txt"
    mine.write_text("kept")
    stream = io.StringIO()
    cli.run_scenario("inner-loop-step", out=target, options={"duration": 0.05}, stream=stream)
    assert f"removed {len(first)} file(s) of the previous inner-loop-step run in {target}" in stream.getvalue()
    assert mine.read_text() == "kept"  # not vsdrake's: left alone, and not listed as the run's
    assert json.loads((target / OUTPUTS).read_text())["files"] == first


def test_failed_write_leaves_no_tmp(tmp_path):
    with pytest.raises(TypeError):
        write_metrics(tmp_path, {"bad": object()})
    with pytest.raises(InvalidArgumentError):
        write_timeseries(tmp_path, np.arange(3.0), {"x": np.arange(4.0)})
    with pytest.raises(ValueError):
        write_timeseries(tmp_path, np.arange(3.0), {"x": np.array(["a", "b", "c"], dtype=object)})
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_timeseries_still_reads_back(tool_run):
    out, result, *_ = tool_run
    series = read_timeseries(out / "timeseries.csv")
    assert np.allclose(series["tool_robot.state"], result.series["tool_robot.state"])


def test_no_plots_writes_the_rest(tmp_path):
    _, text, _ = run("tool-scenario-1", tmp_path)  # default: plots
    assert sorted(p.name for p in tmp_path.glob("*.png"))
    stream = io.StringIO()
    cli.run_scenario("tool-scenario-1", out=tmp_path, options=SHORT, stream=stream, plots=False)
    assert not list(tmp_path.glob("*.png"))  # the earlier run's plots removed, none written
    assert {"metrics.json", "timeseries.csv", "index.html"} <= {p.name for p in tmp_path.iterdir()}


def test_svg_and_no_plots_conflict(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["run", "tool-scenario-1", "--svg", "--no-plots"])
    assert e.value.code == 2 and "conflicting options: --svg and --no-plots" in capsys.readouterr().err
