"""Which pixels the tracking detector reads, and the renders that cover them (vsdrake.vision.render_windows).

Pure geometry, no renderer: the regions hold every crop ``find_marker_candidates`` takes around a prediction
(its own formula) widened by the sphere fit's reach; every render contains the principal point (Drake's
CameraInfo refuses it outside) and keeps only its interior by the FXAA pad; merging never increases the
rendered area plus the per-render overhead.
"""

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.errors import InvalidArgumentError
from vsdrake.vision.render_windows import detector_read_regions, render_rectangles, sphere_fit_read_margin

PRED = np.array([[1141.1, 1070.8, 665.4], [1111.9, 1052.9, 463.0], [831.2, 767.0, 555.3]])
C = (960.0, 540.0)  # the 1080p rig's CameraInfo principal point (c + 1/2, docs/errata.md V1)


def _inside(inner, outer):
    return inner[0] >= outer[0] and inner[1] >= outer[1] and inner[2] <= outer[2] and inner[3] <= outer[3]


def test_regions_hold_the_detector_crops_and_the_sphere_fits_reach():
    regions = detector_read_regions(PRED, ["red"] * 3, ZED2, 24.0, 0.012)
    m = sphere_fit_read_margin(ZED2, 0.012)
    # the fit's window at the nearest admissible depth (0.8 min_depth): radius 15.4 px, twice its reach + rounding
    assert m == int(np.ceil(2 * (ZED2.f_u * 0.006 / (0.8 * ZED2.min_depth) + 2.5) + 4))
    for lens in (0, 1):
        assert len(regions[lens]) == 3
        for (u_l, u_r, v), r in zip(PRED, regions[lens]):
            u = (u_l, u_r)[lens]
            crop = (np.floor(u - 24), np.floor(v - 24), np.ceil(u + 24) + 1, np.ceil(v + 24) + 1)  # detection.py
            assert _inside(crop, r)
            assert r == (crop[0] - m, crop[1] - m, crop[2] + m, crop[3] + m)


def test_full_frame_when_the_detector_searches_it():
    assert detector_read_regions(PRED, ["red"] * 3, ZED2, 24.0, 0.012, roi=False) is None
    incomplete = PRED.copy()
    incomplete[1] = np.nan
    assert detector_read_regions(incomplete, ["red"] * 3, ZED2, 24.0, 0.012) is None
    # another colour's incomplete prediction: that colour is searched on the whole frame
    assert detector_read_regions(incomplete, ["red", "green", "red"], ZED2, 24.0, 0.012) is None
    with pytest.raises(InvalidArgumentError, match="one colour per marker"):
        detector_read_regions(PRED, ["red"], ZED2, 24.0, 0.012)


def test_a_window_off_the_image_is_skipped_like_the_detector_skips_it():
    pred = np.array([[3000.0, 2900.0, 540.0], [1000.0, 950.0, 540.0]])
    regions = detector_read_regions(pred, ["green"] * 2, ZED2, 24.0, 0.012)
    assert [len(r) for r in regions] == [1, 1]


def test_renders_contain_the_principal_point_and_keep_their_interior():
    regions = detector_read_regions(PRED, ["red"] * 3, ZED2, 24.0, 0.012)
    for lens in (0, 1):
        renders = render_rectangles(regions[lens], 1920, 1080, C, pad_px=8, overhead_px=8000)
        for keep, render in renders:
            x0, y0, x1, y1 = render
            assert 0 < C[0] - x0 < x1 - x0 and 0 < C[1] - y0 < y1 - y0
            assert _inside(keep, render)
            for k, r, lim in zip(keep, render, (0, 0, 1920, 1080)):
                assert abs(k - r) == 8 or r == lim  # padded by 8 px except at the image border
        for r in regions[lens]:  # every needed rectangle is kept by one render
            assert any(_inside(r, keep) for keep, _ in renders)


def test_merging_never_costs_more_than_separate_renders():
    def cost(renders, overhead):
        return sum((r[2] - r[0]) * (r[3] - r[1]) + overhead for _, r in renders)

    rects = [(1100, 600, 1200, 700), (1150, 650, 1250, 760), (100, 100, 200, 200)]
    for overhead in (0.0, 8000.0, 1e6):
        merged = render_rectangles(rects, 1920, 1080, C, overhead_px=overhead)
        separate = render_rectangles(rects, 1920, 1080, C, overhead_px=-1e12)  # never merges
        assert len(separate) == 3
        assert cost(merged, overhead) <= cost(separate, overhead)
    assert len(render_rectangles(rects, 1920, 1080, C, overhead_px=1e6)) == 1


def test_bad_principal_point_or_pad_is_refused():
    with pytest.raises(InvalidArgumentError, match="principal point"):
        render_rectangles([(0, 0, 10, 10)], 1920, 1080, (0.0, 540.0))
    with pytest.raises(InvalidArgumentError, match="pad_px"):
        render_rectangles([(0, 0, 10, 10)], 1920, 1080, C, pad_px=-1)
