"""Pixel-area integration of a rendered window: the sensor model of the supersampled camera path.

A real sensor pixel integrates the light over its area; ``RenderEngineVtk`` samples one ray
through each pixel centre (plus an FXAA post-filter). For a 12 mm marker at 1.9 m (a disc of
~7 px) the point-sampled silhouette is consistent with centre positions spread over up to
+-0.2 px (measured on the label image, docs/errata.md V10), so no estimator can recover the
centre better than ~0.08 px RMS from such an image. Integrating each pixel over k x k samples
removes that floor (measured: 0.035 px at k = 2, 0.02 px at k = 3).

Rendering a whole 1080p frame at k x costs k^2 the time, and Drake's ``CameraInfo`` requires
the principal point inside the image, so a crop of the image plane cannot be rendered by
shifting the principal point. Instead a *virtual camera* at the lens centre is turned to look
at the window, rendered at ~k samples per sensor pixel, and every virtual pixel (a ray) is
binned into the sensor pixel its ray passes through; a sensor pixel's value is the mean of its
samples. That is the box-filter pixel response, evaluated by the renderer's own rays.

Pure numpy: :func:`window_geometry` builds the virtual camera and the ray -> pixel binning,
:func:`bin_window` applies it to a rendered virtual image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.camera.stereo import StereoCamera
from vsdrake.errors import InvalidArgumentError

__all__ = ["WindowGeometry", "window_geometry", "virtual_rays", "bin_window", "marker_window_half_size"]


@dataclass(frozen=True)
class WindowGeometry:
    """A virtual camera that renders one sensor window, and how its pixels bin into the sensor's.

    Attributes
    ----------
    x0, y0 : int
        Sensor pixel of the window's top-left corner (pixel centres at integers).
    width, height : int
        Window size in sensor pixels.
    R_LV : ndarray (3, 3)
        Rotation of the virtual camera V in the lens frame L (same origin; +z along the ray
        through the window centre, +x in L's x-z plane).
    size : int
        The virtual image is ``size`` x ``size`` pixels.
    focal : float
        Its focal length (pixels); its principal point is ((size - 1) / 2, (size - 1) / 2).
    bins : ndarray (size * size,) int
        Flat window pixel index of each virtual pixel (row-major), -1 outside the window.
    counts : ndarray (height * width,) int
        Samples per window pixel (>= 1 for every pixel).
    """

    x0: int
    y0: int
    width: int
    height: int
    R_LV: np.ndarray
    size: int
    focal: float
    bins: np.ndarray
    counts: np.ndarray


def marker_window_half_size(camera: StereoCamera, depth: float, marker_diameter: float, margin_px: float = 6.0) -> int:
    """Half-size (sensor pixels) of a window that holds a marker of ``marker_diameter`` at ``depth``."""
    if not (np.isfinite(depth) and depth > 0):
        raise InvalidArgumentError(f"depth must be > 0 m; got {depth!r}")
    radius = camera.f_u * marker_diameter / 2 / depth
    return int(np.ceil(radius + margin_px))


def _unit(v):
    return v / np.linalg.norm(v)


def window_geometry(camera: StereoCamera, u: float, v: float, half: int, samples_per_pixel: int) -> WindowGeometry:
    """The virtual camera and binning for the window of sensor pixels within ``half`` of (u, v).

    Parameters
    ----------
    camera : StereoCamera
        Sensor intrinsics (pixel centres at integers, :mod:`vsdrake.camera`'s convention).
    u, v : float
        Window centre (rounded to the nearest pixel); the window is clipped to the image.
    half : int
        Half-size in sensor pixels (the window has up to 2 half + 1 pixels a side).
    samples_per_pixel : int
        k: about k x k rays per sensor pixel.

    Raises
    ------
    ValueError
        A window that lies outside the image, or k < 1.
    """
    k = int(samples_per_pixel)
    if k != samples_per_pixel or k < 1:
        raise InvalidArgumentError(f"samples_per_pixel must be an integer >= 1; got {samples_per_pixel!r}")
    if int(half) != half or half < 1:
        raise InvalidArgumentError(f"half must be an integer >= 1; got {half!r}")
    W, H = int(camera.width), int(camera.height)
    uc, vc = int(round(u)), int(round(v))
    x0, x1 = max(uc - half, 0), min(uc + half, W - 1)
    y0, y1 = max(vc - half, 0), min(vc + half, H - 1)
    if x1 < x0 or y1 < y0:
        raise InvalidArgumentError(f"window centre ({u}, {v}) +- {half} px lies outside the {W} x {H} image")
    width, height = x1 - x0 + 1, y1 - y0 + 1
    inv = np.array([1 / camera.f_u, 1 / camera.f_v])

    def ray(px, py):  # sensor pixel coordinates -> ray in L
        return np.stack([(px - camera.c_u) * inv[0], (py - camera.c_v) * inv[1], np.ones_like(px)], axis=-1)

    z = _unit(ray(np.float64(0.5 * (x0 + x1)), np.float64(0.5 * (y0 + y1))))
    x = _unit(np.array([1.0, 0.0, 0.0]) - z[0] * z)
    R_LV = np.column_stack([x, np.cross(z, x), z])
    # Angular extent of the window's outer pixel edges in V's normalised image plane.
    cx = np.array([x0 - 0.5, x1 + 0.5, x1 + 0.5, x0 - 0.5])
    cy = np.array([y0 - 0.5, y0 - 0.5, y1 + 0.5, y1 + 0.5])
    rv = ray(cx, cy) @ R_LV
    extent = float(np.max(np.abs(rv[:, :2] / rv[:, 2:3])))

    # Virtual pixel pitch: the smallest span of one sensor pixel in V's normalised plane (at the
    # window's corners, along both axes) over k, so that every sensor pixel holds >= k x k rays.
    def plane(px, py):
        r = ray(px, py) @ R_LV
        return r[..., :2] / r[..., 2:3]

    spans = np.concatenate(
        [
            np.linalg.norm(plane(cx + 1.0, cy) - plane(cx, cy), axis=1),
            np.linalg.norm(plane(cx, cy + 1.0) - plane(cx, cy), axis=1),
        ]
    )
    pitch = float(spans.min()) / k
    size = int(np.ceil(2 * extent / pitch)) + 2
    focal = 1.0 / pitch
    rays_L = virtual_rays(R_LV, size, focal)
    px = camera.f_u * rays_L[:, 0] / rays_L[:, 2] + camera.c_u
    py = camera.f_v * rays_L[:, 1] / rays_L[:, 2] + camera.c_v
    ix = np.floor(px + 0.5).astype(int) - x0
    iy = np.floor(py + 0.5).astype(int) - y0
    inside = (ix >= 0) & (ix < width) & (iy >= 0) & (iy < height)
    bins = np.where(inside, iy * width + ix, -1)
    counts = np.bincount(bins[inside], minlength=width * height)
    if counts.min() < 1:  # cannot happen with the margin above; a guard against a silent black pixel
        raise RuntimeError("a window pixel received no sample: the virtual camera does not cover the window")
    return WindowGeometry(x0, y0, width, height, R_LV, size, focal, bins, counts)


def virtual_rays(R_LV, size: int, focal: float) -> np.ndarray:
    """Rays (in the lens frame L, z = 1 in V) through the centres of a virtual image's pixels, row-major.

    Pixel (i, j) of the ``size`` x ``size`` virtual image is the ray
    R_LV [(i - c) / focal, (j - c) / focal, 1] with c = (size - 1) / 2.
    """
    c = (size - 1) / 2
    idx = (np.arange(size) - c) / focal
    gx, gy = np.meshgrid(idx, idx)
    return np.stack([gx, gy, np.ones_like(gx)], axis=-1).reshape(-1, 3) @ np.asarray(R_LV).T


def bin_window(geometry: WindowGeometry, virtual_image) -> np.ndarray:
    """Mean of the virtual image's samples in each window pixel: (height, width, C) float.

    ``virtual_image`` is the (size, size, C) render of ``geometry``'s virtual camera.
    """
    img = np.asarray(virtual_image, float)
    if img.shape[:2] != (geometry.size, geometry.size):
        raise InvalidArgumentError(f"virtual image must be {geometry.size} x {geometry.size}; got {img.shape[:2]}")
    flat = img.reshape(geometry.size * geometry.size, -1)
    keep = geometry.bins >= 0
    b = geometry.bins[keep]
    n = geometry.width * geometry.height
    out = np.stack([np.bincount(b, weights=flat[keep, ch], minlength=n) for ch in range(flat.shape[1])], axis=-1)
    return (out / geometry.counts[:, None]).reshape(geometry.height, geometry.width, -1)
