"""Image noise model of chapter 1.3.4 (eqs. 1.1-1.2) and the noise field of chapter 4.

Eq. (1.1): the observed image is the true image plus noise, v = w + eta.
Eq. (1.2): eta = eta_p + eta_g, a Poisson (photon, signal-dependent) part and an
i.i.d. Gaussian (read-out) part. Here the Poisson part is the usual
Poisson-Gaussian sensor model: v = a * Poisson(w / a) + N(0, sigma^2), so that
Var(eta_p) = a w (``poisson_gain`` a in grey levels per photo-electron); with
``poisson_gain=None`` only the Gaussian part of eq. (1.1) is applied. The result
is optionally quantised back to 8 bits (round and clip to 0..255), as a camera
would deliver it.

The noise level sigma depends on where the camera is (illumination wells, shade
from machines, electrical noise near machines; chapter 4): a :class:`NoiseField`
maps the camera position p_WC (m, world frame) to sigma (8-bit grey levels).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from vsdrake.errors import InvalidArgumentError, InvalidTypeError

__all__ = ["NoiseWell", "NoiseField", "add_image_noise", "as_generator"]


def as_generator(rng) -> np.random.Generator:
    """A ``numpy.random.Generator`` from a Generator, an integer seed or a seed sequence."""
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        raise InvalidArgumentError("pass a seed or a numpy Generator: the noise must be reproducible")
    return np.random.default_rng(rng)


@dataclass(frozen=True)
class NoiseWell:
    """A Gaussian bump of the noise level around ``center`` (world frame, m).

    A positive ``depth`` lowers sigma there (a well-lit spot); a negative one
    raises it (shade from a machine, electrical noise).
    """

    center: tuple
    depth: float
    width: float

    def __post_init__(self):
        c = np.asarray(self.center, float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InvalidArgumentError(f"NoiseWell.center must be three finite numbers (m); got {self.center!r}")
        if not np.isfinite(self.depth):
            raise InvalidArgumentError(f"NoiseWell.depth must be finite; got {self.depth!r}")
        if not (np.isfinite(self.width) and self.width > 0):
            raise InvalidArgumentError(f"NoiseWell.width must be > 0 m; got {self.width!r}")
        object.__setattr__(self, "center", tuple(float(x) for x in c))


@dataclass(frozen=True)
class NoiseField:
    """sigma(p_WC): image noise level (8-bit grey levels) as a function of the camera position.

    sigma(p) = max(min_sigma, base_sigma - sum_k depth_k exp(-|p - c_k|^2 / (2 width_k^2))).

    Attributes
    ----------
    base_sigma : float
        Noise level far from every well.
    wells : tuple of NoiseWell
    min_sigma : float
        Floor of the field (a real sensor always has some read noise).
    """

    base_sigma: float = 10.0
    wells: tuple = field(default_factory=tuple)
    min_sigma: float = 0.0

    def __post_init__(self):
        for name in ("base_sigma", "min_sigma"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InvalidArgumentError(f"NoiseField.{name} must be a finite number >= 0; got {v!r}")
        wells = tuple(w if isinstance(w, NoiseWell) else NoiseWell(**w) for w in self.wells)
        object.__setattr__(self, "wells", wells)

    @classmethod
    def constant(cls, sigma: float) -> "NoiseField":
        """The same sigma everywhere."""
        return cls(base_sigma=sigma)

    @classmethod
    def two_wells(cls, base_sigma: float = 12.0) -> "NoiseField":
        """An example with two minima for chapter 4: a well-lit spot near the nominal
        camera position (1.6, 0, 1.45) m and a deeper one 0.35 m to its side, with the
        shade of a machine above both."""
        return cls(
            base_sigma=base_sigma,
            wells=(
                NoiseWell((1.6, 0.0, 1.45), depth=0.5 * base_sigma, width=0.15),
                NoiseWell((1.55, 0.35, 1.35), depth=0.75 * base_sigma, width=0.12),
                NoiseWell((1.6, 0.15, 1.9), depth=-0.5 * base_sigma, width=0.2),
            ),
            min_sigma=0.5,
        )

    def sigma(self, p_WC) -> np.ndarray | float:
        """sigma at camera position(s) ``p_WC`` of shape (3,) or (..., 3)."""
        p = np.asarray(p_WC, float)
        if p.ndim == 0 or p.shape[-1] != 3 or not np.all(np.isfinite(p)):
            raise InvalidArgumentError(f"p_WC must be finite with shape (..., 3); got shape {p.shape}")
        s = np.full(p.shape[:-1], float(self.base_sigma))
        for w in self.wells:
            d2 = np.sum((p - np.asarray(w.center)) ** 2, axis=-1)
            s = s - w.depth * np.exp(-0.5 * d2 / w.width**2)
        s = np.maximum(s, self.min_sigma)
        return float(s) if s.ndim == 0 else s

    __call__ = sigma


def add_image_noise(
    image,
    sigma: float,
    rng,
    *,
    poisson_gain: float | None = None,
    quantize: bool = True,
) -> np.ndarray:
    """Eqs. (1.1)-(1.2): ``image`` plus Poisson-Gaussian noise, optionally quantised to uint8.

    Parameters
    ----------
    image : ndarray (H, W) or (H, W, C), uint8 or float (grey levels 0..255)
        With C = 4 the alpha channel is left untouched.
    sigma : float
        Standard deviation of the Gaussian part (grey levels), >= 0.
    rng : numpy Generator or int seed
        The same seed gives the same noise.
    poisson_gain : float, optional
        a > 0: the signal-dependent part, a * Poisson(w / a) (variance a w).
    quantize : bool
        Round and clip to 0..255 and return uint8 (a camera's 8-bit output);
        else return float64 without clipping.

    Returns
    -------
    ndarray, same shape as ``image``.
    """
    img = np.asarray(image)
    if img.dtype == bool or not (np.issubdtype(img.dtype, np.integer) or np.issubdtype(img.dtype, np.floating)):
        raise InvalidTypeError(f"image must be uint8 or float grey levels; got dtype {img.dtype}")
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (1, 3, 4)):
        raise InvalidArgumentError(f"image must have shape (H, W), (H, W, 3) or (H, W, 4); got {img.shape}")
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InvalidArgumentError(f"sigma must be a finite number >= 0; got {sigma!r}")
    if poisson_gain is not None and not (np.isfinite(poisson_gain) and poisson_gain > 0):
        raise InvalidArgumentError(f"poisson_gain must be > 0 (or None); got {poisson_gain!r}")
    rng = as_generator(rng)
    has_alpha = img.ndim == 3 and img.shape[2] == 4
    color = img[..., :3] if has_alpha else img
    if img.dtype == np.uint8 and quantize and poisson_gain is None:
        # Fast path: OpenCV adds the float noise to the 8-bit image with rounding and saturation.
        noise = np.float32(sigma) * rng.standard_normal(color.shape, dtype=np.float32)
        noisy = cv2.add(np.ascontiguousarray(color), noise, dtype=cv2.CV_8U).reshape(color.shape)
    else:
        noisy = color.astype(np.float64)
        if poisson_gain is not None:  # eta_p: photon noise, variance a * w
            noisy = poisson_gain * rng.poisson(np.clip(noisy, 0, None) / poisson_gain)
        if sigma > 0:  # eta_g: i.i.d. read-out noise, eq. (1.1)
            noisy = noisy + sigma * rng.standard_normal(noisy.shape)
        if quantize:
            noisy = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    if not has_alpha:
        return noisy
    out = np.empty(img.shape, noisy.dtype)
    out[..., :3] = noisy
    out[..., 3] = img[..., 3]
    return out
