"""Image averaging of N frames taken at one pose (eqs. 1.4-1.5) and N^C of section 2.3.

Averaging N frames with i.i.d. noise of standard deviation sigma leaves
sigma / sqrt(N) (eq. 1.5); to reach sigma_target one needs
N^C = ceil((sigma / sigma_target)^2) pictures (section 2.3; the text writes the
ratio without rounding, but a number of pictures is an integer >= 1).
"""

from __future__ import annotations

import math

import numpy as np

from vsdrake.errors import InvalidArgumentError, InvalidTypeError

__all__ = ["average_images", "pictures_needed", "averaged_sigma"]


def average_images(frames) -> np.ndarray:
    """Pixel-wise mean of N frames taken at one pose, eq. (1.5), as float64.

    Parameters
    ----------
    frames : sequence of ndarray, or ndarray (N, H, W[, C])
        Frames of identical shape (uint8 or float grey levels).

    Returns
    -------
    ndarray (H, W[, C]) float64
        Not rounded: re-quantising to 8 bits would add 1/sqrt(12) grey levels of noise.
    """
    if isinstance(frames, np.ndarray):
        stack = frames
        if stack.ndim < 3:
            raise InvalidArgumentError(
                f"frames must be a sequence of images or an (N, H, W[, C]) array; got shape {stack.shape}"
            )
    else:
        frames = list(frames)
        if not frames:
            raise InvalidArgumentError("average_images needs at least one frame")
        shapes = {np.shape(f) for f in frames}
        if len(shapes) != 1:
            raise InvalidArgumentError(f"all frames must have the same shape; got {sorted(shapes)}")
        stack = np.stack([np.asarray(f) for f in frames])
    if stack.shape[0] < 1:
        raise InvalidArgumentError("average_images needs at least one frame")
    if stack.dtype == bool or not (np.issubdtype(stack.dtype, np.integer) or np.issubdtype(stack.dtype, np.floating)):
        raise InvalidTypeError(f"frames must be uint8 or float images; got dtype {stack.dtype}")
    return stack.mean(axis=0, dtype=np.float64)


def averaged_sigma(sigma: float, n: int) -> float:
    """sigma / sqrt(N): the noise left after averaging N frames (eq. 1.5)."""
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InvalidArgumentError(f"sigma must be a finite number >= 0; got {sigma!r}")
    if int(n) != n or n < 1:
        raise InvalidArgumentError(f"the number of frames must be an integer >= 1; got {n!r}")
    return float(sigma) / math.sqrt(n)


def pictures_needed(sigma: float, sigma_target: float) -> int:
    """N^C = ceil((sigma / sigma_target)^2), at least 1 (section 2.3, eq. 1.5).

    Raises
    ------
    ValueError
        If ``sigma_target <= 0`` (no finite number of pictures reaches it), or
        ``sigma`` is negative or not finite.
    """
    if not (np.isfinite(sigma_target) and sigma_target > 0):
        raise InvalidArgumentError(f"sigma_target must be a finite number > 0; got {sigma_target!r}")
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InvalidArgumentError(f"sigma must be a finite number >= 0; got {sigma!r}")
    ratio2 = (float(sigma) / float(sigma_target)) ** 2
    # Guard against round-off such as (0.3 / 0.1)^2 = 9.000000000000002.
    return max(1, math.ceil(ratio2 * (1 - 1e-12)))
