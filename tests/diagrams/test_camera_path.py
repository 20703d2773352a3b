"""The closed loop through the camera (the perception issue): it uses its camera, and it reaches the bolt.

- FramePrediction (encoders carry each camera frame to the controller's updates) gives back the
  continuous-measurement loop at 30 fps: measured 0.013 vs 0.012 mm final error (model features).
- The loop really uses its camera: under a +5 % link-length error of the true tool robot (L2, the
  sweeps' model error), cutting the camera feed after the first frame leaves the tool 36.8 mm off,
  while with the camera the error keeps falling (exponentially, ~0.3 s time constant: 0.30 mm at
  2 s, measured); over 3 s it holds <= 1 mm / 0.1 deg over the last 0.5 s.
- Through rendered images (HD1080, 30 fps, integrated windows, sphere fit), tool-scenario-1 holds
  <= 1 mm and <= 0.1 deg over the last 0.5 s of its 2 s.
- A camera-mount error moves a model-generated target with the camera (2 mm / 0.2 deg: 8.3 mm, measured);
  the target tied to the observed R1..R3 does not move (docs/errata.md V11 part 7).
"""

import numpy as np
import pytest

from vsdrake.scenarios import mimo


def _run(tmp_path, name, **kw):
    """The run's metrics; nothing written (the tests here read only the metrics, which are the same: the plots
    alone cost about 4 s of a model-feature run's 5 s)."""
    return mimo.run(name, **kw)


def test_frame_prediction_restores_the_continuous_loop(tmp_path):
    continuous = _run(tmp_path / "c", "tool-scenario-1")
    held = _run(tmp_path / "h", "tool-scenario-1", camera_fps=30.0, frame_prediction=False)
    predicted = _run(tmp_path / "p", "tool-scenario-1", camera_fps=30.0, frame_prediction=True)
    # Without prediction the 33 ms frame hold slows the loop: 0.30 mm held over [1.5, 2] s.
    assert held["max_position_error_last_0_5_s_mm"] > 3 * continuous["max_position_error_last_0_5_s_mm"]
    assert predicted["max_position_error_last_0_5_s_mm"] == pytest.approx(
        continuous["max_position_error_last_0_5_s_mm"], rel=0.1
    )
    assert predicted["final_position_error_mm"] == pytest.approx(continuous["final_position_error_mm"], abs=0.005)


@pytest.mark.slow
def test_the_loop_needs_its_camera_under_a_link_length_error(tmp_path):
    common = dict(camera_fps=60.0, frame_prediction=True, plant_tool_robot_scale={"L2": 1.05}, duration=3.0)
    with_camera = _run(tmp_path / "on", "tool-scenario-1", **common)
    cut = _run(tmp_path / "cut", "tool-scenario-1", camera_cut_s=0.0, **common)
    assert with_camera["max_position_error_last_0_5_s_mm"] <= 1.0
    assert with_camera["max_orientation_error_last_0_5_s_deg"] <= 0.1
    assert cut["max_position_error_last_0_5_s_mm"] > 5.0  # measured 36.8 mm at 2 s


def test_camera_cut_and_layout_options_are_checked():
    from vsdrake.diagrams.tool_system import ToolScenario

    with pytest.raises(ValueError, match="camera_cut_s must be None or a time >= 0 s"):
        ToolScenario(q_start_deg=[0] * 6, camera_cut_s=-1.0)
    with pytest.raises(ValueError, match="tool_layout must be None or one of"):
        ToolScenario(q_start_deg=[0] * 6, tool_layout="triangle")


def test_dissertation_layout_is_flagged_rank_5(tmp_path):
    m = _run(tmp_path, "tool-scenario-1", tool_layout="dissertation", duration=0.2)
    assert m["tool_layout"] == "dissertation" and m["tool_rank5"] is True
    assert m["tool_observability"]["rank"] == 5 and m["unobservable_joints"] == ["q6"]
    ref = _run(tmp_path / "ref", "tool-scenario-1", duration=0.2)
    assert ref["tool_layout"] == "constellation" and ref["tool_rank5"] is False
    assert ref["tool_observability"]["rank"] == 6
    # the constellation measures the tip and the axis better (first order, 0.1 px per feature)
    assert ref["tool_observability"]["tip_position_std_mm"] < m["tool_observability"]["tip_position_std_mm"]
    assert ref["tool_observability"]["tool_axis_std_deg"] < m["tool_observability"]["tool_axis_std_deg"]


@pytest.mark.slow
def test_rendered_tool_scenario_1_holds_the_bolt(tmp_path):
    m = _run(tmp_path, "tool-scenario-1", features="rendered")
    assert m["rendering"] == {"rig": [1920, 1080], "supersample": 5, "refine": "sphere"}
    assert m["camera_fps"] == 30.0
    assert m["max_position_error_last_0_5_s_mm"] <= 1.0
    assert m["max_orientation_error_last_0_5_s_deg"] <= 0.1
    assert np.isfinite(m["final_feature_error_px"]) and m["stable"]


MOUNT = [2.0, 0.0, 0.0, 0.0, 0.2, 0.0]  # 2 mm along the baseline, 0.2 deg about the camera's y axis


def test_a_camera_mount_error_needs_the_reference_tied_target(tmp_path):
    """0.2 deg at 1.9 m moves a model-generated target by ~6.6 mm; tied to R1..R3 it does not move."""
    model = _run(tmp_path / "m", "tool-scenario-1", camera_mount_error=MOUNT, tool_target="model")
    tied = _run(tmp_path / "r", "tool-scenario-1", camera_mount_error=MOUNT)
    nominal = _run(tmp_path / "n", "tool-scenario-1")
    assert tied["tool_target"] == "references" and model["tool_target"] == "model"
    assert tied["reference_target"]["tied"] is True and tied["reference_target"]["frames_averaged"] == 15
    assert tied["reference_target"]["pose_rms_px"] < 1e-6  # exact (model) features
    assert nominal["tool_target"] == "model"  # no mount error, model features: the same target either way
    # physics: |0.2 deg| x ~1.9 m (camera to bolt) plus the 2 mm offset's share: 5 ... 10 mm
    assert 5.0 < model["max_position_error_last_0_5_s_mm"] < 10.0
    assert tied["max_position_error_last_0_5_s_mm"] == pytest.approx(
        nominal["max_position_error_last_0_5_s_mm"], abs=1e-3
    )
    assert tied["max_orientation_error_last_0_5_s_deg"] <= 0.1


def test_visual_loop_under_a_mount_error_matches_its_features(tmp_path):
    m = _run(tmp_path, "visual-scenario-1", camera_mount_error=MOUNT)
    assert m["final_feature_error_px"] <= 0.5


def test_reference_target_options_are_checked():
    from vsdrake.diagrams.tool_system import ToolScenario
    from vsdrake.maps.references import MountErrorError

    with pytest.raises(ValueError, match="tool_target must be None, 'references' or 'model'"):
        ToolScenario(q_start_deg=[0] * 6, tool_target="bolt")
    with pytest.raises(ValueError, match="reference_frames must be an integer >= 1"):
        ToolScenario(q_start_deg=[0] * 6, reference_frames=0)
    with pytest.raises(MountErrorError, match="camera_mount_error must be 6 finite numbers"):
        ToolScenario(q_start_deg=[0] * 6, camera_mount_error=[0.2])
    from vsdrake.config import ConfigError

    with pytest.raises(ConfigError, match="bolt: expected a list, got str 'abc'"):
        mimo.tool_scenario("tool-scenario-1", bolt="abc")
    with pytest.raises(ConfigError, match="bolt must be three finite numbers"):
        mimo.tool_scenario("tool-scenario-1", bolt=[2.7, 0.1])
    # a start offset replaces tool-scenario-2's start pose (one start option at a time)
    sc2 = mimo.tool_scenario("tool-scenario-2", start_offset_deg=[1.0] * 6)
    assert np.allclose(sc2.q_start_deg, np.rad2deg(sc2.scene.q_T_target()) + 1.0, atol=1e-12)
    scene = mimo.tool_scenario("tool-scenario-1", bolt=[2.7, 0.1, 0.0]).scene  # the target moves with the bolt
    X = scene.X_VT @ scene.X_TTe_target
    assert np.allclose(X[:3, 3] + X[:3, 2] * scene.tool.length, [2.7, 0.1, scene.bolt_head_height], atol=1e-12)


@pytest.mark.slow
def test_rendered_tool_scenario_3_under_a_mount_error_holds_the_bolt(tmp_path):
    """Through the camera, with Table 7.1's d_q and a 2 mm / 0.2 deg mount error (measured 0.34 mm, 0.047 deg)."""
    m = _run(tmp_path, "tool-scenario-3", features="rendered", camera_mount_error=MOUNT)
    assert m["tool_target"] == "references"
    assert m["max_position_error_last_0_5_s_mm"] <= 1.0
    assert m["max_orientation_error_last_0_5_s_deg"] <= 0.1
