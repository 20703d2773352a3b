"""The README's main job: headline scenarios -> results table next to the dissertation's claims."""

import json

import pytest

from vsdrake.scenarios import headline  # noqa: F401 - the module under test
from vsdrake.scenarios.output import no_plots


@pytest.mark.slow
def test_headline_writes_a_table_and_keeps_going_after_a_failure(tmp_path, monkeypatch):
    from vsdrake.scenarios.mimo import ToolRun
    from vsdrake.scenarios.registry import get_scenario

    real_run = ToolRun.run

    def run(self, config=None, **kw):
        if self.name == "tool-scenario-3":
            raise RuntimeError("simulated failure")
        return real_run(self, config, **kw)

    monkeypatch.setattr(ToolRun, "run", run)
    scenario = get_scenario("headline")
    # a model row, the failing row and its rendered twin, one rendered row that runs, and the R1/R2 row
    # (every row's options are checked by test_headline_rows_are_registered_scenarios_with_claims)
    keep = {"tool-scenario-1", "tool-scenario-3", "tool-scenario-3 (rendered)", "visual-scenario-1 (rendered)"}
    keep.add("visual R1/R2-only feedback")
    subset = [r for r in scenario.rows if r["label"] in keep]
    assert len(subset) == len(keep)
    monkeypatch.setattr(type(scenario), "rows", property(lambda self: subset))
    with no_plots():  # the table is under test here; the plots have tests/scenarios/test_plots.py
        result = scenario.run(scenario.configure({"duration": 0.2, "limits_study": False}), out=tmp_path).metrics
    rows = {r["label"]: r for r in result["rows"]}
    assert len(rows) == len(subset)
    failing = {r["label"] for r in scenario.rows if r["scenario"] == "tool-scenario-3"}
    assert failing == {"tool-scenario-3", "tool-scenario-3 (rendered)"}  # the model row and its rendered twin
    for label in failing:
        assert rows[label]["error"] == "RuntimeError: simulated failure"
    assert not result["all_agree"]
    # every other scenario ran and wrote its outputs
    for label, r in rows.items():
        if label not in failing:
            assert (tmp_path / headline._dirname(label) / "metrics.json").exists(), r
            row = next(e for e in scenario.rows if e["label"] == label)
            claims = get_scenario(row["scenario"]).claims_for(row.get("options", {}))
            assert claims and set(r["checks"]) == {c.metric for c in claims}
    # the tool-scenario-1 row checks the value it reports
    m1 = json.loads((tmp_path / "tool-scenario-1" / "metrics.json").read_text())
    c1 = rows["tool-scenario-1"]["checks"]["settling_time_s"]
    assert c1["value"] == m1["settling_time_s"] and c1["agrees"] == (m1["settling_time_s"] < 0.3)
    table = (tmp_path / "results.md").read_text()
    assert "| tool-scenario-3 | (failed) | RuntimeError: simulated failure | | | | no |" in table
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "results.json").exists()


def test_headline_rows_are_registered_scenarios_with_claims():
    from vsdrake.scenarios.registry import get_scenario

    scenario = get_scenario("headline")
    assert len(scenario.rows) == 12
    for row in scenario.rows:  # every row's options are valid, and some claim applies to them
        target = get_scenario(row["scenario"])
        target.configure(row.get("options", {}))
        assert target.claims_for(row.get("options", {})), row["label"]
    with pytest.raises(ValueError, match="unknown option\\(s\\) \\['zeta'\\]"):
        scenario.configure({"zeta": 1.0})


def test_limits_study_runs_each_row_ideal_and_irb4600_side_by_side(tmp_path, monkeypatch):
    import io

    from vsdrake.scenarios.registry import get_scenario

    scenario = get_scenario("headline")
    labels = [r["label"] for r in scenario.limits_rows]
    assert labels[:5] == [f"tool-scenario-{k}" for k in (1, 2, 3)] + [f"visual-scenario-{k}" for k in (1, 2)]
    assert "full-sequence" in labels
    monkeypatch.setattr(
        type(scenario), "limits_rows", property(lambda self: [{"label": "t1", "scenario": "tool-scenario-1"}])
    )
    config = scenario.configure({"duration": 0.3})
    with no_plots():
        study = scenario._limits_study(config, tmp_path, io.StringIO())
    assert [(r["label"], r["limits"]) for r in study] == [("t1", "ideal"), ("t1", "irb4600")]
    ideal, real = study
    assert ideal["peak_torque_fraction"] > 100
    assert real["peak_torque_fraction"] <= 1 + 1e-9 and ideal["energy_j"] > 1e3 * real["energy_j"]
    table = headline.limits_table(study)
    assert table.count("| t1 |") == 2 and "| irb4600 |" in table
    # a sequence gives one row per stage that reports the study
    parts = dict(headline._limit_parts("seq", {"stages": {"s2": {"limits_study": {"energy_j": 1.0}}, "s1": {}}}))
    assert parts == {"seq s2": {"energy_j": 1.0}}
