"""Fiducial detection in a rectified stereo pair (section 3.2.4, eqs. 3.31-3.33).

Pipeline, per image and per marker colour:

1. **Colour score** ``s = c - max(o1, o2) - k |o1 - o2|`` (c the marker's channel,
   o1, o2 the other two, k = ``chroma_penalty``). A pure red or green sphere over
   grey scores its full shading; grey scores <= 0 and orange (the IRB 4600's
   paint, G >> B) scores about 0 because of the ``|o1 - o2|`` term.
2. **Candidates**: the smoothed score is thresholded into a colour mask, and
   OpenCV ``HoughCircles`` (section 3.2.4's Hough transform, eq. 3.31) runs on
   the blurred mask. A connected mask blob is a candidate only if a Hough
   circle lies on it (so colour blobs that are not round are rejected), and
   two Hough circles on one blob count once.
3. **Sub-pixel refinement**: Hough centres are quantised to a pixel, so each
   candidate's centre is refined on a region of interest by a robust circle
   fit to the sub-pixel iso-contour of the score (rays from the blob's
   centroid). Edge points that lie well *inside* the fitted circle are
   dropped and the circle refitted: they are where an occluder (the screwdriver
   shaft runs through the on-axis markers I1, I2) cuts the disc, and a
   centroid would be biased there by ~0.9 px. A failed fit falls back to the
   score-weighted centroid.
4. **Stereo pairs**: a left and a right candidate of one colour pair up if
   their v agree within ``epipolar_tolerance_px`` (rectified pair) and the
   disparity u_l - u_r is positive and within the camera's depth range.
5. **Identities** are assigned against *predicted* features (the analytic
   model at a nominal or estimated pose, or the previous frame): among all
   one-to-one assignments of markers to stereo pairs, the one that explains
   the most markers with the smallest residual after removing a common image
   shift is kept, if every residual is below ``gate_fraction`` times the
   smallest predicted marker separation (then no other identity can fit as
   well). Any marker on which two admissible assignments disagree is flagged
   ambiguous.

Output: [u_l, u_r, v] per marker in :mod:`vsdrake.camera`'s convention
(pixel centres at integer coordinates, v = mean of the left and right v), and
a validity flag. A marker that is missing, ambiguous or cut by the image
border is invalid and its features are NaN: never a silently wrong coordinate.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from vsdrake.camera.stereo import ZED2, StereoCamera
from vsdrake.errors import InvalidArgumentError, VsdrakeError

__all__ = [
    "COLOURS",
    "MarkerSpec",
    "REFERENCE_MARKERS",
    "TOOL_MARKERS",
    "DetectorParams",
    "ImageFormatError",
    "StereoDetection",
    "as_rgb",
    "colour_score",
    "find_marker_candidates",
    "refine_center",
    "silhouette_center",
    "silhouette_coverage",
    "sphere_silhouette_fit",
    "sphere_image_centre_offset",
    "stereo_pairs",
    "assign_markers",
    "detect_stereo_features",
]

#: Sub-pixel methods of DetectorParams.refine.
_REFINE_METHODS = ("centroid", "circle", "silhouette", "sphere")

#: Marker colours and the RGB channel that carries each.
COLOURS = {"red": 0, "green": 1, "blue": 2}


class ImageFormatError(VsdrakeError, ValueError):
    """Raised for an image of the wrong shape or dtype."""


@dataclass(frozen=True)
class MarkerSpec:
    """A fiducial: its name (R1, I1, ...) and colour (a key of :data:`COLOURS`)."""

    name: str
    colour: str

    def __post_init__(self):
        if self.colour not in COLOURS:
            raise InvalidArgumentError(f"marker colour must be one of {sorted(COLOURS)}; got {self.colour!r}")


#: R1..R3: red reference markers (docs/scene.md).
REFERENCE_MARKERS = tuple(MarkerSpec(f"R{k}", "red") for k in (1, 2, 3))
#: I1..I3: green tool markers (I3 is the optional off-axis marker).
TOOL_MARKERS = tuple(MarkerSpec(f"I{k}", "green") for k in (1, 2, 3))


@dataclass(frozen=True)
class DetectorParams:
    """Tuning of the detector. Pixel sizes are for 1920 x 1080 and scale with the image width.

    Attributes
    ----------
    marker_diameter : float
        Sphere diameter D (m, eq. 4.63); with the camera's depth range it bounds
        the Hough radius: f D / (2 Z).
    score_threshold : float
        Colour-score level (grey levels) of the candidate mask.
    chroma_penalty : float
        k in the colour score.
    min_area_px : float
        Smallest mask blob (pixels at 1080p).
    hough_param1, hough_param2 : float
        Canny high threshold and accumulator threshold of ``cv2.HoughCircles``.
    epipolar_tolerance_px : float
        Largest |v_l - v_r| of a stereo pair.
    gate_fraction : float
        Identity gate as a fraction of the smallest predicted marker separation
        (< 0.5 makes the assignment unique).
    single_gate_px : float
        Gate for a colour with one marker, or for a marker found alone, where no
        common shift can be estimated (pixels at 1080p).
    max_shift_px : float or None
        Largest common shift between predicted and detected features (None: any).
    roi_half_size_px : float
        Half-size of the tracking windows around predictions (pixels at 1080p).
    edge_margin_px : float
        A candidate whose circle comes closer than this to the image border is
        flagged (its features are not trusted).
    max_candidates : int
        Largest number of candidates per colour and image kept (the biggest blobs).
    refine : {"circle", "centroid", "silhouette", "sphere"}
        Sub-pixel method: "circle" fits a circle to an iso-contour of the colour score;
        "silhouette" is the shading-free centroid of the marker's silhouette in the
        non-marker channels (:func:`silhouette_center`); "sphere" starts from it and,
        once the stereo pair gives the depth, fits the exact silhouette of the sphere
        at that depth to each lens's coverage (:func:`sphere_silhouette_fit`; robust to
        a mounting arm or shaft in the window). "silhouette" and "sphere" are the
        methods for pixel-area integrated images (:mod:`vsdrake.vision.supersampling`).
    contour_level : float
        Iso-contour of the circle fit, as a fraction of the blob's bright
        level. Low, because the VTK light is a directional headlight: off-axis
        spheres are shaded asymmetrically near their rim, and a high level would
        shift the contour (and the centre) outward by up to ~0.2 px.
    """

    marker_diameter: float = 0.012
    score_threshold: float = 50.0
    chroma_penalty: float = 2.0
    min_area_px: float = 4.0
    hough_param1: float = 100.0
    hough_param2: float = 3.0
    epipolar_tolerance_px: float = 1.5
    gate_fraction: float = 0.45
    single_gate_px: float = 30.0
    max_shift_px: float | None = None
    roi_half_size_px: float = 24.0
    edge_margin_px: float = 1.0
    max_candidates: int = 8
    refine: str = "circle"
    contour_level: float = 0.15

    def __post_init__(self):
        positive = ("marker_diameter", "score_threshold", "epipolar_tolerance_px", "single_gate_px", "roi_half_size_px")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InvalidArgumentError(f"DetectorParams.{name} must be > 0; got {v!r}")
        if not 0 < self.gate_fraction < 0.5:
            raise InvalidArgumentError(f"DetectorParams.gate_fraction must be in (0, 0.5); got {self.gate_fraction!r}")
        if self.refine not in _REFINE_METHODS:
            raise InvalidArgumentError(
                f"DetectorParams.refine must be one of {sorted(_REFINE_METHODS)}; got {self.refine!r}"
            )
        if self.max_shift_px is not None and not self.max_shift_px > 0:
            raise InvalidArgumentError(f"DetectorParams.max_shift_px must be > 0 or None; got {self.max_shift_px!r}")
        if int(self.max_candidates) < 1:
            raise InvalidArgumentError(f"DetectorParams.max_candidates must be >= 1; got {self.max_candidates!r}")


# ---------------------------------------------------------------------------------------------
# Images
# ---------------------------------------------------------------------------------------------
def as_rgb(image, camera: StereoCamera | None = None) -> np.ndarray:
    """Validate an (H, W, 3|4) uint8 or float (0..255) image; return its RGB channels.

    Accepts numpy arrays and Drake ``ImageRgba8U`` (``.data``).

    Raises
    ------
    ImageFormatError
        Wrong number of dimensions or channels, a size different from
        ``camera``'s, a non-numeric or boolean dtype, or non-finite values.
    """
    img = image.data if hasattr(image, "data") and not isinstance(image, np.ndarray) else image
    img = np.asarray(img)
    if img.dtype == bool or not (img.dtype == np.uint8 or np.issubdtype(img.dtype, np.floating)):
        raise ImageFormatError(f"image must be uint8 or float (grey levels 0..255); got dtype {img.dtype}")
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ImageFormatError(f"image must have shape (H, W, 3) or (H, W, 4) (RGB[A]); got {img.shape}")
    if camera is not None and img.shape[:2] != (int(camera.height), int(camera.width)):
        raise ImageFormatError(
            f"image is {img.shape[1]} x {img.shape[0]} but the camera is {camera.width} x {camera.height}"
        )
    rgb = img[..., :3]
    if rgb.dtype != np.uint8 and not np.all(np.isfinite(rgb)):
        raise ImageFormatError("image contains non-finite values (NaN or inf)")
    return rgb


def colour_score(rgb, colour: str, chroma_penalty: float = 2.0) -> np.ndarray:
    """s = c - max(o1, o2) - k |o1 - o2|, clipped at 0, shape (H, W).

    uint8 images give a uint8 score (OpenCV saturating arithmetic: fast), float
    images a float32 score.
    """
    if colour not in COLOURS:
        raise InvalidArgumentError(f"colour must be one of {sorted(COLOURS)}; got {colour!r}")
    ch = COLOURS[colour]
    o1, o2 = [c for c in range(3) if c != ch]
    x = np.asarray(rgb)
    dtype = np.uint8 if x.dtype == np.uint8 else np.float32
    planes = cv2.split(np.ascontiguousarray(x[..., :3], dtype=dtype))
    a, b, c = planes[ch], planes[o1], planes[o2]
    s = cv2.subtract(a, cv2.max(b, c))
    s = cv2.addWeighted(s, 1.0, cv2.absdiff(b, c), -float(chroma_penalty), 0.0)  # saturates for uint8
    return s if dtype == np.uint8 else np.maximum(s, 0.0, out=s)


# ---------------------------------------------------------------------------------------------
# Sub-pixel refinement
# ---------------------------------------------------------------------------------------------
def _weighted_centroid(win):
    w = np.asarray(win, float)
    total = w.sum()
    if total <= 0:
        return None
    yy, xx = np.indices(w.shape)
    return float((w * xx).sum() / total), float((w * yy).sum() / total)


def _fit_circle(x, y):
    """Algebraic (Kasa) fit refined by Gauss-Newton on the geometric distance; None if degenerate."""
    A = np.column_stack([x, y, np.ones_like(x)])
    try:
        sol = np.linalg.solve(A.T @ A, A.T @ (x * x + y * y))
    except np.linalg.LinAlgError:
        return None
    cx, cy = sol[0] / 2, sol[1] / 2
    r2 = sol[2] + cx * cx + cy * cy
    if not r2 > 0:
        return None
    r = np.sqrt(r2)
    for _ in range(5):
        dx, dy = x - cx, y - cy
        dist = np.hypot(dx, dy)
        if np.any(dist < 1e-9):
            return None
        J = np.column_stack([-dx / dist, -dy / dist, -np.ones_like(x)])  # d(dist - r)/d(cx, cy, r)
        try:
            step = np.linalg.solve(J.T @ J, -(J.T @ (dist - r)))
        except np.linalg.LinAlgError:
            return None
        cx, cy, r = cx + step[0], cy + step[1], r + step[2]
        if np.max(np.abs(step)) < 1e-5:
            break
    return cx, cy, r


#: Contour points this far (px) inside the fitted circle are an occluder's edge, not the disc's rim.
_INSIDE_TOL = 0.4


def refine_center(
    score, u0: float, v0: float, r0: float, *, method: str = "circle", n_rays: int = 32, level: float = 0.3
):
    """Sub-pixel centre of a marker blob in ``score`` near (u0, v0) with radius ~ ``r0``.

    Parameters
    ----------
    score : ndarray (H, W) float
        Colour score (a light blur is fine: it moves the contour outward, not the centre).
    u0, v0 : float
        Rough centre (pixels); r0 : rough radius (pixels).
    method : {"circle", "centroid"}

    Returns
    -------
    (u, v, r, method_used) or None if the blob has no score.
    """
    H, W = score.shape
    half = int(np.ceil(1.6 * r0 + 3))
    c0, r0i = int(round(u0)), int(round(v0))
    x0, x1 = max(c0 - half, 0), min(c0 + half + 1, W)
    y0, y1 = max(r0i - half, 0), min(r0i + half + 1, H)
    win = np.asarray(score[y0:y1, x0:x1], float)
    if win.size == 0 or win.max() <= 0:
        return None
    # Keep the component under the rough centre only (a neighbouring marker must not pull it).
    strong = (win > 0.25 * win.max()).astype(np.uint8)
    n, labels = cv2.connectedComponents(strong, connectivity=8)
    cy_i, cx_i = int(np.clip(r0i - y0, 0, win.shape[0] - 1)), int(np.clip(c0 - x0, 0, win.shape[1] - 1))
    lab = labels[cy_i, cx_i]
    if lab == 0:  # rough centre not on the blob: take the largest component
        counts = np.bincount(labels.ravel())
        counts[0] = 0
        lab = int(np.argmax(counts))
    grown = cv2.dilate((labels == lab).astype(np.uint8), np.ones((3, 3), np.uint8), iterations=2).astype(bool)
    win = np.where(grown, win, 0.0)
    c = _weighted_centroid(win)
    if c is None:
        return None
    cx, cy = c
    if method == "centroid":
        return x0 + cx, y0 + cy, float(np.sqrt(np.count_nonzero(win > 0.5 * win.max()) / np.pi)), "centroid"
    inner = win[win > 0.3 * win.max()]
    t = level * np.percentile(inner, 90)  # contour level: a fraction of the blob's bright level
    theta = np.arange(n_rays) * (2 * np.pi / n_rays)
    radii = np.arange(0.0, half + 0.5, 0.05)
    X = cx + np.cos(theta)[:, None] * radii
    Y = cy + np.sin(theta)[:, None] * radii
    prof = cv2.remap(
        win.astype(np.float32),
        X.astype(np.float32),
        Y.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    above = prof >= t
    # Outermost crossing from above to below t along each ray that starts on the blob.
    last = radii.size - 1 - np.argmax(above[:, ::-1], axis=1)
    good = above[:, 0] & (last + 1 < radii.size)
    rows = np.flatnonzero(good)
    i = last[rows]
    a_, b_ = prof[rows, i], prof[rows, i + 1]
    rc = radii[i] + (a_ - t) / np.maximum(a_ - b_, 1e-9) * (radii[1] - radii[0])
    px = cx + np.cos(theta[rows]) * rc
    py = cy + np.sin(theta[rows]) * rc
    fallback = (x0 + cx, y0 + cy, float(np.sqrt(np.count_nonzero(win > t) / np.pi)), "centroid")
    if px.size < max(8, n_rays // 3):
        return fallback
    keep = np.ones(px.size, bool)
    fit = None
    for _ in range(3):
        if np.count_nonzero(keep) < max(8, n_rays // 3):
            break
        fit = _fit_circle(px[keep], py[keep])
        if fit is None:
            break
        res = np.hypot(px - fit[0], py - fit[1]) - fit[2]
        new_keep = res > -_INSIDE_TOL  # points well inside the circle: an occluder's edge
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    if fit is None:
        return fallback
    fx, fy, fr = fit
    if not (0.4 * r0 < fr < 2.5 * r0 + 1) or np.hypot(fx - cx, fy - cy) > 0.75 * max(fr, 1.0):
        return fallback
    return x0 + float(fx), y0 + float(fy), float(fr), "circle"


#: Background levels (grey) below this give the silhouette no contrast: such pixels get no weight.
_MIN_BACKGROUND = 12.0


def silhouette_coverage(rgb, colour: str, uc: float, vc: float, r_out: float):
    """Coverage a = 1 - o / o_B of a marker's silhouette around (uc, vc) (see :func:`silhouette_center`).

    Returns (coverage, xx, yy): arrays over the window of pixels within ``r_out + 2`` of the
    centre, clipped to the image; coverage is NaN where the background has no contrast
    (o_B <= 12 grey levels) and for pixels farther than ``r_out`` from the centre. None if the
    window is empty.
    """
    ch = COLOURS[colour]
    img = np.asarray(rgb)
    H, W = img.shape[:2]
    half = int(np.ceil(r_out + 2))
    ci, ri = int(round(uc)), int(round(vc))
    x0, x1 = max(ci - half, 0), min(ci + half + 1, W)
    y0, y1 = max(ri - half, 0), min(ri + half + 1, H)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return None
    win = img[y0:y1, x0:x1, :3].astype(np.float32)
    o = np.max(np.delete(win, ch, axis=2), axis=2)
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    dx, dy = xx - uc, yy - vc
    dist = np.hypot(dx, dy)
    scale = r_out / np.maximum(dist, 1e-6)
    bx = (uc + dx * scale - x0).astype(np.float32)
    by = (vc + dy * scale - y0).astype(np.float32)
    o_b = cv2.remap(o, bx, by, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    usable = (dist <= r_out) & (o_b > _MIN_BACKGROUND)
    cover = np.where(usable, np.clip(1.0 - o / np.maximum(o_b, 1e-6), 0.0, 1.0), np.nan)
    return cover, xx, yy


def silhouette_center(
    rgb, colour: str, u0: float, v0: float, radius: float, *, margin: float = 2.0, iterations: int = 3
):
    """Sub-pixel centre of a marker from its silhouette in the non-marker channels.

    A pure red (green) marker has zero green and blue (red and blue) whatever its shading,
    so o = max(non-marker channels) is 0 on the marker and the background's level o_B
    elsewhere. A pixel that the marker covers by a fraction a has o = (1 - a) o_B, hence
    a = 1 - o / o_B: the silhouette's coverage, free of the sphere's shading (the
    ``"circle"`` method's iso-contour moves with the shading by up to ~0.2 px). o_B under
    the marker's rim is taken along the ray from the centre at ``radius + margin``, so a
    background that changes across the window (a shaft or an arm that runs out of the
    marker, the edge of the plate) is followed ray by ray. The centre is the coverage
    centroid within ``radius + margin``, recentred ``iterations`` times.

    On a point-sampled render the coverage is a 0/1 pattern and the centroid carries the
    sampling's quantisation (~0.09 px RMS for a 7 px disc); on a pixel-area integrated
    image it is the disc's true area centroid (docs/errata.md V11).

    Parameters
    ----------
    rgb : ndarray (H, W, 3)
    colour : str
        The marker's colour (a key of :data:`COLOURS`).
    u0, v0 : float
        Rough centre (pixels); ``radius``: expected radius (pixels).

    Returns
    -------
    (u, v, r, "silhouette") with r the radius of the disc of the same area, or None if the
    marker has no silhouette there.
    """
    if colour not in COLOURS:
        raise InvalidArgumentError(f"colour must be one of {sorted(COLOURS)}; got {colour!r}")
    if not (np.isfinite(radius) and radius > 0):
        raise InvalidArgumentError(f"radius must be > 0 px; got {radius!r}")
    r_out = float(radius) + float(margin)
    uc, vc = float(u0), float(v0)
    total = 0.0
    for _ in range(int(iterations)):
        cov = silhouette_coverage(rgb, colour, uc, vc, r_out)
        if cov is None:
            return None
        cover, xx, yy = cov
        cover = np.nan_to_num(cover, nan=0.0)
        total = float(cover.sum())
        if total < 1.0:
            return None
        uc = float((cover * xx).sum() / total)
        vc = float((cover * yy).sum() / total)
    return uc, vc, float(np.sqrt(total / np.pi)), "silhouette"


#: Largest |v_l - v_r| of the two lenses' sphere fits (px at 1080p): a rectified pair agrees far better.
_SPHERE_EPIPOLAR_PX = 1.0

#: Sub-samples per pixel side of the sphere-silhouette model (its edge is a ramp one sub-sample wide).
_MODEL_SUBSAMPLES = 12
_SUB = (np.arange(_MODEL_SUBSAMPLES) + 0.5) / _MODEL_SUBSAMPLES - 0.5


def _sphere_coverage_model(u, v, xs, ys, camera: StereoCamera, depth: float, radius_m: float):
    """Fraction of each pixel (xs, ys) covered by the image of a sphere centred on the ray (u, v) at ``depth``.

    Exact cone test (a ray is inside if its angle to the centre ray is below asin(rho / D)),
    integrated over 12 x 12 sub-samples per pixel.
    """
    P = np.array([(u - camera.c_u) / camera.f_u, (v - camera.c_v) / camera.f_v, 1.0]) * depth
    D = float(np.linalg.norm(P))
    Pn = P / D
    alpha = np.arcsin(min(radius_m / D, 1.0))
    sx = (xs[:, None, None] + _SUB[None, None, :] - camera.c_u) / camera.f_u
    sy = (ys[:, None, None] + _SUB[None, :, None] - camera.c_v) / camera.f_v
    c = (sx * Pn[0] + sy * Pn[1] + Pn[2]) / np.sqrt(sx * sx + sy * sy + 1.0)
    signed_px = (alpha - np.arccos(np.clip(c, -1.0, 1.0))) * camera.f_u
    return np.clip(signed_px * _MODEL_SUBSAMPLES + 0.5, 0.0, 1.0).mean(axis=(-1, -2))


class _SphereCoverageModel:
    """:func:`_sphere_coverage_model` on fixed pixels: the same numbers at a fraction of the cost (the speed issue).

    Exact shortcuts only. The sub-sample rays and their norms do not depend on (u, v): computed once. A
    sub-sample whose angle to the centre ray lies more than ``half`` (the ramp's half width 1/24 px, plus a
    1e-3 px margin, ~70x the arccos error near c = 1) inside or outside the cone's edge has coverage exactly 1
    or 0 in the formula; it is decided by its cosine, and arccos is evaluated on the ramp only. A pixel whose
    centre ray is a further 0.75 px inside or outside (no sub-sample ray is farther from its pixel's centre
    ray: the gnomonic projection does not shrink angles) has all 144 sub-samples at 1 or 0, and its mean is
    exactly 1 or 0. Every other pixel's sub-samples are the formula's, element for element, so the result is
    bit-equal (``tests/vision/test_supersampling.py``).
    """

    _MARGIN_PX = 1e-3
    _PIXEL_REACH_PX = 0.75

    def __init__(self, xs, ys, camera: StereoCamera, depth: float, radius_m: float):
        self.camera, self.depth, self.radius_m = camera, float(depth), float(radius_m)
        self.sx = (xs[:, None, None] + _SUB[None, None, :] - camera.c_u) / camera.f_u
        self.sy = (ys[:, None, None] + _SUB[None, :, None] - camera.c_v) / camera.f_v
        self.norm = np.sqrt(self.sx * self.sx + self.sy * self.sy + 1.0)
        self.cx = (np.asarray(xs, float) - camera.c_u) / camera.f_u
        self.cy = (np.asarray(ys, float) - camera.c_v) / camera.f_v
        self.cnorm = np.sqrt(self.cx * self.cx + self.cy * self.cy + 1.0)
        self.half = (0.5 / _MODEL_SUBSAMPLES + self._MARGIN_PX) / camera.f_u
        self.reach = self._PIXEL_REACH_PX / min(camera.f_u, camera.f_v)

    def _subsamples(self, c, alpha):
        """The formula's coverage of sub-samples with cosines ``c`` (k, 12, 12), arccos on the ramp only."""
        half, f = self.half, self.camera.f_u
        if not (alpha - half > 0 and alpha + half < np.pi):  # the cone too small (or too wide) to split
            return np.clip((alpha - np.arccos(np.clip(c, -1.0, 1.0))) * f * _MODEL_SUBSAMPLES + 0.5, 0.0, 1.0)
        out = (c > np.cos(alpha - half)).astype(np.float64)  # well inside: 1, well outside: 0
        ramp = ~(out > 0) & (c >= np.cos(alpha + half))
        signed_px = (alpha - np.arccos(np.clip(c[ramp], -1.0, 1.0))) * f
        out[ramp] = np.clip(signed_px * _MODEL_SUBSAMPLES + 0.5, 0.0, 1.0)
        return out

    def __call__(self, u, v):
        camera = self.camera
        P = np.array([(u - camera.c_u) / camera.f_u, (v - camera.c_v) / camera.f_v, 1.0]) * self.depth
        D = float(np.linalg.norm(P))
        Pn = P / D
        alpha = np.arcsin(min(self.radius_m / D, 1.0))
        band = self.half + self.reach
        if not (alpha - band > 0 and alpha + band < np.pi):
            c = (self.sx * Pn[0] + self.sy * Pn[1] + Pn[2]) / self.norm
            return self._subsamples(c, alpha).mean(axis=(-1, -2))
        cc = (self.cx * Pn[0] + self.cy * Pn[1] + Pn[2]) / self.cnorm  # pixel centres
        result = (cc > np.cos(alpha - band)).astype(np.float64)  # whole pixel inside: 1, outside: 0
        edge = np.flatnonzero(~(result > 0) & (cc >= np.cos(alpha + band)))
        if edge.size:
            c = (self.sx[edge] * Pn[0] + self.sy[edge] * Pn[1] + Pn[2]) / self.norm[edge]
            result[edge] = self._subsamples(c, alpha).mean(axis=(-1, -2))
        return result


def sphere_silhouette_fit(
    rgb,
    colour: str,
    u0: float,
    v0: float,
    depth: float,
    camera: StereoCamera,
    diameter: float,
    *,
    margin: float = 2.5,
    f_scale: float = 0.2,
):
    """Projection (u, v) of a sphere's centre fitted to its silhouette coverage at a known depth.

    The model is the exact image of a sphere of ``diameter`` whose centre lies on the ray
    through (u, v) at ``depth`` (from the stereo disparity), integrated over each pixel's area:
    the pixel response of a pixel-area integrated image. Only the centre is fitted; a robust
    (soft-L1, scale ``f_scale`` of coverage) least-squares fit lets pixels that the model does
    not explain (an arm or shaft running out of the marker, whose grey is not the background's)
    count little. No perspective correction is needed: the model is the perspective image.

    Returns (u, v) or None when the silhouette cannot be measured there.
    """
    if not (np.isfinite(depth) and depth > 0):
        raise InvalidArgumentError(f"depth must be > 0 m; got {depth!r}")
    radius_px = camera.f_u * 0.5 * diameter / depth
    x = np.array([float(u0), float(v0)])
    for attempt in range(2):  # a start more than 0.5 px off: refit on the window around the first fit
        cov = silhouette_coverage(rgb, colour, float(x[0]), float(x[1]), radius_px + margin)
        if cov is None:
            return None
        cover, xx, yy = cov
        ok = np.isfinite(cover)
        if np.count_nonzero(ok) < 8 or np.nansum(cover) < 1.0:
            return None
        xs, ys, cs = xx[ok], yy[ok], cover[ok]
        start = x.copy()
        model = _SphereCoverageModel(xs, ys, camera, depth, 0.5 * diameter)  # = _sphere_coverage_model, faster
        res = least_squares(
            lambda p: model(p[0], p[1]) - cs,
            start,
            loss="soft_l1",
            f_scale=f_scale,
            x_scale=[0.1, 0.1],
        )
        if not res.success or not np.all(np.isfinite(res.x)):
            return None
        x = res.x
        if np.hypot(*(x - start)) <= 0.5:
            break
    if np.hypot(x[0] - u0, x[1] - v0) > radius_px + margin:  # left the marker: not a fit of this silhouette
        return None
    return float(x[0]), float(x[1])


def sphere_image_centre_offset(camera: StereoCamera, u, v, depth, diameter: float):
    """(du, dv): image centroid of a sphere's silhouette minus the projection of its centre.

    The silhouette of a sphere seen at angle theta off the optical axis, with angular radius
    alpha = asin(rho / D), is an ellipse whose radial ends lie at f tan(theta +- alpha); its
    centre is f [tan(theta + alpha) + tan(theta - alpha)] / 2 from the principal point, not
    f tan(theta). The difference is ~ f tan(theta) sec^2(theta) alpha^2: 0.004 px for a 12 mm
    sphere at 1.9 m and 300 px off-centre. Vectorised over u, v, depth.
    """
    u, v, depth = np.broadcast_arrays(*(np.asarray(a, float) for a in (u, v, depth)))
    x = (u - camera.c_u) / camera.f_u
    y = (v - camera.c_v) / camera.f_v
    rho = np.hypot(x, y)  # tan(theta)
    dist = depth * np.sqrt(1 + rho**2)
    alpha = np.arcsin(np.clip(0.5 * diameter / dist, 0, 1))
    theta = np.arctan(rho)
    centre = 0.5 * (np.tan(theta + alpha) + np.tan(theta - alpha))
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = np.where(rho > 1e-12, centre / rho - 1.0, 0.0)
    return camera.f_u * x * gain, camera.f_v * y * gain


# ---------------------------------------------------------------------------------------------
# Candidates in one image
# ---------------------------------------------------------------------------------------------
_EDGE = 1.0  # candidate flag: the disc touches the image border
_CUT = 2.0  # candidate flag: the blob touches a tracking window's border (re-detect on the full frame)


def _scale(camera: StereoCamera) -> float:
    return camera.width / 1920.0


def _radius_range(camera: StereoCamera, params: DetectorParams):
    r_near = camera.f_u * params.marker_diameter / (2 * camera.min_depth)
    r_far = camera.f_u * params.marker_diameter / (2 * camera.max_depth)
    return max(1, int(np.floor(0.6 * r_far))), int(np.ceil(1.3 * r_near)) + 1


def _candidates_in_region(rgb, offset, colour, camera, params, full_shape):
    """Candidates in one crop ``rgb`` whose top-left pixel is ``offset`` = (x, y) of the full image."""
    score = colour_score(rgb, colour, params.chroma_penalty)
    smooth = cv2.GaussianBlur(score, (3, 3), 0)
    mask = (smooth > params.score_threshold).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return np.zeros((0, 5))
    scale = _scale(camera)
    r_min, r_max = _radius_range(camera, params)
    H, W = full_shape
    h_crop, w_crop = mask.shape
    min_area = params.min_area_px * scale * scale
    out = []
    for lab in np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_area) + 1:
        x, y, w, h, area = (int(v) for v in stats[lab])
        if max(w, h) > 4 * r_max:
            continue  # far larger than any marker image
        if min(w, h) >= 12 and area > 0.88 * w * h:
            # fills its bounding box like a rectangle (a disc fills pi/4 of it). Only for blobs of >= 12 px:
            # the mask of a near marker of ~9 px (anti-aliased rim included) fills up to 0.94 of its box.
            continue
        # Hough transform (eq. 3.31) on the blurred blob, in a window around it.
        pad = r_max + 3
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + w + pad, w_crop), min(y + h + pad, h_crop)
        blob = (labels[y0:y1, x0:x1] == lab).astype(np.uint8) * 255
        circles = cv2.HoughCircles(
            cv2.GaussianBlur(blob, (0, 0), 1.0),
            cv2.HOUGH_GRADIENT,
            dp=1,
            minDist=max(2.0, r_min),
            param1=params.hough_param1,
            param2=params.hough_param2,
            minRadius=r_min,
            maxRadius=r_max,
        )
        if circles is None:
            continue
        circles = circles[0] + [x0, y0, 0]
        on_blob = circles[
            (circles[:, 0] >= x - 1) & (circles[:, 0] <= x + w) & (circles[:, 1] >= y - 1) & (circles[:, 1] <= y + h)
        ]
        if len(on_blob) == 0:
            continue  # a colour blob that the Hough transform does not see as a circle
        r_hough = float(np.median(on_blob[:, 2]))
        ys, xs = np.nonzero(labels[y : y + h, x : x + w] == lab)
        wts = smooth[y : y + h, x : x + w][ys, xs].astype(float)
        u0, v0 = x + (wts @ xs) / wts.sum(), y + (wts @ ys) / wts.sum()
        r_est = max(min(r_hough, np.sqrt(area / np.pi) + 1.0), 1.0)
        if params.refine in ("silhouette", "sphere"):
            refined = silhouette_center(rgb, colour, u0, v0, max(r_est, r_hough), margin=2.5)
        else:
            refined = refine_center(score, u0, v0, r_est, method=params.refine, level=params.contour_level)
        if refined is None:
            continue
        u, v, r, _ = refined
        u_full, v_full = u + offset[0], v + offset[1]
        margin = max(r, r_est) + params.edge_margin_px * scale
        # A disc that reaches the image border is cut: its centre cannot be trusted.
        at_edge = (
            (u_full - margin < -0.5)
            or (v_full - margin < -0.5)
            or (u_full + margin > W - 0.5)
            or (v_full + margin > H - 0.5)
        )
        # A blob cut by a tracking window's border is re-detected on the full frame.
        cut = (
            (x == 0 and offset[0] > 0)
            or (y == 0 and offset[1] > 0)
            or (x + w >= w_crop and offset[0] + w_crop < W)
            or (y + h >= h_crop and offset[1] + h_crop < H)
        )
        out.append([u_full, v_full, r, float(area), _EDGE if at_edge else (_CUT if cut else 0.0)])
    if not out:
        return np.zeros((0, 5))
    out = np.asarray(out)
    return out[np.argsort(-out[:, 3])][: params.max_candidates]


def find_marker_candidates(
    image, colour: str, camera: StereoCamera = ZED2, params: DetectorParams = DetectorParams(), *, windows=None
):
    """Marker candidates of one colour in one image.

    Parameters
    ----------
    image : ndarray (H, W, 3|4)
    colour : str
    camera : StereoCamera
        Image size and the radius range (depth range, marker diameter).
    params : DetectorParams
    windows : sequence of (u, v, half) or None
        Search only square windows centred on these points (ROI tracking);
        None: the whole frame.

    Returns
    -------
    ndarray (k, 5)
        Rows [u, v, r, area, flag] in pixels, largest blobs first; ``flag`` is
        0, 1 for a disc cut by the image border, or 2 for a blob cut by a
        tracking window.
    """
    rgb = as_rgb(image, camera)
    H, W = rgb.shape[:2]
    if windows is None:
        return _candidates_in_region(rgb, (0, 0), colour, camera, params, (H, W))
    found = []
    for u, v, half in windows:
        x0, x1 = int(max(np.floor(u - half), 0)), int(min(np.ceil(u + half) + 1, W))
        y0, y1 = int(max(np.floor(v - half), 0)), int(min(np.ceil(v + half) + 1, H))
        if x1 - x0 < 3 or y1 - y0 < 3:
            continue
        found.append(_candidates_in_region(rgb[y0:y1, x0:x1], (x0, y0), colour, camera, params, (H, W)))
    found = [f for f in found if len(f)]
    if not found:
        return np.zeros((0, 5))
    allc = np.vstack(found)
    # Overlapping windows see one marker twice, whole in one window and maybe cut by another's
    # border: keep the whole one; a cut one only if no whole candidate lies within two radii.
    allc = allc[np.lexsort((-allc[:, 3], allc[:, 4]))]
    keep = []
    for row in allc:
        near = [
            k
            for k in keep
            if np.hypot(row[0] - k[0], row[1] - k[1])
            < (2.0 * max(row[2], k[2]) if row[4] == _CUT else max(1.0, 0.5 * row[2]))
        ]
        if not near:
            keep.append(row)
    keep = np.asarray(keep)
    return keep[np.argsort(-keep[:, 3])][: params.max_candidates]


# ---------------------------------------------------------------------------------------------
# Stereo pairs and identities
# ---------------------------------------------------------------------------------------------
def stereo_pairs(left, right, camera: StereoCamera = ZED2, params: DetectorParams = DetectorParams()):
    """All left/right candidate pairs that satisfy the epipolar constraint and the disparity range.

    Returns
    -------
    features : ndarray (p, 3)
        [u_l, u_r, v] with v the mean of the two v's.
    index : ndarray (p, 2) int
        Left and right candidate index of each pair.
    """
    left = np.asarray(left, float).reshape(-1, np.shape(left)[-1] if np.size(left) else 5)
    right = np.asarray(right, float).reshape(-1, np.shape(right)[-1] if np.size(right) else 5)
    d_min = 0.8 * camera.f_u * camera.baseline / camera.max_depth
    d_max = 1.25 * camera.f_u * camera.baseline / camera.min_depth
    tol = params.epipolar_tolerance_px * max(_scale(camera), 0.5)
    feats, index = [], []
    for i, a in enumerate(left):
        for j, b in enumerate(right):
            disparity = a[0] - b[0]
            if abs(a[1] - b[1]) <= tol and d_min <= disparity <= d_max:
                feats.append([a[0], b[0], 0.5 * (a[1] + b[1])])
                index.append([i, j])
    return np.asarray(feats, float).reshape(-1, 3), np.asarray(index, int).reshape(-1, 2)


def _min_separation(predicted):
    p = predicted[np.all(np.isfinite(predicted), axis=1)]
    if len(p) < 2:
        return np.inf
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return float(d[np.triu_indices(len(p), 1)].min())


def assign_markers(
    features,
    index,
    predicted,
    *,
    gate_px: float | None = None,
    single_gate_px: float = 30.0,
    max_shift_px: float | None = None,
    gate_fraction: float = 0.45,
    ambiguity_ratio: float = 4.0,
):
    """Assign stereo pairs to markers by their predicted features (see the module docstring).

    Parameters
    ----------
    features : ndarray (p, 3)
        Stereo pairs [u_l, u_r, v].
    index : ndarray (p, 2) int
        Left/right candidate indices of the pairs (each candidate is used once).
    predicted : ndarray (n, 3)
        Predicted features of the n markers (NaN rows: no prediction, never assigned).
    gate_px : float, optional
        Residual gate after the common shift; default ``gate_fraction`` x the
        smallest predicted separation.
    single_gate_px : float
        Gate on the absolute offset when the shift cannot be estimated (one marker).
    max_shift_px : float, optional
        Gate on the common shift.
    ambiguity_ratio : float
        A rival assignment whose cost (sum of squared residuals, px^2) is below
        ``ambiguity_ratio`` x the best cost + 1 px^2 per marker makes the
        markers on which the two disagree ambiguous.

    Returns
    -------
    pair_of_marker : ndarray (n,) int
        Pair index per marker, -1 if unassigned.
    status : list of str
        "ok", "missing" or "ambiguous" per marker.
    """
    feats = np.asarray(features, float).reshape(-1, 3)
    index = np.asarray(index, int).reshape(-1, 2)
    pred = np.asarray(predicted, float).reshape(-1, 3)
    n, p = len(pred), len(feats)
    known = [k for k in range(n) if np.all(np.isfinite(pred[k]))]
    if gate_px is None:
        sep = _min_separation(pred)
        gate_px = gate_fraction * sep if np.isfinite(sep) else single_gate_px
    result = -np.ones(n, int)
    status = ["missing"] * n
    if p == 0 or not known:
        return result, status

    def evaluate(markers, pairs):
        d = feats[list(pairs)] - pred[list(markers)]
        if len(markers) >= 2:
            shift = d.mean(axis=0)
            res = np.linalg.norm(d - shift, axis=1)
            ok = res.max() <= gate_px
        else:
            shift = d[0]
            res = np.zeros(1)
            ok = np.linalg.norm(shift) <= min(single_gate_px, gate_px if np.isfinite(gate_px) else np.inf)
        if max_shift_px is not None and np.linalg.norm(shift) > max_shift_px:
            ok = False
        if len(markers) == 1:  # nearest neighbour to the prediction (with the ratio test below)
            return ok, float(shift @ shift)
        return ok, float(res @ res) + 1e-6 * float(shift @ shift)

    admissible = []
    for size in range(min(len(known), p), 0, -1):
        for markers in itertools.combinations(known, size):
            for pairs in itertools.permutations(range(p), size):
                if len(set(index[list(pairs), 0])) < size or len(set(index[list(pairs), 1])) < size:
                    continue  # one image candidate in two pairs
                ok, cost = evaluate(markers, pairs)
                if ok:
                    admissible.append((cost, markers, pairs))
        if admissible:
            break
    if not admissible:
        return result, status
    admissible.sort(key=lambda a: a[0])
    best_cost, best_markers, best_pairs = admissible[0]
    chosen = dict(zip(best_markers, best_pairs))
    for k, q in chosen.items():
        result[k], status[k] = q, "ok"
    # A rival assignment that fits almost as well makes the markers it changes ambiguous
    # (ratio test: rivals worse than ambiguity_ratio x the best, plus 1 px^2 per marker, do not count).
    rival_limit = ambiguity_ratio * best_cost + len(best_markers)
    for cost, markers, pairs in admissible[1:]:
        if cost > rival_limit:
            break
        other = dict(zip(markers, pairs))
        for k in set(chosen) | set(other):
            if chosen.get(k) != other.get(k):
                result[k], status[k] = -1, "ambiguous"
    return result, status


@dataclass
class StereoDetection:
    """Result of :func:`detect_stereo_features`.

    Attributes
    ----------
    features : ndarray (n, 3)
        [u_l, u_r, v] per marker (pixels); NaN where invalid.
    valid : ndarray (n,) bool
    status : list of str
        "ok", "missing", "ambiguous", "edge" or "fit" (``refine="sphere"`` could not fit the
        silhouette in both lenses consistently) per marker.
    candidates : dict
        ``{colour: (left (k, 5), right (m, 5))}`` candidate arrays, for diagnostics.
    roi : bool
        Whether tracking windows were used.
    """

    features: np.ndarray
    valid: np.ndarray
    status: list
    candidates: dict = field(default_factory=dict)
    roi: bool = False

    @property
    def flat_features(self) -> np.ndarray:
        return self.features.reshape(-1)


def detect_stereo_features(
    left_image,
    right_image,
    markers,
    predicted,
    camera: StereoCamera = ZED2,
    params: DetectorParams = DetectorParams(),
    *,
    roi: bool = False,
    full_frames=None,
) -> StereoDetection:
    """[u_l, u_r, v] of every marker in a rectified stereo pair, with validity flags.

    Parameters
    ----------
    left_image, right_image : ndarray (H, W, 3|4) or Drake ImageRgba8U
        uint8 or float (0..255) RGB[A] images of the left and right lens.
    markers : sequence of MarkerSpec
        The markers to report, in output order (e.g. :data:`REFERENCE_MARKERS`).
    predicted : array (n, 3) or (3n,)
        Predicted features of the markers (analytic model at a nominal or
        estimated pose, or the previous frame); NaN rows are not searched.
    camera : StereoCamera
    params : DetectorParams
    roi : bool
        Search only windows of ``params.roi_half_size_px`` around the
        predictions (tracking). Falls back to the full frame for a colour whose
        predictions are incomplete.
    full_frames : callable, optional
        Returns the (left, right) full frames, for images in which only the tracking
        windows were rendered (:mod:`vsdrake.vision.render_windows`): called when a
        marker is lost in its window and the whole frame must be searched.

    Returns
    -------
    StereoDetection
    """
    markers = tuple(markers)
    if not markers or not all(isinstance(m, MarkerSpec) for m in markers):
        raise InvalidArgumentError("markers must be a non-empty sequence of MarkerSpec")
    pred = np.asarray(predicted, float)
    if pred.size != 3 * len(markers):
        raise InvalidArgumentError(
            f"predicted must hold [u_l, u_r, v] for {len(markers)} markers; got shape {pred.shape}"
        )
    pred = pred.reshape(len(markers), 3)
    left = as_rgb(left_image, camera)
    right = as_rgb(right_image, camera)
    scale = _scale(camera)
    features = np.full((len(markers), 3), np.nan)
    valid = np.zeros(len(markers), bool)
    status = ["missing"] * len(markers)
    candidates = {}
    used_roi = False
    full = []  # the full frames, fetched once (full_frames)
    for colour in dict.fromkeys(m.colour for m in markers):
        ids = [k for k, m in enumerate(markers) if m.colour == colour]
        p = pred[ids]
        img_l, img_r = left, right
        windows_l = windows_r = None
        if roi and np.all(np.isfinite(p)):
            half = params.roi_half_size_px * scale
            windows_l = [(a[0], a[2], half) for a in p]
            windows_r = [(a[1], a[2], half) for a in p]
            used_roi = True
        for attempt in range(2):
            cl = find_marker_candidates(img_l, colour, camera, params, windows=windows_l)
            cr = find_marker_candidates(img_r, colour, camera, params, windows=windows_r)
            feats, index = stereo_pairs(cl, cr, camera, params)
            shift_gate = params.max_shift_px * scale if params.max_shift_px is not None else None
            if windows_l is not None:
                half = params.roi_half_size_px * scale
                shift_gate = half if shift_gate is None else min(shift_gate, half)
            which, st = assign_markers(
                feats,
                index,
                p,
                single_gate_px=params.single_gate_px * scale,
                max_shift_px=shift_gate,
                gate_fraction=params.gate_fraction,
            )
            tracked = windows_l is not None
            lost = any(s != "ok" for s in st) or any(
                cl[index[q, 0], 4] == _CUT or cr[index[q, 1], 4] == _CUT for q in which if q >= 0
            )
            if not (tracked and lost):
                break
            windows_l = windows_r = None  # a marker left its window: search the whole frame
            if full_frames is not None:  # only the windows were rendered: fetch the full frames
                if not full:
                    full.extend(as_rgb(f, camera) for f in full_frames())
                img_l, img_r = full
        candidates[colour] = (cl, cr)
        for k, q, s in zip(ids, which, st):
            status[k] = s
            if q < 0:
                continue
            i, j = index[q]
            if cl[i, 4] > 0 or cr[j, 4] > 0:
                status[k] = "edge"
                continue
            features[k] = feats[q]
            if params.refine in ("silhouette", "sphere"):
                depth = camera.f_u * camera.baseline / (feats[q][0] - feats[q][1])
            if params.refine == "silhouette":  # silhouette centroid -> projection of the sphere's centre
                du_l, dv_l = sphere_image_centre_offset(camera, feats[q][0], cl[i, 1], depth, params.marker_diameter)
                du_r, dv_r = sphere_image_centre_offset(camera, feats[q][1], cr[j, 1], depth, params.marker_diameter)
                features[k] -= [float(du_l), float(du_r), 0.5 * float(dv_l + dv_r)]
            elif params.refine == "sphere":  # the exact silhouette at the stereo depth, in each lens (no offset needed)
                fit_l = sphere_silhouette_fit(
                    img_l, markers[k].colour, cl[i, 0], cl[i, 1], depth, camera, params.marker_diameter
                )
                fit_r = sphere_silhouette_fit(
                    img_r, markers[k].colour, cr[j, 0], cr[j, 1], depth, camera, params.marker_diameter
                )
                if fit_l is None or fit_r is None or abs(fit_l[1] - fit_r[1]) > _SPHERE_EPIPOLAR_PX * scale:
                    # never a silently biased centroid: a marker the fit cannot explain is invalid
                    features[k] = np.nan
                    status[k] = "fit"
                    continue
                features[k] = [fit_l[0], fit_r[0], 0.5 * (fit_l[1] + fit_r[1])]
            valid[k] = True
    return StereoDetection(features, valid, status, candidates, used_roi)
