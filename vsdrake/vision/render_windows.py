"""Which pixels of a frame the tracking detector reads, and how to render only those (the speed issue, item 3).

With ``roi=True`` :func:`~vsdrake.vision.detection.detect_stereo_features` reads, per marker and lens, the
crop of ``roi_half_size_px`` around the prediction, and the sphere fit reads a few pixels around each
candidate found in it; it searches the whole frame only when a colour's predictions are incomplete or a
marker is lost in its window. A frame in which only those regions are rendered therefore gives the same
detection as the full frame, and costs a fraction of it: ``RenderEngineVtk``'s time is proportional to
the pixel count (measured in drake 1.51: 1.6 ms at 60 x 60, 29 ms at 480 x 270, 412 ms at 1920 x 1080 on
the shared 2-core machine).

A region is rendered by a camera of the window's size whose principal point is the full camera's minus
the window origin: the same rays through the same pixel centres. Drake's ``CameraInfo`` refuses a
principal point outside the image, so every rendered rectangle is extended to contain the principal
point; rectangles are merged while one render of the union costs less than two (a render's fixed cost is
counted as ``overhead_px`` pixels). FXAA is a screen-space filter, so each render is padded by ``pad_px``
and only its interior is kept.

Pure numpy: :func:`detector_read_regions` and :func:`render_rectangles`.
"""

from __future__ import annotations

import numpy as np

from vsdrake.camera.stereo import StereoCamera
from vsdrake.errors import InvalidArgumentError

__all__ = ["detector_read_regions", "render_rectangles", "sphere_fit_read_margin"]


def sphere_fit_read_margin(camera: StereoCamera, marker_diameter: float) -> int:
    """Pixels beyond a tracking crop that the detector may read (sphere fit around a candidate in the crop).

    The fit's coverage window reaches ceil(r + 2.5 + 2) px from its centre, r the marker radius at the
    pair's depth; a pair's disparity is at most 1.25 f b / min_depth (``stereo_pairs``), so
    r <= f D / (2 * 0.8 min_depth). The second attempt is centred on the first fit, which can have moved
    by up to r + 2.5 (the fit's own bound). Rounding adds a pixel on each step.
    """
    r_max = camera.f_u * marker_diameter / (2 * 0.8 * camera.min_depth)
    r_out = r_max + 2.5
    return int(np.ceil(2 * r_out + 2 + 2))


def detector_read_regions(
    predicted,
    colours,
    camera: StereoCamera,
    roi_half_size_px: float,
    marker_diameter: float,
    *,
    roi: bool = True,
):
    """The rectangles (x0, y0, x1, y1), end exclusive, of each lens that the tracking detector may read.

    Parameters
    ----------
    predicted : array (3n,) or (n, 3)
        The detector's ``predicted_features`` ([u_l, u_r, v] per marker, rig pixels).
    colours : sequence of str
        Each marker's colour (the detector groups by colour).
    camera : StereoCamera
        The rig's intrinsics (image size; ``roi_half_size_px`` is for 1080p and scales with the width).
    roi_half_size_px, marker_diameter : float
        ``DetectorParams.roi_half_size_px`` and ``marker_diameter``.
    roi : bool
        The detector's ``roi``; False: it reads the whole frame.

    Returns
    -------
    (left, right) lists of rectangles, or None when the detector searches the whole frame from the start
    (no ROI, or a colour with an incomplete prediction: :func:`detect_stereo_features`).
    """
    pred = np.asarray(predicted, float).reshape(-1, 3)
    colours = list(colours)
    if len(colours) != len(pred):
        raise InvalidArgumentError(f"colours must name one colour per marker ({len(pred)}); got {len(colours)}")
    if not roi:
        return None
    for colour in dict.fromkeys(colours):
        if not np.all(np.isfinite(pred[[k for k, c in enumerate(colours) if c == colour]])):
            return None
    W, H = int(camera.width), int(camera.height)
    half = roi_half_size_px * camera.width / 1920.0
    margin = sphere_fit_read_margin(camera, marker_diameter)
    out = ([], [])
    for u_l, u_r, v in pred:
        for lens, u in enumerate((u_l, u_r)):
            # the crop of find_marker_candidates, widened by what the sphere fit may read
            x0, x1 = int(max(np.floor(u - half), 0)), int(min(np.ceil(u + half) + 1, W))
            y0, y1 = int(max(np.floor(v - half), 0)), int(min(np.ceil(v + half) + 1, H))
            if x1 - x0 < 3 or y1 - y0 < 3:
                continue  # the detector skips such a window
            out[lens].append((max(x0 - margin, 0), max(y0 - margin, 0), min(x1 + margin, W), min(y1 + margin, H)))
    return out


def _area(r):
    return max(r[2] - r[0], 0) * max(r[3] - r[1], 0)


def _union(a, b):
    return (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))


def render_rectangles(rects, width: int, height: int, center, *, pad_px: int = 8, overhead_px: float = 8000.0):
    """Renders that cover ``rects``: a list of (keep, render) rectangles (x0, y0, x1, y1), end exclusive.

    ``keep`` holds the pixels to copy (interior of ``render`` by ``pad_px``, except at the image border,
    where the full frame has the same border); ``render`` contains the principal point ``center``
    (c_x, c_y of the ``CameraInfo``, strictly inside: Drake refuses it otherwise). Rectangles are merged
    greedily while the union's area is below the two areas plus ``overhead_px`` (a render's fixed cost in
    pixels).
    """
    cx, cy = (float(c) for c in center)
    if not (0 < cx < width and 0 < cy < height):
        raise InvalidArgumentError(f"principal point {center} must lie inside the {width} x {height} image")
    pad = int(pad_px)
    if pad < 0:
        raise InvalidArgumentError(f"pad_px must be >= 0; got {pad_px!r}")
    keep = []
    for x0, y0, x1, y1 in rects:
        x0, y0 = max(int(x0), 0), max(int(y0), 0)
        x1, y1 = min(int(x1), width), min(int(y1), height)
        if x1 <= x0 or y1 <= y0:
            continue
        # contain the principal point, one pixel clear of it on each side
        keep.append(
            (
                min(x0, int(np.floor(cx - 1))),
                min(y0, int(np.floor(cy - 1))),
                max(x1, int(np.ceil(cx + 1))),
                max(y1, int(np.ceil(cy + 1))),
            )
        )

    def padded(r):
        return (max(r[0] - pad, 0), max(r[1] - pad, 0), min(r[2] + pad, width), min(r[3] + pad, height))

    merged = True
    while merged and len(keep) > 1:
        merged = False
        best = None
        for i in range(len(keep)):
            for j in range(i + 1, len(keep)):
                u = _union(keep[i], keep[j])
                gain = _area(padded(keep[i])) + _area(padded(keep[j])) + overhead_px - _area(padded(u))
                if gain > 0 and (best is None or gain > best[0]):
                    best = (gain, i, j, u)
        if best is not None:
            _, i, j, u = best
            keep = [r for k, r in enumerate(keep) if k not in (i, j)] + [u]
            merged = True
    return [(r, padded(r)) for r in keep]
