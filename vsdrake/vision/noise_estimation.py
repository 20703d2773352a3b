"""Noise-level estimation: Algorithm 1 (Fig. 1.7; Chen, Zhu & Heng, ICCV 2015).

Patches of a noise-free natural image lie close to a low-dimensional subspace;
with i.i.d. Gaussian noise of variance sigma^2, the eigenvalues of the patch
covariance that belong to the redundant dimensions all equal sigma^2 in
expectation, spread by sampling (Marchenko-Pastur). Algorithm 1 drops the
largest eigenvalues one by one until the mean of the remaining ones equals
their median, and returns sigma = sqrt(mean).

Implementation (see docs/errata.md, section 8):

- The patch matrix is a strided view (``sliding_window_view``) copied once to
  float32; the covariance is one BLAS product. ``stride`` subsamples patch
  positions (the authors' code uses 3); the default picks the smallest stride
  >= 3 that keeps at most ``max_patches`` patches, so a 1080p frame costs tens
  of milliseconds per channel.
- "tau is the median of {lambda_j}" is tested as in the authors' code: as many
  eigenvalues lie above tau as below.
- ``weak_texture=True`` (default) runs Algorithm 1 on the weak-texture patches
  of Liu, Tanaka & Okutomi (IEEE TIP 2013): a patch is kept if its gradient
  energy tr(G^T G) is below the 99 % quantile that pure noise of the current
  sigma would give (a Gamma law), and sigma is re-estimated on the kept patches
  (3 iterations). On textured natural images Algorithm 1 alone mistakes fine
  texture and edges for noise (+56 % at sigma = 5 on skimage's ``camera``);
  the selection removes them. ``weak_texture=False`` is Algorithm 1 as printed.
- Colour images are estimated per channel (r = d^2 each) and the channel
  sigmas averaged; ``channels="joint"`` uses Algorithm 1's c d^2-dimensional
  colour patches.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.stats import gamma

from vsdrake.errors import InvalidArgumentError, InvalidTypeError

__all__ = ["estimate_noise_sigma", "noise_eigenvalues", "algorithm1_sigma", "auto_stride"]

#: Quantile of the pure-noise gradient energy below which a patch counts as weakly textured.
WEAK_TEXTURE_CONFIDENCE = 0.99
_WEAK_TEXTURE_ITERATIONS = 3


def _validate(image):
    img = np.asarray(image)
    if img.dtype == bool or not (np.issubdtype(img.dtype, np.integer) or np.issubdtype(img.dtype, np.floating)):
        raise InvalidTypeError(f"image must be an integer (e.g. uint8) or float array; got dtype {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]  # RGBA: the alpha channel carries no noise
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise InvalidArgumentError(f"image must be grey (H, W) or colour (H, W, 3|4); got shape {np.shape(image)}")
    if not np.all(np.isfinite(img)):
        raise InvalidArgumentError("image contains non-finite values (NaN or inf)")
    return img


def auto_stride(shape, patch_size: int = 7, max_patches: int = 60_000, min_stride: int = 3) -> int:
    """Smallest stride >= ``min_stride`` that gives at most ``max_patches`` patch positions."""
    n = max(1, shape[0] - patch_size + 1) * max(1, shape[1] - patch_size + 1)
    return max(int(min_stride), math.ceil(math.sqrt(n / max_patches)))


def _patch_matrix(stack, d: int, stride: int) -> np.ndarray:
    """(s, c d^2) float32 matrix of the d x d patches at every ``stride``-th position (step 1)."""
    win = sliding_window_view(stack, (d, d), axis=(0, 1))[::stride, ::stride]  # (h, w, c, d, d)
    return np.ascontiguousarray(win, dtype=np.float32).reshape(-1, win.shape[2] * d * d)


def _covariance_eigenvalues(X) -> np.ndarray:
    """Steps 2-4: eigenvalues (ascending) of the patch covariance (1/s) sum (x - mu)(x - mu)^T.

    ``X`` should be roughly centred already (float32 products of raw 8-bit values
    would lose digits); the remaining mean is removed exactly in float64.
    """
    n = X.shape[0]
    mu = X.mean(axis=0, dtype=np.float64)
    C = (X.T @ X).astype(np.float64) / n - np.outer(mu, mu)
    return np.linalg.eigvalsh(C)


def _window_sums(a, h: int, w: int) -> np.ndarray:
    """Sums of ``a`` over the h x w window starting at every pixel (OpenCV box filter, float32)."""
    return cv2.boxFilter(a, cv2.CV_32F, (w, h), anchor=(0, 0), normalize=False, borderType=cv2.BORDER_CONSTANT)


def _gradient_energy(stack, d: int, stride: int) -> np.ndarray:
    """tr(G^T G) of each patch: squared horizontal and vertical first differences inside it."""
    H, W = stack.shape[:2]
    xi = np.zeros(((H - d) // stride + 1, (W - d) // stride + 1), np.float64)
    for c in range(stack.shape[2]):
        x = np.ascontiguousarray(stack[..., c], dtype=np.float32)
        gh = np.diff(x, axis=1)
        gv = np.diff(x, axis=0)
        xi += _window_sums(gh * gh, d, d - 1)[: H - d + 1 : stride, : W - d + 1 : stride]
        xi += _window_sums(gv * gv, d - 1, d)[: H - d + 1 : stride, : W - d + 1 : stride]
    return xi.ravel()


def noise_eigenvalues(image, *, patch_size: int = 7, stride: int = 3) -> np.ndarray:
    """Steps 1-4 of Algorithm 1 on a grey image (H, W) or joint colour patches (H, W, c)."""
    img = np.asarray(image, dtype=np.float64)
    stack = img[..., None] if img.ndim == 2 else img
    d = int(patch_size)
    if stack.shape[0] < d or stack.shape[1] < d:
        raise InvalidArgumentError(f"image of shape {img.shape[:2]} is smaller than one {d} x {d} patch")
    X = _patch_matrix(stack, d, int(stride))
    X -= X.mean(axis=0, dtype=np.float64).astype(np.float32)
    if X.shape[0] < 2 * X.shape[1]:
        raise InvalidArgumentError(
            f"only {X.shape[0]} patches for {X.shape[1]} dimensions: use a larger image, a smaller "
            "patch_size or a smaller stride"
        )
    return _covariance_eigenvalues(X)


def algorithm1_sigma(eigenvalues) -> float:
    """Steps 5-11: drop the largest eigenvalues until mean == median; sigma = sqrt(mean)."""
    lam = np.maximum(np.sort(np.asarray(eigenvalues, float)), 0.0)  # round-off can give -1e-12
    csum = np.cumsum(lam)
    for k in range(lam.size, 0, -1):  # {lambda_j}, the k smallest eigenvalues
        tau = csum[k - 1] / k
        sub = lam[:k]
        if np.count_nonzero(sub > tau) == np.count_nonzero(sub < tau):
            return float(np.sqrt(tau))
    return float(np.sqrt(lam[0]))  # not reached: k = 1 always passes


def _estimate(stack, d: int, stride: int, weak_texture: bool) -> float:
    """sigma of one grey channel (H, W, 1) or of joint colour patches (H, W, c)."""
    if stack.shape[0] < d or stack.shape[1] < d:
        raise InvalidArgumentError(f"image of shape {stack.shape[:2]} is smaller than one {d} x {d} patch")
    X = _patch_matrix(stack, d, stride)
    X -= X.mean(axis=0, dtype=np.float64).astype(np.float32)  # centre before the float32 product
    r = X.shape[1]
    if X.shape[0] < 2 * r:
        raise InvalidArgumentError(
            f"only {X.shape[0]} patches for {r} dimensions: use a larger image, a smaller patch_size "
            "or a smaller stride"
        )
    sigma = algorithm1_sigma(_covariance_eigenvalues(X))
    if not weak_texture:
        return sigma
    # Liu, Tanaka & Okutomi (2013): for pure noise, tr(G^T G) ~ Gamma(r/2, 2 sigma^2 tr(D^T D) / r).
    xi = _gradient_energy(stack, d, stride)
    trace_DtD = 4.0 * d * (d - 1) * stack.shape[2]
    quantile = gamma.ppf(WEAK_TEXTURE_CONFIDENCE, a=r / 2.0, scale=2.0 * trace_DtD / r)
    for _ in range(_WEAK_TEXTURE_ITERATIONS):
        weak = xi < sigma**2 * quantile
        if np.count_nonzero(weak) < 2 * r:  # too few flat patches (or sigma = 0): keep the estimate
            break
        new = algorithm1_sigma(_covariance_eigenvalues(X[weak]))
        converged = abs(new - sigma) <= 1e-3 * max(sigma, 1e-12)
        sigma = new
        if converged:
            break
    return sigma


def estimate_noise_sigma(
    image,
    *,
    patch_size: int = 7,
    stride: int | None = None,
    weak_texture: bool = True,
    channels: str = "separate",
    average: bool = True,
    max_patches: int = 60_000,
):
    """Noise standard deviation of ``image`` by Algorithm 1 (Chen, Zhu & Heng, ICCV 2015).

    Parameters
    ----------
    image : ndarray (H, W) or (H, W, 3|4)
        8-bit or float, grey or colour (RGBA: alpha ignored). sigma is returned
        in the units of the pixel values (grey levels for uint8).
    patch_size : int
        d, the patch side (default 7: r = 49 dimensions per channel).
    stride : int, optional
        Step between patch positions (1 = every patch, as printed). Default:
        :func:`auto_stride` (>= 3, at most ``max_patches`` patches).
    weak_texture : bool
        Restrict the patches to weakly textured ones (Liu et al. 2013), see the
        module docstring. False: Algorithm 1 exactly as printed.
    channels : {"separate", "joint"}
        Colour: estimate each channel on its own (default), or use the
        c d^2-dimensional colour patches of Algorithm 1.
    average : bool
        For "separate" colour estimates, return the mean of the channel sigmas
        (a float); else an array with one sigma per channel.
    max_patches : int
        Patch budget of the automatic stride.

    Returns
    -------
    float (or ndarray (3,) for colour with ``average=False``)

    Raises
    ------
    TypeError
        If ``image`` is not an integer or float array.
    ValueError
        For a bad shape, non-finite pixels, a bad option, or an image too small
        for the patch size and stride.
    """
    img = _validate(image)
    if int(patch_size) != patch_size or patch_size < 2:
        raise InvalidArgumentError(f"patch_size must be an integer >= 2; got {patch_size!r}")
    if stride is None:
        stride = auto_stride(img.shape, int(patch_size), max_patches)
    if int(stride) != stride or stride < 1:
        raise InvalidArgumentError(f"stride must be an integer >= 1; got {stride!r}")
    if channels not in ("separate", "joint"):
        raise InvalidArgumentError(f"channels must be one of ['joint', 'separate']; got {channels!r}")
    d, s = int(patch_size), int(stride)
    if img.ndim == 2:
        return _estimate(img[..., None], d, s, weak_texture)
    if channels == "joint":
        return _estimate(img, d, s, weak_texture)
    sig = np.array([_estimate(img[..., c : c + 1], d, s, weak_texture) for c in range(3)])
    return float(sig.mean()) if average else sig
