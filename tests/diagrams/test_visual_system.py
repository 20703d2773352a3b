"""The MIMO visual (camera-adjustment) diagram: 9x6 adaptive loop, feedback-only vs feedforward+feedback."""

import numpy as np
import pytest

from vsdrake.diagrams.visual_system import VisualScenario, build_visual_system


def test_reference_markers_out_of_view_is_a_clear_error():
    with pytest.raises(ValueError, match="not all in view at the start"):
        build_visual_system(VisualScenario(q_start_offset_deg=[90, 0, 0, 0, 0, 0]))


def test_bad_options_are_clear_errors():
    from vsdrake.scenarios.mimo import run

    with pytest.raises(ValueError, match="features must be 'model' or 'rendered'"):
        build_visual_system(VisualScenario(q_start_offset_deg=[0] * 6), features="images")
    with pytest.raises(ValueError, match="camera, detector_options and supersample apply to features='rendered' only"):
        build_visual_system(VisualScenario(q_start_offset_deg=[0] * 6), detector_options={"roi": False})
    with pytest.raises(ValueError, match="camera_fps must be None or a frame rate > 0"):
        VisualScenario(q_start_offset_deg=[0] * 6, camera_fps=0.0)
    with pytest.raises(ValueError, match="feedforward must be true or false"):
        VisualScenario(q_start_offset_deg=[0] * 6, feedforward="no")
    with pytest.raises(ValueError, match="unknown option"):
        run("visual-scenario-1", third_marker=True)


def test_rendered_features_track_the_analytic_map():
    """features="rendered" (the default camera path: 1920x1080 VTK images with pixel-area integrated marker
    windows and the sphere fit, here at 60 fps) against the analytic Psi with the same 60 fps frame hold and
    the same frame prediction: after 0.15 s from q-bar_V + [10, -5, 5, 10, -10, 10] deg both loops have moved
    the camera the same way; the feature trajectories differ by the detector's error only."""
    from vsdrake.camera import ZED2
    from vsdrake.diagrams.visual_system import simulate_visual

    sc = VisualScenario(
        q_start_offset_deg=[10, -5, 5, 10, -10, 10], duration=0.15, camera_fps=60.0, frame_prediction=True
    )
    _, s_m, _ = simulate_visual(sc)
    dut, s_r, wall = simulate_visual(sc, features="rendered")
    assert dut.camera_fps == 60.0 and dut.rig_camera == ZED2 and dut.supersample == 5
    n = min(len(s_m["t"]), len(s_r["t"]))
    diff = s_r["image_features"][:n] - s_m["image_features"][:n]
    rms = float(np.sqrt(np.mean(diff**2)))
    moved = float(np.abs(s_m["image_features"][n - 1] - s_m["image_features"][0]).max())
    print(
        f"\nrendered vs model features: RMS {rms:.3f} px, max {np.abs(diff).max():.3f} px over {sc.duration} s "
        f"(features moved {moved:.1f} px); {wall:.1f} s wall"
    )
    assert s_r["features_valid"].min() == 1.0 and s_r["features_lost"].max() == 0.0
    assert moved > 20.0  # the loop did move the camera
    assert rms < 0.05  # the perception goal per coordinate (measured 0.010 px)


@pytest.mark.slow
def test_feedforward_plus_feedback_vs_feedback_only():
    from vsdrake.scenarios.mimo import run

    res = {ff: run("visual-scenario-2", duration=3.0, feedforward=ff) for ff in (True, False)}
    for ff, m in res.items():
        pp = m["final_feature_error_px_per_point"]
        print(
            f"\nvisual-scenario-2 {'feedforward+feedback' if ff else 'feedback only'}: settling "
            f"{m['settling_time_s']:.3f} s, per-point final error (px) "
            f"{ {k: round(v, 4) for k, v in pp.items()} }, camera pose error {m['final_position_error_mm']:.3f} mm / "
            f"{m['final_orientation_error_deg']:.4f} deg"
        )
        assert m["stable"]
    ff, fb = res[True], res[False]
    assert max(ff["final_feature_error_px_per_point"].values()) <= 0.5
    assert ff["settling_time_s"] < 2.0 and ff["settling_time_s"] < fb["settling_time_s"] < 3.0
    # No local minimum in the reference scene: feedback alone also matches R3 (slowly, the weakest
    # channel is DLS-damped); it has not finished at 3 s (camera still mm away).
    assert max(fb["final_feature_error_px_per_point"].values()) <= 0.5
    assert fb["final_position_error_mm"] > 10 * ff["final_position_error_mm"]


def test_markers_lost_longer_than_the_timeout_is_flagged():
    """Start with R1..R3 out of view and no feedforward: nothing brings them back, the controller holds,
    and metrics.json says so (never a silent success)."""
    from vsdrake.diagrams.visual_system import simulate_visual
    from vsdrake.scenarios.mimo import visual_metrics

    sc = VisualScenario(
        q_start_offset_deg=[90, 0, 0, 0, 0, 0],
        require_start_in_view=False,
        feedforward=False,
        duration=0.4,
        lost_timeout=0.25,
    )
    dut, s, wall = simulate_visual(sc)
    m = visual_metrics(dut, s, sc, wall)
    assert m["longest_markers_lost_s"] == pytest.approx(0.4, abs=0.005)
    assert m["markers_lost_timeout_exceeded"] and "markers_lost_timeout_exceeded" in m["flags"]
    assert np.all(s["q_feedback"] == 0.0)  # held: no feedback without a measurement


def test_conflicting_options_are_rejected():
    from vsdrake.cli import main

    with pytest.raises(ValueError, match="conflicting options: q_start_deg and a non-zero q_start_offset_deg"):
        VisualScenario(q_start_offset_deg=[1, 0, 0, 0, 0, 0], q_start_deg=[0] * 6)
    for argv, msg in (
        (
            ["run", "visual-scenario-1", "--feedback-only", "--set", "feedforward=true"],
            "conflicting options: --feedback-only and --set feedforward=true",
        ),
        (["run", "tool-scenario-1", "--feedback-only"], "--feedback-only applies to the visual"),
        (
            ["run", "tool-scenario-1", "--duration", "1", "--set", "duration=2"],
            "conflicting options: --duration 1.0 and --set duration=2",
        ),
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
