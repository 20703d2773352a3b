"""The full sequence of Figs. 2.2-2.3: stage 1 hands its found pose to stage 2, stage 2 its final pose to stage 3."""

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.config import ConfigError
from vsdrake.kinematics import forward_kinematics
from vsdrake.maps.mimo import VisualModel, points_in_camera_visual
from vsdrake.models.scene import load_scene
from vsdrake.scenarios import sequence, sequence_stages

#: A coarse search grid (51 nodes) and short stages keep the end-to-end run to a few seconds.
QUICK = dict(features="model", search_driver="library", resolution=0.05, stage2_duration=1.0, stage3_duration=0.5)


def _read(path):
    return json.loads(path.read_text())


def _csv(path):
    header = path.read_text().split("\n", 1)[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    from pydrake.geometry import Meshcat

    out = tmp_path_factory.mktemp("full_sequence")
    summary = sequence.run("full-sequence", out=out, meshcat=Meshcat(), **QUICK)
    return out, summary


def test_the_sequence_runs_end_to_end_and_writes_every_stage(quick_run):
    out, summary = quick_run
    assert summary["completed"] and summary["failed_stage"] is None
    for stage in sequence.STAGES:
        m = _read(out / stage / "metrics.json")
        assert m["status"] == "completed" and summary["stages"][stage]["status"] == "completed"
        assert summary["stages"][stage]["wall_time_s"] > 0
        assert set(m["checks"]) == set(summary["stages"][stage]["checks"])
    for stage in sequence.STAGES[1:]:
        assert (out / stage / "timeseries.csv").exists()
    assert (out / "stage1_search" / "search_path.png").exists()
    assert (out / "stage1_search" / "search_iterations.png").exists()
    assert (out / "stage2_camera_adjustment" / "features.png").exists()
    assert (out / "stage2_camera_adjustment" / "image_plane.png").exists()
    assert (out / "stage3_tool" / "tool_pose.png").exists()
    assert (out / "stage3_tool" / "image_plane.png").exists()
    assert _read(out / "metrics.json")["completed"] is True
    # one recording: stage 2 then stage 3 on one time line (the library search moves no robot)
    assert (out / "recording.html").stat().st_size > 0
    offsets = summary["recording"]["stage_time_offsets_s"]
    assert list(offsets) == ["stage2_camera_adjustment", "stage3_tool"]
    assert_allclose(offsets["stage2_camera_adjustment"], [0.0, QUICK["stage2_duration"]], atol=1e-9)
    assert_allclose(offsets["stage3_tool"], [QUICK["stage2_duration"], 1.5], atol=1e-9)
    # model features: noise-free, nothing to average; both N and the cap are still reported
    avg = summary["averaging"]
    assert avg["applies"] is False and avg["average_frames_used"] == 1
    assert avg["pictures_needed_stage1"] == summary["found"]["pictures_needed"] and avg["max_average_frames"] == 16


def test_stage_2_starts_at_the_found_pose_and_keeps_the_found_position(quick_run):
    out, summary = quick_run
    s1 = _read(out / "stage1_search" / "metrics.json")
    s2 = _read(out / "stage2_camera_adjustment" / "metrics.json")
    q_found = np.asarray(s1["found_q_V_rad"])
    assert_allclose(summary["found"]["q_V_rad"], q_found, rtol=0, atol=0)
    assert_allclose(s2["handover"]["q_V_start_rad"], q_found, rtol=0, atol=1e-9)
    header, data = _csv(out / "stage2_camera_adjustment" / "timeseries.csv")
    q_cols = [header.index(f"camera_robot.state[{j}]") for j in range(6)]
    assert_allclose(data[0, q_cols], q_found, rtol=0, atol=1e-9)  # the simulated robot starts there
    # the target: the found camera centre (the camera only re-aims), optical axis through look_at
    scene = load_scene()
    X_VC = forward_kinematics(np.asarray(s2["handover"]["q_V_target_rad"])) @ scene.X_EC
    p_found = np.asarray(s1["found_position_m"])
    assert_allclose(X_VC[:3, 3], p_found, rtol=0, atol=1e-9)
    to_look_at = np.asarray(scene.camera.look_at) - p_found
    assert_allclose(X_VC[:3, 2], to_look_at / np.linalg.norm(to_look_at), rtol=0, atol=1e-9)
    # at the found pose the camera looks down and misses R2; at the target it sees R1..R3
    model = VisualModel.from_scene(scene)
    assert not np.all(model.camera.visible(points_in_camera_visual(q_found, model)))
    assert np.all(model.camera.visible(points_in_camera_visual(np.asarray(s2["handover"]["q_V_target_rad"]), model)))
    assert s2["first_all_markers_seen_s"] is not None and s2["markers_valid_final"] == [True, True, True]


def test_stage_3_holds_the_camera_where_stage_2_left_it(quick_run):
    out, summary = quick_run
    s2 = _read(out / "stage2_camera_adjustment" / "metrics.json")
    s3 = _read(out / "stage3_tool" / "metrics.json")
    q_final = np.asarray(s2["handover"]["q_V_final_rad"])
    header, data = _csv(out / "stage2_camera_adjustment" / "timeseries.csv")
    q_cols = [header.index(f"camera_robot.state[{j}]") for j in range(6)]
    assert_allclose(data[-1, q_cols], q_final, rtol=0, atol=1e-8)  # CSV: 10 significant digits
    assert_allclose(s3["handover"]["q_V_held_by_tool_system_rad"], q_final, rtol=0, atol=1e-12)
    assert_allclose(summary["handover"]["stage3"]["q_V_rad"], q_final, rtol=0, atol=0)
    # the tool robot held stage 3's start during stage 2
    assert_allclose(s2["handover"]["q_T_held_deg"], s3["parameters"]["q_start_deg"], rtol=0, atol=1e-9)


def test_a_found_position_without_the_markers_in_view_is_a_clear_error():
    scene = load_scene()
    # 2.2 m back from the workpiece R2 is beyond the ZED 2's 2.47 m depth range
    with pytest.raises(
        sequence_stages.HandOverError,
        match=r"R1\.\.R3 are not all in view from the found camera position "
        r"\[0\.7, 0\.0, 1\.0\] m .*visible: \[True, False, True\]",
    ):
        sequence_stages.camera_adjustment_target([0.7, 0.0, 1.0], scene.q_V_nominal(), scene)
    with pytest.raises(sequence_stages.HandOverError, match="cannot put the camera at .* outside the workspace"):
        sequence_stages.camera_adjustment_target([2.4, 0.0, 0.35], scene.q_V_nominal(), scene)


def test_a_failed_stage_is_written_and_stops_the_sequence(tmp_path):
    # aiming the camera away from the workpiece: stage 2 cannot start, stage 3 must not run
    with pytest.raises(
        sequence.SequenceError,
        match="stopped at stage2_camera_adjustment: HandOverError: reference markers R1..R3 are not all in view",
    ) as info:
        sequence.run(
            "full-sequence",
            out=tmp_path,
            look_at=[0.0, -3.0, 0.0],
            record=False,
            plots=False,  # the stages' plots are checked by the end-to-end run
            **QUICK,
        )
    summary = _read(tmp_path / "metrics.json")
    assert summary == info.value.metrics
    assert not summary["completed"] and not summary["passed"]
    assert summary["failed_stage"] == "stage2_camera_adjustment"
    assert [summary["stages"][s]["status"] for s in sequence.STAGES] == ["completed", "failed", "not_run"]
    failed = _read(tmp_path / "stage2_camera_adjustment" / "metrics.json")
    assert failed["status"] == "failed" and failed["error"].startswith("HandOverError: reference markers")
    assert not (tmp_path / "stage3_tool").exists()


def test_averaging_frames_caps_the_found_n():
    assert sequence_stages.averaging_frames(10, 16) == 10
    assert sequence_stages.averaging_frames(40, 16) == 16
    for bad in (0, 2.5, True):
        with pytest.raises(ConfigError, match="max_average_frames must be an integer >= 1"):
            sequence_stages.averaging_frames(10, bad)


def test_bad_options_are_rejected_before_anything_runs(tmp_path):
    with pytest.raises(ConfigError, match=r"features must be one of \['model', 'rendered'\]; got 'analytic'"):
        sequence.run("full-sequence", out=tmp_path, features="analytic")
    with pytest.raises(ConfigError, match=r"search_driver must be one of \['library', 'diagram'\]"):
        sequence.run("full-sequence", out=tmp_path, search_driver="robot")
    with pytest.raises(ConfigError, match="conflicting options: duration=1.0 and stage3_duration=2.0"):
        sequence.run("full-sequence", out=tmp_path, duration=1.0, stage3_duration=2.0)
    with pytest.raises(ConfigError, match="stage2_duration must be a number of seconds > 0"):
        sequence.run("full-sequence", out=tmp_path, stage2_duration=0.0)
    with pytest.raises(ConfigError, match=r"unknown scenario 'full-sequences'; available: .*'full-sequence'"):
        sequence.run("full-sequences", out=tmp_path)
    assert not any(tmp_path.iterdir())


def test_the_cli_registry_lists_the_sequence():
    from vsdrake.scenarios.registry import get_scenario

    entry = get_scenario("full-sequence")
    assert {"duration", "features", "stage2_duration", "seed"} <= set(entry.options())
    with pytest.raises(ConfigError, match=r"unknown option\(s\) \['stage4_duration'\]"):
        entry.configure({"stage4_duration": 1.0})


@pytest.mark.slow
def test_rendered_stage_2_through_noisy_averaged_images(tmp_path):
    """Stage 2 through rendered images with the found node's noise, averaged over its N frames.

    Tolerance: 1.5 px on the final feature error (max over the nine coordinates). The rendered
    detector alone is off by ~0.5-1 px at the exact target pose here (``first_seen_feature_error_px``,
    measured where the feedforward has already put the camera within 0.01 deg of the target), so
    the model features' 0.5 px claim is not the test's bound.
    """
    summary = sequence.run(
        "full-sequence",
        out=tmp_path,
        features="rendered",
        search_driver="library",
        resolution=0.05,
        stage2_duration=0.6,
        stage3_duration=0.1,
        record=False,
        plots=False,
    )
    s2 = _read(tmp_path / "stage2_camera_adjustment" / "metrics.json")
    avg = s2["averaging"]
    assert avg["applies"] and avg["average_frames_used"] == min(summary["found"]["pictures_needed"], 16)
    assert avg["image_noise_sigma"] == pytest.approx(summary["found"]["sigma"], rel=1e-12)
    # the first averaged image comes after N frames at 60 fps (R2 is out of view before the camera re-aims)
    assert s2["first_all_markers_seen_s"] == pytest.approx(avg["averaged_image_period_s"], abs=0.004)
    assert s2["stable"] and s2["markers_valid_final"] == [True, True, True]
    assert s2["final_feature_error_px"] < 1.5
    assert summary["stages"]["stage3_tool"]["status"] == "completed"


@pytest.fixture(scope="module")
def diagram_run(tmp_path_factory):
    """The default stage 1: the search on the simulated robot, recorded live into the same Meshcat."""
    from pydrake.geometry import Meshcat

    out = tmp_path_factory.mktemp("full_sequence_diagram")
    quick = {**QUICK, "search_driver": "diagram", "plots": False}  # its tests read the recording and the hand-over
    summary = sequence.run("full-sequence", out=out, meshcat=Meshcat(), **quick)
    return out, summary


@pytest.mark.slow
def test_the_simulated_search_hands_over_the_same_pose_and_opens_the_recording(diagram_run, quick_run):
    out, summary = diagram_run
    s1 = _read(out / "stage1_search" / "metrics.json")
    # the LeafSystem driver follows the library's path: same found node and joints as quick_run's
    assert summary["found"] == quick_run[1]["found"]
    assert s1["diagram"]["final_joint_error_rad"] < 1e-5  # the simulated robot reached the found node
    s2 = _read(out / "stage2_camera_adjustment" / "metrics.json")
    assert_allclose(s2["handover"]["q_V_start_rad"], s1["found_q_V_rad"], rtol=0, atol=1e-9)
    offsets = summary["recording"]["stage_time_offsets_s"]
    T1 = s1["diagram"]["sim_time_s"]
    assert list(offsets) == list(sequence.STAGES)
    assert_allclose(offsets["stage1_search"], [0.0, T1], atol=1e-12)
    assert_allclose(offsets["stage2_camera_adjustment"], [T1, T1 + 1.0], atol=1e-9)
    assert_allclose(offsets["stage3_tool"], [T1 + 1.0, T1 + 1.5], atol=1e-9)


@pytest.mark.slow
def test_the_recording_spans_all_three_stages(diagram_run):
    import base64
    import re

    msgpack = pytest.importorskip("msgpack")
    out, summary = diagram_run
    html = (out / "recording.html").read_text()
    animations = []
    for chunk in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]*)", html):
        message = msgpack.unpackb(base64.b64decode(chunk), raw=False, strict_map_key=False)
        if isinstance(message, dict) and message.get("type") == "set_animation":
            animations.append(message["animations"])
    assert len(animations) == 1  # one recording
    tracks = {a["path"]: a["clip"]["tracks"][0]["keys"] for a in animations[0]}
    frames = [k["time"] for k in tracks["/drake/visualizer/camera_robot/link6"]]
    end = summary["recording"]["stage_time_offsets_s"]["stage3_tool"][1]
    assert frames[0] == 0 and frames[-1] == round(end * sequence_stages.RECORDING_FPS)
    assert np.all(np.diff(frames) == 1)  # no stage missing from the time line
