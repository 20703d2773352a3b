"""`vsdrake report`: status, robustness ranges, success tables and banded curves from a sweep directory."""

import numpy as np
import pytest
import yaml

from vsdrake import cli
from vsdrake.sweeps import store
from vsdrake.sweeps.report import robust_range, write_report
from vsdrake.sweeps.runner import _manifest
from vsdrake.sweeps.spec import SweepError, expand, sweep_from_dict
from vsdrake.sweeps.targets import get_target
from vsdrake.sweeps.task import run_task

SWEEP = {
    "name": "quad",
    "scenario": "python:vsdrake_sweep_fixtures:quadratic",
    "seed": 1,
    "samples": 5,
    "studies": [
        {"name": "line", "parameters": {"x": {"grid": {"start": -2.0, "stop": 2.0, "step": 0.5}}}},
        {
            "name": "grid",
            "samples": 1,
            "base": {"fail_above": 1.0},
            "parameters": {"x": [0.0, 1.0, 2.0], "sleep_s": [0.0, 0.001]},
        },
    ],
    "metrics": ["y", "noise", "nested.abs_x", "ok"],
    "report": {
        "success": [{"metric": "nested.abs_x", "max": 1.0}],
        "ranges": [{"parameter": "x", "nominal": 0.0}],
        "curves": [{"x": "x", "y": "y", "study": "line", "hline": 1.0}],
        "tables": [{"rows": "x", "study": "line"}, {"rows": "x", "columns": "sleep_s", "study": "grid"}],
        "columns": ["y"],
    },
}


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """A sweep directory as `vsdrake sweep` writes it (tasks run in this process), one task left unfinished."""
    out = tmp_path_factory.mktemp("report") / "quad"
    sweep = sweep_from_dict(SWEEP)
    tasks = expand(sweep)
    version = get_target(SWEEP["scenario"]).code_version()
    out.mkdir()
    (out / store.SWEEP_COPY).write_text(yaml.safe_dump(SWEEP))
    store.write_manifest(out, _manifest(sweep, tasks, {SWEEP["scenario"]: version}, None))
    for t in tasks[:-1]:
        row = run_task(t.payload(version))
        row["finished_at"] = "2026-01-01T00:00:00"
        store.write_row(out, row)
    return out, tasks


def test_report_tables_ranges_and_figures(sweep_dir, tmp_path):
    out, tasks = sweep_dir
    dut = write_report(out, tmp_path / "report")
    assert (dut.total, dut.finished, dut.failed) == (len(tasks), len(tasks) - 1, 1)  # x = 2 > fail_above in "grid"
    status = dut.tables["status"].set_index("study")
    assert status.loc["line", "tasks"] == 45 and status.loc["line", "finished"] == 45
    assert status.loc["grid", "remaining"] == 1 and status.loc["grid", "failed"] == 1
    # |x| <= 1 succeeds: the robust range around 0 is -1 .. 1, on both studies
    ranges = dut.tables["ranges"].set_index("study")
    assert ranges.loc["line", "robust range"] == "-1 .. 1"
    assert ranges.loc["grid", "robust range"] == "<= 0 .. 1"
    line = dut.tables["table_0_line"].set_index("x")
    assert line["success_rate"].to_dict() == {
        -2.0: 0.0,
        -1.5: 0.0,
        -1.0: 1.0,
        -0.5: 1.0,
        0.0: 1.0,
        0.5: 1.0,
        1.0: 1.0,
        1.5: 0.0,
        2.0: 0.0,
    }
    assert (line["runs"] == 5).all()
    np.testing.assert_allclose(line.loc[2.0, "y (mean)"], 4.0, atol=0.02)  # x^2 + N(0, 0.01)
    grid = dut.tables["table_1_grid"].set_index("x")
    assert grid.loc[0.0, "sleep_s = 0.0"] == 1.0 and grid.loc[2.0].isna().sum() + (grid.loc[2.0] == 0).sum() == 2
    assert [p.name for p in dut.figures] == ["curve_0_line.png"]
    curve = (tmp_path / "report" / "curve_0_line.csv").read_text().splitlines()
    assert curve[0] == "param.x,n,median,p10,p90,min,max,mean" and len(curve) == 10
    page = dut.html.read_text()
    for text in (
        "<h1>Sweep quad</h1>",
        "Robustness ranges",
        '<img src="curve_0_line.png">',
        "ArithmeticError",
        f"{len(tasks) - 1} of {len(tasks)} tasks finished",
    ):
        assert text in page


def test_report_command(sweep_dir, capsys):
    out, tasks = sweep_dir
    assert cli.main(["report", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"{len(tasks) - 1} of {len(tasks)} task(s) finished (1 failed)" in printed
    assert "line: x robust range -1 .. 1" in printed
    assert (out / "report" / "index.html").is_file()


def test_report_of_a_directory_without_a_sweep(tmp_path, capsys):
    with pytest.raises(SweepError, match=r"is not a sweep directory \(manifest\.json is missing\)"):
        write_report(tmp_path)
    with pytest.raises(SystemExit) as exc:
        cli.main(["report", str(tmp_path)])
    assert exc.value.code == 2


def test_robust_range():
    v = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]
    assert robust_range(v, [0, 1, 1, 1, 1, 1, 1, 0, 0], 1.0) == (0.6, 1.1, False, False)
    assert robust_range(v, [1, 1, 1, 1, 1, 1, 1, 1, 1], 1.0) == (0.5, 1.3, True, True)
    assert robust_range(v, [1, 1, 0, 1, 1, 1, 1, 1, 0], 1.0) == (0.8, 1.2, False, False)
    assert robust_range(v, [1, 1, 1, 0, 0, 0, 0, 0, 0], 1.0) is None  # nominal itself fails
    assert robust_range(v, [1, 1, 1, 0, 1, 0, 0, 0, 0]) == (0.5, 0.7, True, False)  # longest run


def test_success_criteria_apply_to_the_studies_that_have_the_metric():
    import pandas as pd

    from vsdrake.sweeps.report import success_mask
    from vsdrake.sweeps.spec import Criterion

    df = pd.DataFrame(
        {
            "study": ["tool", "tool", "tool", "search", "search"],
            "status": ["ok", "ok", "failed", "ok", "ok"],
            "metric.err": [0.5, 2.0, None, None, None],
            "metric.found": [None, None, None, True, False],
        }
    )
    dut = success_mask(df, [Criterion("err", max=1.0), Criterion("found", equals=True)])
    assert dut.tolist() == [True, False, False, True, False]
