"""Model <-> render agreement: detected [u_l, u_r, v] of the VTK-rendered markers against the
analytic maps (vsdrake.camera / vsdrake.maps) at seeded random poses, and detection under noise.

Issue "Vision", "Must show": <= 0.25 px RMS over >= 20 poses (goal 0.1 px); triangulated
positions within stated millimetres at 1-2 m; all markers found in >= 99 % of frames at
sigma = 2, 5, 10 with no false markers; centre error RMS against sigma and against N averaged frames.
"""

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.vision import REFERENCE_MARKERS, TOOL_MARKERS, add_image_noise, average_images, detect_stereo_features

MARKERS = REFERENCE_MARKERS + TOOL_MARKERS  # R1..R3 red, I1..I3 green (I3: the optional off-axis marker)


def _detect_all(renderer, poses, camera=ZED2, **kw):
    nominal = renderer.features(renderer.scene.q_V_nominal(), renderer.q_T_hover)[0]
    dets = [detect_stereo_features(r.left, r.right, MARKERS, nominal, camera, **kw) for r in poses]
    return dets, np.array([d.features for d in dets]), np.array([r.truth for r in poses])


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def test_detected_features_match_the_analytic_model(renderer, poses):
    assert len(poses) >= 20
    dets, found, truth = _detect_all(renderer, poses)
    assert all(d.valid.all() for d in dets), [d.status for d in dets if not d.valid.all()]
    err = found - truth  # (poses, 6 markers, [u_l, u_r, v]), pixels
    rms = _rms(err)
    per_marker = np.sqrt(np.mean(err**2, axis=(0, 2)))
    print(
        f"\nmodel<->render over {len(poses)} poses x 6 markers: RMS {rms:.3f} px (goal 0.1), max {np.abs(err).max():.2f} px"
    )
    print("  per marker RMS (R1 R2 R3 I1 I2 I3):", np.round(per_marker, 3))
    print("  per coordinate RMS (u_l u_r v):", np.round(np.sqrt(np.mean(err**2, axis=(0, 1))), 3))
    print("  mean signed (u_l u_r v):", np.round(err.mean(axis=(0, 1)), 3))
    assert rms <= 0.25  # the requirement
    assert np.abs(err).max() <= 1.0
    # No systematic half-pixel offset: the rig compensates VTK's principal point (errata V1).
    assert np.all(np.abs(err.mean(axis=(0, 1))) <= 0.08)


def test_triangulated_markers_match_within_millimetres(renderer, poses):
    dets, found, truth = _detect_all(renderer, poses)
    p_true = np.array([r.p_C for r in poses])
    assert 1.5 <= p_true[..., 2].min() and p_true[..., 2].max() <= 2.3  # the scene's depths: 1.6 .. 2.2 m
    p_found = ZED2.triangulate(found)
    err_mm = 1000 * (p_found - p_true)
    rms_xyz = np.sqrt(np.mean(err_mm**2, axis=(0, 1)))
    norm = np.linalg.norm(err_mm, axis=-1)
    # First-order prediction: sigma_Z = Z^2 sigma_d / (f b); with the measured disparity error.
    d_err = (found[..., 0] - found[..., 1]) - (truth[..., 0] - truth[..., 1])
    z = p_true[..., 2]
    predicted_z = np.sqrt(np.mean((z**2 / (ZED2.f_u * ZED2.baseline) * d_err * 1000) ** 2))
    print(
        f"\ntriangulation at Z = {z.min():.2f} .. {z.max():.2f} m: RMS (X, Y, Z) = {np.round(rms_xyz, 2)} mm, "
        f"|error| RMS {np.sqrt(np.mean(norm**2)):.2f} mm, max {norm.max():.2f} mm; "
        f"disparity error RMS {_rms(d_err):.3f} px -> Z RMS {predicted_z:.2f} mm predicted"
    )
    assert rms_xyz[0] <= 1.0 and rms_xyz[1] <= 1.0  # lateral: sub-millimetre
    assert rms_xyz[2] <= 5.0  # depth: the stereo baseline's weak direction
    assert norm.max() <= 15.0
    assert rms_xyz[2] == pytest.approx(predicted_z, rel=0.05)


def test_half_resolution_rig_agrees_too(renderer):
    # 960 x 540 (ZED2.scaled): markers image at ~3 px diameter; the accuracy is stated in that image's pixels.
    half = type(renderer)(ZED2.scaled(960, 540))  # conftest.Renderer at half resolution
    poses = half.random_poses(6, seed=7)
    nominal = half.features(half.scene.q_V_nominal(), half.q_T_hover)[0]
    dets = [detect_stereo_features(r.left, r.right, MARKERS, nominal, half.camera) for r in poses]
    found = np.array([d.features for d in dets])
    truth = np.array([r.truth for r in poses])
    valid = np.array([d.valid for d in dets])
    rms = _rms((found - truth)[valid])
    print(f"\n960 x 540: {valid.mean() * 100:.0f} % of markers valid, RMS {rms:.3f} px (of the 960-px image)")
    assert valid.mean() >= 0.9
    assert rms <= 0.25


@pytest.mark.slow
@pytest.mark.parametrize("sigma", [2.0, 5.0, 10.0])
def test_detection_under_noise(renderer, poses, sigma):
    """100 noisy stereo frames per sigma over 4 poses: 20 full-frame detections on fully noisy
    frames, then 80 tracked (ROI) detections with noise on the band of rows that holds the markers
    (the tracker reads nothing else; this keeps the test fast)."""
    rng = np.random.default_rng(int(sigma * 100))
    found = total = 0
    false_markers = 0
    errors = []
    for k in range(100):
        r = poses[k % 4]
        full_frame = k < 20
        if full_frame:
            left, right = add_image_noise(r.left, sigma, rng), add_image_noise(r.right, sigma, rng)
        else:
            v0, v1 = int(r.truth[:, 2].min()) - 60, int(r.truth[:, 2].max()) + 60
            left, right = r.left.copy(), r.right.copy()
            left[v0:v1] = add_image_noise(r.left[v0:v1], sigma, rng)
            right[v0:v1] = add_image_noise(r.right[v0:v1], sigma, rng)
        det = detect_stereo_features(left, right, MARKERS, r.truth, ZED2, roi=not full_frame)
        total += 1
        found += bool(det.valid.all())
        ok = det.valid
        errors.append(np.where(ok[:, None], det.features - r.truth, np.nan))
        # A "false marker" is a reported feature more than 2 px from its marker.
        false_markers += int(np.sum(np.abs(det.features[ok] - r.truth[ok]) > 2.0))
        if full_frame:  # and no colour candidate away from the markers anywhere in the frame
            for colour, (cl, cr) in det.candidates.items():
                for cand, col in ((cl, 0), (cr, 1)):
                    d = np.hypot(cand[:, None, 0] - r.truth[None, :, col], cand[:, None, 1] - r.truth[None, :, 2])
                    false_markers += int(np.sum(d.min(axis=1) > 3.0))
    rms = float(np.sqrt(np.nanmean(np.square(errors))))
    print(
        f"\nsigma = {sigma:g}: all 6 markers found in {found}/{total} frames, {false_markers} false markers, "
        f"centre error RMS {rms:.3f} px"
    )
    assert found >= 0.99 * total
    assert false_markers == 0
    assert rms <= 0.25


@pytest.mark.slow
def test_centre_error_falls_with_averaged_frames(renderer, poses):
    """Centre error RMS at sigma = 10 against N averaged frames (eq. 1.5): it falls towards
    the noise-free render error as N grows."""
    sigma, trials = 10.0, 6
    rng = np.random.default_rng(5)
    clean_err = []
    table = {}
    for N in (1, 4, 16):
        errs = []
        for t in range(trials):
            r = poses[t % 3]
            v0, v1 = int(r.truth[:, 2].min()) - 60, int(r.truth[:, 2].max()) + 60
            frames = []
            for img in (r.left, r.right):
                band = average_images([add_image_noise(img[v0:v1], sigma, rng) for _ in range(N)])
                out = img.astype(float)
                out[v0:v1] = band
                frames.append(out)
            det = detect_stereo_features(frames[0], frames[1], MARKERS, r.truth, ZED2, roi=True)
            assert det.valid.all()
            errs.append(det.features - r.truth)
            if N == 1:
                clean = detect_stereo_features(r.left, r.right, MARKERS, r.truth, ZED2, roi=True)
                clean_err.append(clean.features - r.truth)
        table[N] = float(np.sqrt(np.mean(np.square(errs))))
    floor = float(np.sqrt(np.mean(np.square(clean_err))))
    # The noise-induced part, sqrt(rms^2 - floor^2), should fall like 1/sqrt(N).
    noise_part = {N: np.sqrt(max(table[N] ** 2 - floor**2, 0.0)) for N in table}
    print(
        f"\nsigma = 10: centre error RMS vs N averaged frames {table} (noise-free {floor:.3f} px); "
        f"noise part {dict((k, round(v, 3)) for k, v in noise_part.items())}"
    )
    assert table[1] > table[4] > table[16] >= floor - 0.01
    assert noise_part[16] <= 0.5 * noise_part[1]
