"""The notebook API: ``vsdrake.run(name, **options) -> Result`` (README, "Python API")."""

import numpy as np
import pytest

import vsdrake
from vsdrake.config import ConfigError
from vsdrake.errors import VsdrakeError
from vsdrake.scenarios.output import write_timeseries


def test_three_lines(tmp_path):
    r = vsdrake.run("tool-scenario-1", duration=0.3, out=tmp_path)
    assert r.out == tmp_path and (tmp_path / "metrics.json").is_file()
    assert r.metrics["sim_time_s"] == 0.3 and r.metrics["stable"]
    t = r.series["t"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.3) and r.series["tool_robot.state"].shape == (len(t), 12)
    assert r.claims == [] and r.claims_passed is None  # no claim is stated for a 0.3 s run
    assert "tool-scenario-1:" in r.log
    fig = r.plot()
    assert len(fig.axes) == len(r.plots) >= 1


def test_the_claims_of_a_headline_run_come_back():
    r = vsdrake.run("visual-scenario-1")
    assert r.claims and r.claims_passed is True
    assert {c["claim"] for c in r.claims} >= {"settling_time_s", "final_feature_error_px"}


def test_bad_names_and_options_are_vsdrake_errors():
    with pytest.raises(ConfigError, match="unknown scenario 'tool-scenario-9'; available: .*tool-scenario-1"):
        vsdrake.run("tool-scenario-9")
    with pytest.raises(ConfigError, match="zetta"):
        vsdrake.run("tool-scenario-1", zetta=2.0, duration=0.1)


def test_a_used_output_directory_is_refused(tmp_path):
    (tmp_path / "timeseries.csv").write_text("t\n0\n")
    with pytest.raises(VsdrakeError, match="is not empty: its files would mix with this run's"):
        vsdrake.run("tool-scenario-1", duration=0.1, out=tmp_path)


def test_list_scenarios_is_the_registry():
    names = vsdrake.list_scenarios()
    assert {"tool-scenario-1", "visual-scenario-2", "siso-tool-case1", "full-sequence"} <= set(names)
    assert all(isinstance(d, str) and d for d in names.values())


def test_read_timeseries_inverts_write_timeseries(tmp_path):
    t = np.linspace(0, 1, 5)
    x = np.arange(15.0).reshape(5, 3)
    write_timeseries(tmp_path, t, {"x": x, "s": t**2})
    got = vsdrake.read_timeseries(tmp_path / "timeseries.csv")
    assert set(got) == {"t", "x", "s"}
    (tmp_path / "empty.csv").write_text("t,x[0],x[1]\n")
    assert vsdrake.read_timeseries(tmp_path / "empty.csv")["x"].shape == (0, 2)
    np.testing.assert_allclose(got["t"], t)
    np.testing.assert_allclose(got["x"], x)
    np.testing.assert_allclose(got["s"], t**2)


def test_lazy_top_level_names():
    assert vsdrake.VsdrakeError is VsdrakeError
    assert "run" in dir(vsdrake)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        vsdrake.nope  # noqa: B018
