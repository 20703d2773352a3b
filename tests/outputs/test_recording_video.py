"""Recordings frame the cell and show the camera frustum and the path; --video films a run (issue 15, item 3)."""

import base64
import re

import cv2
import msgpack
import numpy as np
import pytest
from pydrake.geometry import Meshcat

import vsdrake
from vsdrake.camera.stereo import ZED2
from vsdrake.diagrams.video import VIEW_FOV_Y, _look_at, cell_view, frustum_segments, write_video
from vsdrake.errors import InvalidArgumentError
from vsdrake.models.scene import load_scene


def commands(html: str) -> list[dict]:
    """The Meshcat commands a static recording replays (base64 msgpack)."""
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [msgpack.unpackb(base64.b64decode(b), raw=False, strict_map_key=False) for b in blobs]


def project(eye, target, points, aspect=16 / 9):
    """Normalised image coordinates in [-1, 1] of world ``points`` for a pinhole at ``eye`` looking at ``target``."""
    X = _look_at(eye, target)
    p_C = (X.inverse().GetAsMatrix4() @ np.c_[points, np.ones(len(points))].T)[:3]
    t = np.tan(VIEW_FOV_Y / 2)
    return p_C[0] / p_C[2] / (t * aspect), p_C[1] / p_C[2] / t, p_C[2]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    meshcat = Meshcat()
    result = vsdrake.run("tool-scenario-1", out=out, duration=0.3, meshcat=meshcat, video=out / "run.mp4")
    return result, (out / "recording.html").read_text()


def test_view_frames_both_robots_and_the_bolt():
    scene = load_scene()
    eye, target = cell_view(scene)
    base_T = np.asarray(scene.X_VT)[:3, 3]
    points = np.array([[0, 0, 0], [0, 0, 2.0], base_T, base_T + [0, 0, 2.0], scene.bolt])
    x, y, z = project(eye, target, points)
    assert np.all(z > 0) and np.all(np.abs(x) < 1) and np.all(np.abs(y) < 1), (x, y)


def test_recording_has_the_view_the_frustum_and_the_path(recorded):
    result, html = recorded
    cmds = commands(html)
    eye, target = cell_view(result.config.scene)
    camera = [c for c in cmds if c.get("type") == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"]
    assert camera and np.allclose(camera[-1]["value"], [eye[0], eye[2], -eye[1]])  # Meshcat's y-up frame
    (set_target,) = [c for c in cmds if c.get("type") == "set_target"]
    assert np.allclose(set_target["value"], [target[0], target[2], -target[1]])
    paths = {c.get("path") for c in cmds if c.get("type") == "set_object"}
    assert "/drake/visualizer/zed2/zed2_body/frustum" in paths  # a child of the ZED body: it moves with it
    assert "/annotations/path" in paths
    assert any(c.get("type") == "set_animation" for c in cmds)


def test_frustum_corners_project_to_the_image_corners():
    start, end = frustum_segments(ZED2, depth=2.0)
    corners = end[:, :4]
    assert np.allclose(start[:, :4], 0.0)
    u = ZED2.f_u * corners[0] / corners[2] + ZED2.c_u
    v = ZED2.f_v * corners[1] / corners[2] + ZED2.c_v
    assert np.allclose(np.c_[u, v], [[0, 0], [ZED2.width, 0], [ZED2.width, ZED2.height], [0, ZED2.height]])


def test_video_has_a_frame_per_step_and_shows_the_motion(recorded, tmp_path):
    result, _ = recorded
    cap = cv2.VideoCapture(str(result.out / "run.mp4"))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == int(round(0.3 * 30)) + 1 and frames[0].shape == (720, 1280, 3)
    assert "run.mp4" in result.log


def test_video_of_a_moving_robot_changes_between_frames(tmp_path):
    scene = load_scene()
    t = np.array([0.0, 1.0])
    q_V = np.tile(scene.q_V_nominal(), (2, 1))
    q_T = np.tile(scene.q_T_target(), (2, 1))
    q_T[1, 0] += 0.6
    path = write_video(tmp_path / "m.mp4", t, q_V, q_T, fps=2, width=320, height=180)
    cap = cv2.VideoCapture(str(path))
    first, last = cap.read()[1], [cap.read() for _ in range(2)][-1][1]
    assert np.abs(first.astype(int) - last.astype(int)).mean() > 1.0


@pytest.mark.parametrize(
    "name, video, match",
    [
        ("siso-tool-case1", "x.mp4", "siso-tool-case1 moves no robot to film"),
        ("tool-scenario-1", "x.gif", r"must end in one of \['.avi', '.mp4'\]"),
    ],
)
def test_video_is_refused_before_the_run(tmp_path, name, video, match):
    with pytest.raises(InvalidArgumentError, match=match):
        vsdrake.run(name, out=tmp_path / "o", video=tmp_path / video)
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_camera_search_records_its_path_and_can_be_filmed(tmp_path):
    """camera-search (library driver) replays its path kinematically: a recording with the nodes' path drawn, and
    the motion --video films (write_video itself is tested above on a short motion)."""
    from vsdrake.cli import check_video
    from vsdrake.scenarios.registry import get_scenario

    result = vsdrake.run("camera-search", out=tmp_path / "s", meshcat=Meshcat(), baselines=False, energy_bound=2.0)
    cmds = commands((tmp_path / "s" / "recording.html").read_text())
    assert "/annotations/path" in {c.get("path") for c in cmds if c.get("type") == "set_object"}
    m, path = result.motion, result.metrics["path"]
    assert m["q_V"].shape == (len(m["t"]), 6) and len(m["t"]) > len(path)
    assert np.allclose(m["q_V"][0], m["q_V"][1])  # it holds at the start node, then moves to the next
    assert not np.allclose(m["q_V"][0], m["q_V"][-1])
    check_video(tmp_path / "s.mp4", get_scenario("camera-search"))  # accepted


def test_siso_meshcat_is_refused_before_a_server_starts(monkeypatch, capsys):
    from vsdrake import cli

    started = []
    monkeypatch.setattr("pydrake.geometry.StartMeshcat", lambda: started.append(1))
    with pytest.raises(SystemExit) as e:
        cli.main(["run", "siso-tool-case1", "--meshcat"])
    assert e.value.code == 2 and not started
    assert "has no Meshcat visualisation (a SISO model); drop --meshcat" in capsys.readouterr().err
