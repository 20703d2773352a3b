"""Which results are reconstructions, and whose claims the claims are (docs/errata.md X12, S4, E7, L3)."""

from __future__ import annotations

import json

import pytest

import vsdrake
from vsdrake.config import ConfigError
from vsdrake.scenarios.base import Claim, Reconstruction
from vsdrake.scenarios.headline import reconstructions_table, results_table
from vsdrake.scenarios.registry import get_scenario, scenarios

#: The four results reconstructed to match the text (issue 16, item 5), by errata id -> scenario.
RECONSTRUCTED = {"X12": "visual-scenario-1", "S4": "siso-tool-case2", "E7": "camera-search", "L3": "siso-zeta-opt"}


def test_the_four_reconstructions_are_recorded_with_one_line_reasons():
    found: dict[str, set] = {}
    for name, s in scenarios().items():
        for r in s.reconstructions:
            found.setdefault(r.id, set()).add(name)
    assert all(v in found.get(k, ()) for k, v in RECONSTRUCTED.items()), found
    assert found["E7"] == {"camera-search", "full-sequence"}  # stage 1 is the same search
    for s in scenarios().values():
        for r in s.reconstructions:
            assert r.reason.strip() and "\n" not in r.reason


@pytest.mark.parametrize(
    "name, options, expected",
    [
        ("siso-tool-case2", {}, ["S4"]),
        (
            "siso-tool-case2",
            {"L_VT": 1.1},
            [],
        ),  # another length: not the reconstruction (4.2 m puts the target out of view)
        ("siso-tool-case1", {}, []),
        ("visual-scenario-1", {}, []),  # the printed 9x6 law
        ("visual-scenario-1", {"feedforward": False, "feedback_points": [0, 1]}, ["X12"]),
        ("visual-scenario-2", {"feedforward": False}, []),
        ("camera-search", {}, ["E7"]),
        ("full-sequence", {}, ["E7"]),
        ("siso-zeta-opt", {}, ["L3"]),
        ("siso-zeta-opt", {"overshoot_tol_pct": 1.0}, []),
        ("tool-scenario-1", {}, []),
    ],
)
def test_provenance_follows_the_options(name, options, expected):
    s = get_scenario(name)
    p = s.provenance(s.configure(options))
    assert p["reconstruction"] is bool(expected)
    assert [r["id"] for r in p["reconstructions"]] == expected
    if expected:
        assert p["reconstruction_reason"].startswith(f"{expected[0]}: ")
    else:
        assert p["reconstruction_reason"] is None


def test_metrics_json_marks_a_reconstruction(tmp_path):
    r = vsdrake.run("siso-zeta-opt", out=tmp_path / "z", phi_deg=[20.0, 60.0], plots=False)
    m = json.loads((tmp_path / "z" / "metrics.json").read_text())
    assert m["reconstruction"] is True and m["reconstruction_reason"].startswith("L3: ")
    # Fig. 5.23 at section 5.4's two angles (errata L2/L3): eq. 5.98 0.870 / 0.465, brute force 0.86 / 0.47
    assert m["zeta_opt_eq_5_98_at_20deg"] == pytest.approx(0.870, abs=5e-4)
    assert m["zeta_opt_eq_5_98_at_60deg"] == pytest.approx(0.465, abs=5e-4)
    assert m["zeta_opt_no_overshoot_at_20deg"] == pytest.approx(0.86, abs=0.011)
    assert m["zeta_opt_no_overshoot_at_60deg"] == pytest.approx(0.47, abs=0.011)
    assert r.claims == []  # the claim is stated for the default grid (phi in [1:1:60] deg)
    assert [c.source for c in get_scenario("siso-zeta-opt").claims] == ["dissertation"]
    # a run with another tolerance is not the reconstruction
    m2 = vsdrake.run("siso-zeta-opt", phi_deg=[20.0], overshoot_tol_pct=1.0, plots=False).metrics
    assert m2["reconstruction"] is False and m2["zeta_opt_no_overshoot_at_20deg"] == pytest.approx(0.78, abs=0.011)


def test_the_dissertation_column_holds_only_the_dissertations_claims():
    """No claim attributed to the dissertation cites an issue; vsdrake's own bounds are goals (issue 16, item 6)."""
    for name, s in scenarios().items():
        texts = [str(v) for v in s.dissertation.values()] + [c.text for c in s.claims if c.source == "dissertation"]
        assert not any("issue" in t for t in texts), name
    tool1 = {c.metric: c.source for c in get_scenario("tool-scenario-1").claims if not c.when}
    assert tool1 == {
        "settling_time_s": "dissertation",
        "final_position_error_mm": "goal",
        "final_orientation_error_deg": "goal",
    }
    assert "final_position_error_mm" not in get_scenario("tool-scenario-1").dissertation


def test_headline_table_has_separate_dissertation_and_goal_columns():
    row = {
        "label": "r",
        "flags": [],
        "reconstruction": True,
        "reconstruction_reason": "X12: why",
        "checks": {
            "settling_time_s": {
                "value": 0.2,
                "claim": "< 0.3 s (section 7.1.1)",
                "agrees": True,
                "op": "<",
                "bound": 0.3,
                "source": "dissertation",
            },
            "final_position_error_mm": {
                "value": 0.01,
                "claim": "<= 1 mm at the bolt",
                "agrees": True,
                "op": "<=",
                "bound": 1.0,
                "source": "goal",
            },
        },
    }
    lines = results_table([row]).splitlines()
    assert lines[0] == "| scenario | metric | vsdrake | dissertation | goal (vsdrake's) | check | agrees |"
    assert "| r | settling_time_s | 0.2 | < 0.3 s (section 7.1.1) | - | < 0.3 | yes |" in lines
    assert "| r | final_position_error_mm | 0.01 | - | <= 1 mm at the bolt | <= 1 | yes |" in lines
    assert "| r | reconstruction: true | X12: why | | | | |" in lines
    table = reconstructions_table()
    assert all(f"| {k} | {v} |" in table for k, v in RECONSTRUCTED.items())


def test_bad_claim_source_and_reconstruction_are_refused():
    with pytest.raises(ConfigError, match=r"source must be one of \['dissertation', 'goal'\]"):
        Claim("x", "<", 1.0, "t", source="issue 5")
    with pytest.raises(ConfigError, match="one-line reason"):
        Reconstruction("X1", " ")
    with pytest.raises(ConfigError, match="one line"):
        Reconstruction("X1", "a\nb")
