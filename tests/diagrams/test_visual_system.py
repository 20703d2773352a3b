"""The MIMO visual (camera-adjustment) diagram: 9x6 adaptive loop, feedback-only vs feedforward+feedback."""

import pytest

from vsdrake.diagrams.visual_system import VisualScenario, build_visual_system


def test_reference_markers_out_of_view_is_a_clear_error():
    with pytest.raises(ValueError, match="not all in view at the start"):
        build_visual_system(VisualScenario(q_start_offset_deg=[90, 0, 0, 0, 0, 0]))


def test_rendered_not_wired_yet():
    with pytest.raises(NotImplementedError, match="FeaturesFromImages"):
        build_visual_system(VisualScenario(q_start_offset_deg=[0] * 6), features="rendered")


def test_visual_scenario_conflicting_options():
    from vsdrake.scenarios.mimo import run

    with pytest.raises(NotImplementedError, match="rendered"):
        run("visual-scenario-1", features="rendered")
    with pytest.raises(ValueError, match="unknown option"):
        run("visual-scenario-1", third_marker=True)


@pytest.mark.slow
def test_feedforward_plus_feedback_vs_feedback_only():
    from vsdrake.scenarios.mimo import run

    res = {ff: run("visual-scenario-2", duration=3.0, feedforward=ff) for ff in (True, False)}
    for ff, m in res.items():
        pp = m["final_feature_error_px_per_point"]
        print(f"\nvisual-scenario-2 {'feedforward+feedback' if ff else 'feedback only'}: settling "
              f"{m['settling_time_s']:.3f} s, per-point final error (px) "
              f"{ {k: round(v, 4) for k, v in pp.items()} }, camera pose error {m['final_position_error_mm']:.3f} mm / "
              f"{m['final_orientation_error_deg']:.4f} deg")
        assert m["stable"]
    ff, fb = res[True], res[False]
    assert max(ff["final_feature_error_px_per_point"].values()) <= 0.5
    assert ff["settling_time_s"] < 2.0 and ff["settling_time_s"] < fb["settling_time_s"] < 3.0
    # No local minimum in the reference scene: feedback alone also matches R3 (slowly, the weakest
    # channel is DLS-damped); it has not finished at 3 s (camera still mm away).
    assert max(fb["final_feature_error_px_per_point"].values()) <= 0.5
    assert fb["final_position_error_mm"] > 10 * ff["final_position_error_mm"]
