"""Rendering only the tracking windows (WindowedStereoRender, ``render_windows``; the speed issue, item 3).

A window is rendered by a camera of its size whose principal point is the rig's minus the window origin:
the same rays through the same pixel centres, so the window should be the full render's pixels. Measured
(drake 1.51, RenderEngineVtk, 1080p, the tool target): it is, except ~0.02 % of the kept pixels (24 of
112 288 left, 10 of 99 032 right) that differ by one grey level: the window's projection matrix is not the
full frame's, and VTK's float32 shading rounds a few pixels the other way. FXAA's screen-space filter
changes pixels up to ~6 px from a render's border (measured); the renders are padded by 8 px and only
their interior kept. With the pixel-area integrated windows (k = 5, the default) the detector reads
point-sampled pixels only for its candidate search around the integrated windows, so its features are
the full frame's to the last bit; on point-sampled frames (k = 1, the circle fit) the one-level
differences move a centre by up to ~1e-3 px (measured 0.0008 px, against the circle fit's 0.07-0.22 px
error).
"""

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.diagrams.rendered_features import sphere_detector_params
from vsdrake.diagrams.scene import set_scene_positions
from vsdrake.diagrams.stereo_rig import LENSES, build_stereo_rig
from vsdrake.errors import VsdrakeError
from vsdrake.maps import ToolModel, VisualModel, h_map, psi
from vsdrake.models.scene import load_scene
from vsdrake.scenarios import mimo
from vsdrake.systems.vision import FeaturesFromImages
from vsdrake.vision.detection import REFERENCE_MARKERS, TOOL_MARKERS, DetectorParams, detect_stereo_features

MARKERS = REFERENCE_MARKERS + TOOL_MARKERS


@pytest.fixture(scope="module")
def frames():
    """The windowed and full chains at the tool target, k = 5, the prediction 0.3 px off the truth."""
    scene = load_scene()
    q_V, q_T = scene.q_V_nominal(), scene.q_T_target()
    truth = np.concatenate([psi(q_V, VisualModel.from_scene(scene)), h_map(q_T, ToolModel.from_scene(scene))])
    params = sphere_detector_params(scene.marker_diameter)
    detector = FeaturesFromImages(MARKERS, truth, ZED2, params, roi=True)
    diagram = build_stereo_rig(scene, supersample=5, render_windows=detector)
    context = diagram.CreateDefaultContext()
    set_scene_positions(diagram, context, q_V=q_V, q_T=q_T)
    predicted = truth + 0.3
    diagram.GetInputPort("predicted_features").FixValue(context, predicted)

    def images(port):
        return [np.array(diagram.GetOutputPort(f"{lens}.{port}").Eval(context).data[:, :, :3]) for lens in LENSES]

    windowed_render = diagram.GetSubsystemByName("windowed_render")
    sub = windowed_render.GetMyContextFromRoot(context)
    point = [
        np.array(windowed_render.GetOutputPort(f"{s}_rgb_image").Eval(sub).data[:, :, :3]) for s in ("left", "right")
    ]
    full_point = []
    for lens in LENSES:
        sensor = diagram.GetSubsystemByName(lens)
        full_point.append(np.array(sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(context)).data))
    return dict(
        truth=truth,
        predicted=predicted,
        params=params,
        regions=windowed_render.regions(predicted),
        windowed=images("rgb_image"),
        full=images("full_rgb_image"),
        point=point,
        full_point=[f[:, :, :3] for f in full_point],
        stats=dict(windowed_render.stats),
    )


def _kept(regions, lens, shape):
    keep = np.zeros(shape, bool)
    for (x0, y0, x1, y1), _ in regions[lens]:
        keep[y0:y1, x0:x1] = True
    return keep


def test_windows_are_the_full_render_where_the_detector_reads(frames):
    assert frames["stats"]["full_frames"] == 0 and frames["stats"]["renders"] >= 2
    for lens in (0, 1):
        keep = _kept(frames["regions"], lens, frames["point"][lens].shape[:2])
        assert keep.mean() < 0.07  # ~5 % of the 1080p frame is rendered
        for windowed, full in ((frames["point"], frames["full_point"]), (frames["windowed"], frames["full"])):
            d = np.abs(windowed[lens].astype(int) - full[lens])[keep]
            differing = np.any(d > 0, axis=1)
            assert differing.mean() <= 1e-3  # measured 2e-4: float32 shading, one grey level
            assert d.max() <= 1
        assert not np.any(frames["point"][lens][~keep])  # nothing else is rendered: black


def test_windowed_detection_is_the_full_frame_detection(frames):
    calls = []

    def full_frames():
        calls.append(1)
        return frames["full"]

    args = (MARKERS, frames["predicted"], ZED2, frames["params"])
    windowed = detect_stereo_features(*frames["windowed"], *args, roi=True, full_frames=full_frames)
    full = detect_stereo_features(*frames["full"], *args, roi=True)
    assert windowed.valid.all() and full.valid.all() and not calls
    np.testing.assert_allclose(windowed.features, full.features, rtol=0, atol=1e-9)  # measured: bit-equal
    assert np.abs(full.features - frames["truth"].reshape(-1, 3)).max() < 0.1  # and the detection is a good one
    # point-sampled frames and the circle fit (supersample = 1)
    circle = DetectorParams(marker_diameter=frames["params"].marker_diameter, refine="circle")
    a = detect_stereo_features(*frames["point"], MARKERS, frames["predicted"], ZED2, circle, roi=True)
    b = detect_stereo_features(*frames["full_point"], MARKERS, frames["predicted"], ZED2, circle, roi=True)
    assert a.valid.all() and b.valid.all()
    assert np.abs(a.features - b.features).max() <= 5e-3  # measured 0.0008 px


def test_a_marker_lost_in_its_window_is_found_on_the_full_frame(frames):
    predicted = frames["predicted"].copy()
    predicted[12:14] += 40.0  # I2 predicted 40 px right of where it is: outside its 24 px window
    calls = []

    def full_frames():
        calls.append(1)
        return frames["full"]

    args = (MARKERS, predicted, ZED2, frames["params"])
    windowed = detect_stereo_features(*frames["windowed"], *args, roi=True, full_frames=full_frames)
    full = detect_stereo_features(*frames["full"], *args, roi=True)
    assert calls == [1]  # the full frames were fetched, once
    np.testing.assert_array_equal(windowed.valid, full.valid)
    np.testing.assert_allclose(windowed.features, full.features, rtol=0, atol=1e-9, equal_nan=True)


def test_the_closed_loop_through_windows_is_the_full_frame_loop():
    """tool-scenario-1 rendered, two frames (t = 0, 1/30 s): every metric the same with and without windows."""
    runs = [mimo.run("tool-scenario-1", features="rendered", duration=0.04, render_windows=rw) for rw in (True, False)]
    timing = {"wall_time_s", "real_time_factor"}
    for key in set(runs[0]) | set(runs[1]):
        if key not in timing and key != "render_windows":
            assert runs[0].get(key) == runs[1].get(key), key


def test_render_windows_is_checked():
    with pytest.raises(VsdrakeError, match="render_windows: expected true or false"):
        mimo.run("tool-scenario-1", features="rendered", duration=0.01, render_windows="yes")
    with pytest.raises(VsdrakeError, match="render_windows applies to features='rendered' only"):
        mimo.run("tool-scenario-1", duration=0.01, render_windows=True)
    with pytest.raises(VsdrakeError, match="render_windows cannot be used with average_frames > 1"):
        mimo.run("visual-scenario-1", features="rendered", duration=0.01, render_windows=True, average_frames=3)
