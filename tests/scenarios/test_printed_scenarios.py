"""The printed chapter-7 scenarios (Tables 7.1-7.2), run as literally as the models allow, with flags."""

import numpy as np
import pytest

from vsdrake.scenarios.mimo import TABLE_7_2_FINAL_DEG, run


@pytest.mark.slow
@pytest.mark.parametrize("name", ["visual-scenario-1-printed", "visual-scenario-2-printed"])
def test_printed_visual_scenarios_reach_table_7_2_and_are_flagged(name):
    """Table 7.2's points are never in view (pinhole formulas through Z < 0): the adaptive law still drives
    the camera robot to the printed final joints, and metrics.json says the markers were never seen."""
    m = run(name, duration=3.0)  # Table 7.2: steady state within 3 s
    assert m["stable"] and m["literal_projection"]
    assert m["markers_in_view_fraction"] == 0.0 and "markers_never_in_view" in m["flags"]
    # final joints = Table 7.2's (the target of the run), to the loop's residual
    assert np.abs(m["final_joint_error_deg"]).max() < 0.01
    assert m["printed"]["final_joints_printed_deg"] == list(TABLE_7_2_FINAL_DEG[name])


@pytest.mark.slow
def test_printed_tool_scenarios_flag_the_table_7_1_inconsistencies():
    m2 = run("tool-scenario-2-printed", duration=0.5)
    assert "printed_start_joints_out_of_limits" in m2["flags"]
    assert m2["printed"]["start_joints_out_of_limits"] == ["q5"]  # 177.01 deg > 120 deg
    # Table 7.1's final joints vs the IK of its own final pose: q3 differs by 2.00 deg (the ~4 cm of ERRATA)
    diff = np.asarray(m2["printed"]["final_joints_printed_minus_ik_deg"])
    assert diff[2] == pytest.approx(2.0, abs=0.01) and np.abs(np.delete(diff, 2)).max() < 0.01
    m1 = run("tool-scenario-1-printed", duration=2.0)
    # the text says scenario 1 starts in view; at 3.4 m from the camera (> Z_max) it does not
    assert m1["features_out_of_view_s"] > 0 and "features_out_of_view" in m1["flags"]
    assert m1["stable"] and m1["final_position_error_mm"] < 1.0


def test_literal_projection_cannot_be_rendered():
    with pytest.raises(ValueError, match="literal_projection .* cannot be rendered"):
        run("visual-scenario-1-printed", features="rendered", duration=0.1)
    with pytest.raises(ValueError, match="literal_projection needs estimate='encoders'"):
        run("visual-scenario-1-printed", estimate="features", duration=0.1)
