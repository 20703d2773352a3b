"""Marker detection on synthetic stereo pairs (no renderer): sub-pixel accuracy, colour
separation, the epipolar and disparity constraints, identity assignment, and every bad input."""

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.vision import (
    REFERENCE_MARKERS,
    TOOL_MARKERS,
    DetectorParams,
    ImageFormatError,
    MarkerSpec,
    add_image_noise,
    assign_markers,
    colour_score,
    detect_stereo_features,
    find_marker_candidates,
    refine_center,
    stereo_pairs,
)

RED, GREEN, ORANGE = (230, 0, 0), (0, 220, 0), (242, 115, 13)
GREY = 150


def blank(camera=ZED2):
    return np.full((camera.height, camera.width, 3), GREY, np.uint8)


def draw_disc(img, u, v, r, colour, supersample=8):
    """An anti-aliased disc centred at (u, v) (pixel centres at integers), by supersampling."""
    x0, x1 = max(int(np.floor(u - r - 1)), 0), min(int(np.ceil(u + r + 2)), img.shape[1])
    y0, y1 = max(int(np.floor(v - r - 1)), 0), min(int(np.ceil(v + r + 2)), img.shape[0])
    offs = (np.arange(supersample) + 0.5) / supersample - 0.5
    ys, xs = np.mgrid[y0:y1, x0:x1]
    cover = np.zeros(ys.shape)
    for dy in offs:
        for dx in offs:
            cover += (xs + dx - u) ** 2 + (ys + dy - v) ** 2 <= r * r
    cover /= supersample**2
    patch = img[y0:y1, x0:x1].astype(float)
    patch = patch * (1 - cover[..., None]) + np.asarray(colour, float) * cover[..., None]
    img[y0:y1, x0:x1] = np.rint(patch).astype(np.uint8)
    return img


def stereo_scene(features, colours, r=3.3, camera=ZED2):
    left, right = blank(camera), blank(camera)
    for (ul, ur, v), c in zip(features, colours):
        draw_disc(left, ul, v, r, c)
        draw_disc(right, ur, v, r, c)
    return left, right


REF = np.array([[1141.1, 1070.8, 665.4], [1111.9, 1052.9, 463.0], [831.2, 767.0, 555.3]])
TOOL = np.array([[992.6, 926.4, 527.1], [991.9, 927.1, 546.0]])


def test_subpixel_centres_of_synthetic_discs():
    rng = np.random.default_rng(0)
    errs = []
    for _ in range(12):
        f = REF + rng.uniform(-0.5, 0.5, REF.shape) + [0, 0, 0]
        left, right = stereo_scene(f, [RED] * 3)
        det = detect_stereo_features(left, right, REFERENCE_MARKERS, REF, ZED2)
        assert det.valid.all()
        errs.append(det.features - f)
    rms = np.sqrt(np.mean(np.square(errs)))
    print(f"\nsynthetic 6.6 px discs: centre RMS {rms:.3f} px")
    assert rms <= 0.05


def test_refinement_beats_the_quantised_hough_centre():
    img = draw_disc(blank(), 500.37, 300.81, 3.3, RED)
    s = colour_score(img, "red").astype(float)
    for method, tol in (("circle", 0.05), ("centroid", 0.05)):
        u, v, r, used = refine_center(s, 500, 301, 3.3, method=method)
        assert used == method
        assert abs(u - 500.37) <= tol and abs(v - 300.81) <= tol
    assert r == pytest.approx(3.3, abs=0.6)


def test_circle_fit_ignores_an_occluding_shaft():
    # A grey shaft (the screwdriver) in front of the upper half of a green disc: the centroid of
    # what is left is ~1 px low, the robust circle fit is not.
    img = draw_disc(blank(), 700.2, 400.6, 3.4, GREEN)
    img[390:400, 699:702] = 128  # the shaft, 3 px wide, covering the disc down to v = 399.5
    s = colour_score(img, "green").astype(float)
    u_c, v_c, _, _ = refine_center(s, 700, 402, 3.4, method="centroid")
    u, v, _, used = refine_center(s, 700, 402, 3.4, method="circle")
    print(f"\noccluded disc: centroid error v {v_c - 400.6:+.2f} px, circle fit {v - 400.6:+.2f} px")
    assert used == "circle"
    assert v_c - 400.6 > 0.3
    assert abs(v - 400.6) <= 0.25 and abs(u - 700.2) <= 0.15


def test_colour_separates_reference_and_tool_markers_and_rejects_orange():
    left, right = stereo_scene(np.vstack([REF, TOOL]), [RED] * 3 + [GREEN] * 2)
    for img, du in ((left, 0.0), (right, -70.0)):  # an orange (robot-paint) blob in both images
        draw_disc(img, 1300 + du, 600, 3.3, ORANGE)
        img[200:230, 300:330] = RED  # and a red square: not a circle of the marker size
    det = detect_stereo_features(left, right, REFERENCE_MARKERS + TOOL_MARKERS[:2], np.vstack([REF, TOOL]), ZED2)
    assert det.valid.all(), det.status
    np.testing.assert_allclose(det.features, np.vstack([REF, TOOL]), atol=0.1)
    cl, cr = det.candidates["red"]
    assert len(cl) == 3 and len(cr) == 3  # the square and the orange disc are no candidates
    assert len(det.candidates["green"][0]) == 2


def test_identity_follows_the_prediction_under_a_large_common_shift():
    shift = np.array([60.0, 58.0, -45.0])  # a few degrees of camera motion
    left, right = stereo_scene(REF + shift, [RED] * 3)
    det = detect_stereo_features(left, right, REFERENCE_MARKERS, REF, ZED2)  # predicted: unshifted
    assert det.valid.all()
    np.testing.assert_allclose(det.features, REF + shift, atol=0.1)
    # The tool markers, 19 px apart, keep their order too.
    left, right = stereo_scene(TOOL + shift, [GREEN] * 2)
    det = detect_stereo_features(left, right, TOOL_MARKERS[:2], TOOL, ZED2)
    np.testing.assert_allclose(det.features, TOOL + shift, atol=0.1)


def test_missing_marker_is_flagged_not_replaced():
    left, right = stereo_scene(TOOL[:1], [GREEN])  # I2 not in the images
    det = detect_stereo_features(left, right, TOOL_MARKERS[:2], TOOL, ZED2)
    assert det.valid.tolist() == [True, False]
    assert det.status == ["ok", "missing"]
    assert np.all(np.isnan(det.features[1]))
    # Far from its prediction (> single_gate_px), a lone marker cannot be identified: both invalid.
    left, right = stereo_scene(TOOL[:1] + [100, 100, 0], [GREEN])
    det = detect_stereo_features(left, right, TOOL_MARKERS[:2], TOOL, ZED2)
    assert not det.valid.any() and np.all(np.isnan(det.features))


def test_missing_in_one_image_breaks_the_stereo_pair():
    left, right = stereo_scene(REF, [RED] * 3)
    right[:] = GREY  # nothing in the right image
    det = detect_stereo_features(left, right, REFERENCE_MARKERS, REF, ZED2)
    assert not det.valid.any() and det.status == ["missing"] * 3


def test_marker_at_the_image_edge_is_flagged():
    f = REF.copy()
    f[0] = [1918.5, 1850.0, 665.4]  # R1 cut by the right border of the left image
    left, right = stereo_scene(f, [RED] * 3)
    det = detect_stereo_features(left, right, REFERENCE_MARKERS, f, ZED2)
    assert det.status[0] in ("edge", "missing") and not det.valid[0]
    assert np.all(np.isnan(det.features[0]))
    assert det.valid[1:].all()


def test_ambiguous_layout_is_flagged():
    # Two green markers in the same place relative to the prediction: a swap fits as well.
    a = np.array([[900.0, 840.0, 500.0], [930.0, 870.0, 500.0]])
    left, right = stereo_scene(a, [GREEN] * 2)
    pred = np.array([[915.0, 855.0, 500.0], [915.0, 855.0, 500.0]])  # identical predictions
    det = detect_stereo_features(left, right, TOOL_MARKERS[:2], pred, ZED2)
    assert not det.valid.any()


def test_epipolar_and_disparity_constraints():
    cam = ZED2
    left = np.array([[1000.0, 500.0, 3, 30, 0], [1000.0, 700.0, 3, 30, 0]])
    right = np.array([[940.0, 500.4, 3, 30, 0], [940.0, 703.0, 3, 30, 0], [1010.0, 700.0, 3, 30, 0]])
    feats, index = stereo_pairs(left, right, cam)
    # (0, 0): |dv| = 0.4, d = 60 px -> kept; (1, 1): |dv| = 3 px -> rejected; (1, 2): negative disparity.
    assert index.tolist() == [[0, 0]]
    np.testing.assert_allclose(feats, [[1000.0, 940.0, 500.2]])
    # Disparity beyond the depth range (d = 20 px -> Z = 6 m > Z_max) is rejected too.
    assert len(stereo_pairs(left[:1], np.array([[980.0, 500.0, 3, 30, 0]]), cam)[0]) == 0


def test_assign_markers_prefers_the_most_markers_then_the_smallest_residual():
    pred = np.array([[100.0, 40.0, 50.0], [100.0, 40.0, 90.0], [160.0, 100.0, 70.0]])
    feats = pred[[2, 0, 1]] + [5.0, 5.0, 5.0]  # permuted and shifted
    which, status = assign_markers(feats, np.array([[0, 0], [1, 1], [2, 2]]), pred)
    assert which.tolist() == [1, 2, 0] and status == ["ok"] * 3
    # A wrong candidate that would need a 20 px residual is not used.
    feats2 = np.vstack([feats, [[300.0, 240.0, 300.0]]])
    which, _ = assign_markers(feats2, np.array([[0, 0], [1, 1], [2, 2], [3, 3]]), pred)
    assert which.tolist() == [1, 2, 0]
    # A marker without a prediction is never assigned.
    which, status = assign_markers(feats, np.array([[0, 0], [1, 1], [2, 2]]), np.vstack([pred[:2], [np.nan] * 3]))
    assert which[2] == -1 and status[2] == "missing"


def test_roi_tracking_gives_the_same_features_and_recovers_a_lost_marker():
    left, right = stereo_scene(np.vstack([REF, TOOL]), [RED] * 3 + [GREEN] * 2)
    markers = REFERENCE_MARKERS + TOOL_MARKERS[:2]
    pred = np.vstack([REF, TOOL])
    full = detect_stereo_features(left, right, markers, pred, ZED2)
    roi = detect_stereo_features(left, right, markers, pred + 3.0, ZED2, roi=True)
    assert roi.roi and roi.valid.all()
    np.testing.assert_allclose(roi.features, full.features, atol=1e-9)
    # A prediction 40 px off (beyond the 24 px window): found again on the full frame.
    far = pred.copy()
    far[0] += [40, 40, 0]
    again = detect_stereo_features(left, right, markers, far, ZED2, roi=True)
    assert again.valid.all()
    np.testing.assert_allclose(again.features, full.features, atol=1e-9)


def test_detection_under_noise_on_synthetic_discs():
    rng = np.random.default_rng(4)
    left, right = stereo_scene(REF, [RED] * 3)
    errs = []
    for _ in range(10):
        l, r = add_image_noise(left, 10.0, rng), add_image_noise(right, 10.0, rng)
        det = detect_stereo_features(l, r, REFERENCE_MARKERS, REF, ZED2, roi=True)
        assert det.valid.all()
        errs.append(det.features - REF)
    assert np.sqrt(np.mean(np.square(errs))) <= 0.25


@pytest.mark.parametrize(
    "image, match",
    [
        (np.zeros((1080, 1920), np.uint8), r"shape \(H, W, 3\) or \(H, W, 4\)"),
        (np.zeros((540, 960, 3), np.uint8), "image is 960 x 540 but the camera is 1920 x 1080"),
        (np.zeros((1080, 1920, 3), np.int32), "uint8 or float"),
        (np.zeros((1080, 1920, 3), bool), "uint8 or float"),
        (np.full((1080, 1920, 3), np.nan), "non-finite"),
    ],
)
def test_bad_images_raise(image, match):
    good = blank()
    with pytest.raises(ImageFormatError, match=match):
        detect_stereo_features(image, good, REFERENCE_MARKERS, REF, ZED2)


def test_bad_arguments_raise():
    good = blank()
    with pytest.raises(ValueError, match="predicted must hold"):
        detect_stereo_features(good, good, REFERENCE_MARKERS, REF[:2], ZED2)
    with pytest.raises(ValueError, match="non-empty sequence of MarkerSpec"):
        detect_stereo_features(good, good, [], REF, ZED2)
    with pytest.raises(ValueError, match=r"colour must be one of \['blue', 'green', 'red'\]"):
        MarkerSpec("X", "purple")
    with pytest.raises(ValueError, match=r"gate_fraction must be in \(0, 0.5\)"):
        DetectorParams(gate_fraction=0.6)
    with pytest.raises(ValueError, match=r"refine must be one of \['centroid', 'circle', 'silhouette', 'sphere'\]"):
        DetectorParams(refine="hough")
    with pytest.raises(ValueError, match="colour must be one of"):
        find_marker_candidates(good, "purple")
