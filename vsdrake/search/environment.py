"""Rendered mode's pure part: N at a node from noisy images (section 2.3, Fig. 2.3's "take a picture").

Algorithm 1 (:func:`estimate_noise_sigma`) estimates sigma_a from each image; the estimates are
averaged, and

    N^C = ceil((sigma_a / sigma_target)^2)                                  (section 2.3)

The renderer that takes the pictures (the ZED 2 rig's two ``RgbdSensor``s at the node's IK
solution, eq. (1.1)'s noise) is :class:`vsdrake.diagrams.rendered_environment.RenderedEnvironment`.
"""

from __future__ import annotations

import numpy as np

from vsdrake.camera import ZED2
from vsdrake.errors import InvalidArgumentError
from vsdrake.vision.averaging import pictures_needed
from vsdrake.vision.noise_estimation import estimate_noise_sigma

__all__ = ["default_search_camera", "estimate_pictures_from_images"]


def default_search_camera():
    """Rendered-mode rig: the ZED 2 at 480 x 270, a quarter of 1920 x 1080 per axis.

    Noise estimation needs flat patches, not marker detail; a pair renders in ~40 ms on 2 cores
    and Algorithm 1 takes ~40 ms per image (960 x 540: ~70 ms and ~140 ms).
    """
    return ZED2.scaled(480, 270)


def estimate_pictures_from_images(images, sigma_target: float, **estimator_options) -> tuple[float, int]:
    """(sigma_a, N^C) from one or more noisy images of one pose: Algorithm 1 per image, averaged.

    ``estimator_options`` go to :func:`vsdrake.vision.estimate_noise_sigma` (e.g. ``weak_texture``).
    """
    if not (np.isfinite(sigma_target) and sigma_target > 0):
        raise InvalidArgumentError(f"sigma_target must be a finite number > 0; got {sigma_target!r}")
    images = list(images)
    if not images:
        raise InvalidArgumentError("estimate_pictures_from_images needs at least one image")
    sigma = float(np.mean([estimate_noise_sigma(img, **estimator_options) for img in images]))
    return sigma, pictures_needed(sigma, sigma_target)
