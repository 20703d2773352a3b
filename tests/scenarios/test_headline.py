"""The README's main job: headline scenarios -> results table next to the dissertation's claims."""

import json

import pytest

from vsdrake.scenarios import headline


@pytest.mark.slow
def test_headline_writes_a_table_and_keeps_going_after_a_failure(tmp_path, monkeypatch):
    from vsdrake.scenarios import mimo

    real_run = mimo.run

    def run(name, **kw):
        if name == "tool-scenario-3":
            raise RuntimeError("simulated failure")
        return real_run(name, **kw)

    monkeypatch.setattr(mimo, "run", run)
    result = headline.run("headline", out=tmp_path, duration=0.2, stream=open("/dev/null", "w"))
    rows = {r["label"]: r for r in result["rows"]}
    assert len(rows) == len(headline.HEADLINE_RUNS)
    failing = {lab for lab, scenario, _, _ in headline.HEADLINE_RUNS if scenario == "tool-scenario-3"}
    assert failing == {"tool-scenario-3", "tool-scenario-3 (rendered)"}  # the model row and its rendered twin
    for label in failing:
        assert rows[label]["error"] == "RuntimeError: simulated failure"
    assert not result["all_agree"]
    # every other scenario ran and wrote its outputs
    for label, r in rows.items():
        if label not in failing:
            assert (tmp_path / headline._dirname(label) / "metrics.json").exists(), r
            assert set(r["checks"]) == set(dict((lab, c) for lab, _, _, c in headline.HEADLINE_RUNS)[label])
    # the tool-scenario-1 row checks the value it reports
    m1 = json.loads((tmp_path / "tool-scenario-1" / "metrics.json").read_text())
    c1 = rows["tool-scenario-1"]["checks"]["settling_time_s"]
    assert c1["value"] == m1["settling_time_s"] and c1["agrees"] == (m1["settling_time_s"] < 0.3)
    table = (tmp_path / "results.md").read_text()
    assert "| tool-scenario-3 | (failed) | RuntimeError: simulated failure | | no |" in table
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "results.json").exists()


def test_headline_rejects_unknown_names():
    with pytest.raises(ValueError, match="valid: \\['headline'\\]"):
        headline.run("headlines")
