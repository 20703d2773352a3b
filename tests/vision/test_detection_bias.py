"""Per-pose detection bias on rendered images (benchmarks/bench_detection.py, a small seeded set).

The perception issue's bounds, in 1080p pixels on noise-free renders, per pose:
every coordinate of every marker <= 0.05 px RMS over poses; the disparity error <= 0.035 px RMS
and <= 0.07 px at 95 % of the poses. Measured on 120 poses (docs/errata.md V10): the
silhouette centre on pixel-area integrated windows (k = 5) gives 0.01-0.02 px on R1..R3.
Point-sampled renders cannot: their silhouette is a 0/1 pattern consistent with centres
+-0.2 px apart, and both the circle fit (today's loop) and the silhouette centre on them
stay at 0.07-0.18 px. The pose set has the reference scene's tool markers (the
"constellation": three off-axis markers, nothing in front of them). A second set with the
dissertation's layout (scene.TOOL_LAYOUTS["dissertation"] plus its off-axis I3, the same seed)
shows its on-shaft I1, I2 partly hidden by the shaft (median visible fraction ~0.7) and
biased by ~0.8 px in v: that layout is flagged, not passed (docs/errata.md V10, V11).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import bench_detection as bench  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pose_set():
    """The reference scene: the constellation layout."""
    ps = bench.PoseSet(12, seed=3, k=5, n_bolts=2)
    assert ps.layout == "constellation"
    return ps


@pytest.fixture(scope="module")
def dissertation_pose_set():
    """Section 6.1's two on-axis markers I1, I2 (with the optional off-axis I3)."""
    return bench.PoseSet(12, seed=3, k=5, n_bolts=2, layout="dissertation")


@pytest.fixture(scope="module")
def tables(pose_set):
    out = {}
    for method in ("circle", "silhouette-k1", "silhouette-k5", "sphere-k5"):
        errors = np.array([bench.detect(p, method) - p["truth"] for p in pose_set.poses])
        out[method] = bench.error_table(pose_set.poses, errors)
    return out


def test_pose_set_spans_the_stated_geometry(pose_set):
    assert len(pose_set.poses) == 12
    tool_distance = np.array([np.linalg.norm(p["p_C"][3:], axis=1) for p in pose_set.poses])
    assert tool_distance.min() >= 1.2 and tool_distance.max() <= 2.4
    bolts = np.array([p["bolt"] for p in pose_set.poses])
    assert len(np.unique(bolts[:, 0])) == 2  # two random bolt positions


def _assert_per_pose_bounds(r):
    """The perception issue's per-pose bounds on one marker's error table (12 poses, all found)."""
    assert r["poses"] == 12 and r["valid_fraction"] == 1.0
    assert max(r["rms_u_l"], r["rms_u_r"], r["rms_v"]) <= 0.05
    assert r["disparity_rms"] <= 0.035
    assert r["disparity_p95"] <= 0.07


@pytest.mark.parametrize("marker", ["R1", "R2", "R3"])
def test_integrated_windows_meet_the_per_pose_bounds(tables, marker):
    r = tables["silhouette-k5"][marker]
    _assert_per_pose_bounds(r)
    assert max(abs(r["mean_u_l"]), abs(r["mean_u_r"]), abs(r["mean_v"])) <= 0.02  # unbiased


@pytest.mark.parametrize("marker", ["R1", "R2", "R3", "I1", "I2", "I3"])
def test_sphere_fit_meets_the_per_pose_bounds_on_every_marker(tables, marker):
    # The loop's detector (refine="sphere", the constellation tool). Every marker is found: a near marker of
    # ~9 px (I3 at 1.39 m on pose 9) was once dropped as a "rectangle" by the candidate filter.
    _assert_per_pose_bounds(tables["sphere-k5"][marker])


@pytest.mark.parametrize("method", ["circle", "silhouette-k1"])
def test_point_sampled_renders_stay_above_the_bounds(tables, method):
    # The floor of a 0/1 silhouette (~0.08 px RMS): no estimator on these images meets 0.05 px on every marker.
    worst = max(
        max(tables[method][m]["rms_u_l"], tables[method][m]["rms_u_r"], tables[method][m]["rms_v"])
        for m in ("R1", "R2", "R3")
    )
    assert 0.05 < worst < 0.3


def test_on_shaft_markers_are_occluded_and_biased(dissertation_pose_set):
    visible = np.array([p["visible"] for p in dissertation_pose_set.poses])
    assert np.median(visible[:, 3]) < 0.85 and np.median(visible[:, 4]) < 0.85  # I1, I2 behind the shaft
    errors = np.array([bench.detect(p, "silhouette-k5") - p["truth"] for p in dissertation_pose_set.poses])
    assert np.nanmax(np.sqrt(np.nanmean(errors[:, 3:5] ** 2, axis=0))) > 0.3  # far above the 0.05 px bound


def test_constellation_markers_are_not_occluded(pose_set):
    # No shaft or arm in front of I1..I3: every disc is rendered whole in both lenses at every pose
    # (the label-image count over the analytic disc area; pixelation alone gives +-10 %).
    visible = np.array([p["visible"] for p in pose_set.poses])
    print(
        f"\nconstellation I1..I3 visible fraction: median {np.round(np.median(visible[:, 3:], axis=0), 3)}, "
        f"min {np.round(visible[:, 3:].min(axis=0), 3)}"
    )
    assert visible[:, 3:].min() >= 0.9


def test_an_off_centre_window_biases_the_window_path_toward_its_centre():
    """Why the windows follow the last detection (docs/errata.md V11, part 6).

    At the tool target, with the windows centred on the true markers (k = 5), the tool markers'
    coordinates are within 0.03 px; with every window 6 px off (what Table 7.1's d_q does to
    the model's prediction), each moves ~0.08-0.12 px toward the window centre: the turned virtual
    camera's ray grid is not phase-aligned with the sensor's pixels, and the phase drifts across
    the window (measured ~0.45 / k px at 6 px: 0.15 at k = 3, 0.09 at k = 5, 0.05 at k = 8).
    """
    from dataclasses import replace

    from vsdrake.camera import ZED2

    scene = bench.load_scene()
    scene = replace(scene, tool=replace(scene.tool, use_third_marker=True))
    diagram = bench.build_stereo_rig(scene, camera=ZED2, supersample=5, supersample_markers=len(bench.MARKERS))
    context = diagram.CreateDefaultContext()
    q_V, q_T = scene.q_V_nominal(), scene.q_T_target()
    truth = np.vstack(
        [
            bench.psi(q_V, bench.VisualModel.from_scene(scene)).reshape(-1, 3),
            bench.h_map(q_T, bench.ToolModel.from_scene(scene, q_V=q_V)).reshape(-1, 3),
        ]
    )
    bench.set_scene_positions(diagram, context, q_V=q_V, q_T=q_T)
    errors = {}
    for offset in (0.0, 6.0):
        diagram.GetInputPort("predicted_features").FixValue(context, (truth + offset).ravel())
        images = {
            lens: np.array(diagram.GetOutputPort(f"{lens}.rgb_image").Eval(context).data[:, :, :3])
            for lens in bench.LENSES
        }
        errors[offset] = (bench.detect({"images": images, "truth": truth}, "sphere-k5") - truth)[3:]  # I1..I3
    assert np.abs(errors[0.0]).max() <= 0.03
    assert np.all(errors[6.0] >= 0.04) and np.all(errors[6.0] <= 0.15)
