"""``converged`` beside ``stable`` in the tool and visual metrics, and the robustness sweeps' success criterion.

``stable`` says a run stayed bounded and finite; with the true L2 or L4 at <= 70 % the visual loop stays bounded,
loses R2 and ends about 1 m from its target (docs/sweeps.md). ``converged`` adds the end: every marker in view and
the dissertation's steady-state error within its 1 % threshold (sections 7.1.2, 7.2.2), the threshold the
robustness sweeps judge success by. docs/sweeps.md states the visual sweep's criterion; the test below reads it
next to the YAML.
"""

import math
import re
from pathlib import Path

import pytest

from vsdrake.scenarios.mimo_metrics import (
    STEADY_STATE_THRESHOLD_PCT,
    TOOL_STEADY_STATE_METRICS,
    VISUAL_STEADY_STATE_METRICS,
    is_converged,
)
from vsdrake.scenarios.registry import get_scenario
from vsdrake.sweeps.spec import SHIPPED_SWEEPS_DIR, expand, load_sweep
from vsdrake.sweeps.targets import get_target
from vsdrake.sweeps.task import run_task

DOCS = Path(__file__).resolve().parents[2] / "docs"
ROBUSTNESS = {
    "robustness-tool.yaml": TOOL_STEADY_STATE_METRICS,
    "robustness-tool-irb4600.yaml": TOOL_STEADY_STATE_METRICS,
    "robustness-visual.yaml": VISUAL_STEADY_STATE_METRICS,
    "robustness-visual-irb4600.yaml": VISUAL_STEADY_STATE_METRICS,
}


# -- the definition ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "change, expected",
    [
        ({}, True),
        ({"v1_ss_pct": 1.0}, True),  # the threshold itself is acceptable ("within 1 %")
        ({"v3_ss_pct": 1.0000001}, False),
        ({"stable": False}, False),
        ({"markers_in_view_at_end": False}, False),
        ({"v1_ss_pct": math.nan}, False),
        ({"v3_ss_pct": None}, False),
    ],
)
def test_converged_is_stable_in_view_and_within_the_threshold(change, expected):
    m = {"stable": True, "markers_in_view_at_end": True, "v1_ss_pct": 0.5, "v3_ss_pct": 0.2, **change}
    assert is_converged(m, VISUAL_STEADY_STATE_METRICS) is expected


@pytest.mark.parametrize("name", sorted(ROBUSTNESS))
def test_the_threshold_is_the_robustness_sweeps_success_criterion(name):
    """The same measures and the same 1 % (sections 7.1.2 / 7.2.2) as the sweep file; the rows keep both flags."""
    sweep = load_sweep(SHIPPED_SWEEPS_DIR / name)
    maxima = {c.metric: c.max for c in sweep.report.success if c.max is not None}
    assert maxima == {m: STEADY_STATE_THRESHOLD_PCT for m in ROBUSTNESS[name]}
    assert any(c.metric == "stable" and c.equals is True for c in sweep.report.success)
    assert {"stable", "converged"} <= set(sweep.metrics)


def test_the_docs_state_the_visual_sweep_s_criterion_the_yaml_checks():
    """docs/sweeps.md once said the visual sweep succeeds at 0.5 px; its YAML (and section 7.2.2) says 1 %."""
    text = " ".join((DOCS / "sweeps.md").read_text().split())
    sentence = re.search(r"`robustness-visual\.yaml` counts a run as successful when (.*?)\.(?:\s|$)", text).group(1)
    sweep = load_sweep(SHIPPED_SWEEPS_DIR / "robustness-visual.yaml")
    for c in sweep.report.success:
        if c.max is not None:
            assert f"`{c.metric}`" in sentence and f"≤ {c.max}" in sentence, (c, sentence)
        else:
            assert c.metric in sentence, (c, sentence)
    assert "0.5 px" not in sentence


# -- runs ----------------------------------------------------------------------------------------------
def _metrics(name, **options):
    scenario = get_scenario(name)
    return scenario.run(scenario.configure(options)).metrics


def test_a_visual_run_that_loses_r2_is_stable_but_not_converged():
    """The sweep's own task (robustness-visual.yaml, study L4, L4 = 60 %, 3 s): the row says stable and not
    converged, and why (R2 out of view at the end, v1 / v3 ~90 % off, ~1 m from the target)."""
    sweep = load_sweep(SHIPPED_SWEEPS_DIR / "robustness-visual.yaml")
    (task,) = [t for t in expand(sweep, studies=["L4"]) if t.params["plant_camera_robot_scale.L4"] == 0.6]
    sweep_row = run_task(task.payload(get_target(task.scenario).code_version()))
    assert sweep_row["status"] == "ok", sweep_row["error_message"]
    assert sweep_row["metric.stable"] is True and sweep_row["metric.converged"] is False
    assert sweep_row["metric.v1_ss_pct"] > 50 and sweep_row["metric.v3_ss_pct"] > 50
    assert sweep_row["metric.final_position_error_mm"] > 500


def test_the_nominal_visual_and_tool_runs_converge():
    visual = _metrics("visual-scenario-1", duration=1.0)
    assert visual["stable"] and visual["markers_in_view_at_end"] and visual["converged"]
    assert max(visual["v1_ss_pct"], visual["v3_ss_pct"]) < STEADY_STATE_THRESHOLD_PCT
    tool = _metrics("tool-scenario-1", duration=0.5)
    assert tool["stable"] and tool["markers_in_view_at_end"] and tool["converged"]


def test_a_tool_run_short_of_the_1_pct_is_stable_but_not_converged():
    """The true L4 at 50 %: bounded, the markers in view, but the X error is still 4 % of the target after 1 s
    (section 7.1.2's measure; docs/sweeps.md: 9.9 % at 6 s)."""
    m = _metrics("tool-scenario-1", duration=1.0, plant_tool_robot_scale={"L4": 0.5})
    assert m["stable"] and m["markers_in_view_at_end"]
    assert m["steady_state_error_x_pct"] > STEADY_STATE_THRESHOLD_PCT and m["converged"] is False
