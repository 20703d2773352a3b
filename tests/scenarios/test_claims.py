"""vsdrake run's claims: which apply to a run, and PASS / FAIL (no simulation: metrics dicts)."""

import pytest

from vsdrake.scenarios.claims import collect_claims, format_claims


def test_headline_row_claims_apply_only_to_a_run_with_that_rows_options():
    m = {"settling_time_s": 0.2, "final_position_error_mm": 0.5, "final_orientation_error_deg": 0.2}
    rows = collect_claims("tool-scenario-1", m)
    assert [(r["claim"], r["passed"]) for r in rows] == [
        ("settling_time_s", True),
        ("final_position_error_mm", True),
        ("final_orientation_error_deg", False),
    ]
    assert collect_claims("tool-scenario-1", m, options={"duration": 0.3}) == []  # another run: none recorded
    rendered = {"max_position_error_last_0_5_s_mm": 0.3, "max_orientation_error_last_0_5_s_deg": 0.09}
    assert all(r["passed"] for r in collect_claims("tool-scenario-1", rendered, {"features": "rendered"}))
    fb = collect_claims(
        "visual-scenario-2",
        {"settling_time_s": 1.0, "final_feature_error_px_per_point": {"R1": 0.0, "R2": 0.0, "R3": 0.08}},
        options={"feedforward": False},
    )
    assert [r["claim"] for r in fb] == ["settling_time_s", "final_feature_error_px_R3"]
    assert [r["passed"] for r in fb] == [True, False]  # docs/errata.md X12: R3 is matched here


def test_a_runs_own_checks_come_first_and_the_summary_counts():
    m = {
        "stages": {
            "s1": {"checks": {"a": {"value": 1.0, "claim": "<= 2", "passed": True}}},
            "s2": {"checks": {"b": {"value": 3.0, "claim": "<= 2", "passed": False}}},
        }
    }
    rows = collect_claims("full-sequence", m)
    assert [(r["claim"], r["passed"]) for r in rows] == [("stages.s1.a", True), ("stages.s2.b", False)]
    text = format_claims(rows)
    assert "PASS  stages.s1.a = 1" in text and "FAIL  stages.s2.b = 3" in text and "1 of 2 claims pass" in text
    assert format_claims([]) == "claims: none recorded for this run"


def test_every_catalog_claim_is_checkable_data():
    """Each claim names a metric, a comparison and a bound; its `when` options are valid for its scenario."""
    from vsdrake.scenarios.base import Claim
    from vsdrake.scenarios.registry import scenarios

    for scenario in scenarios().values():
        for c in scenario.claims:
            assert isinstance(c, Claim) and c.holds(c.bound) == (c.op in ("<=", ">="))
            scenario.configure(c.when)  # a claim's options make a valid run
    with pytest.raises(ValueError, match="op must be one of"):
        Claim("settling_time_s", "~", 0.3, "about 0.3 s")


def test_camera_cut_needs_camera_frames():
    from vsdrake.diagrams.tool_system import build_tool_system
    from vsdrake.scenarios.mimo import tool_scenario

    with pytest.raises(ValueError, match="camera_cut_s needs camera frames: set camera_fps"):
        build_tool_system(tool_scenario("tool-scenario-1", camera_cut_s=0.0))
