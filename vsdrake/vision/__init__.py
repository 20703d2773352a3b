"""Vision (the HIL camera path): image noise, averaging, noise-level estimation, marker detection.

Pure numpy/OpenCV; the LeafSystems are in :mod:`vsdrake.systems.vision` and the
rendering rig in :mod:`vsdrake.diagrams.stereo_rig`.
"""

from vsdrake.vision.averaging import average_images, averaged_sigma, pictures_needed  # noqa: F401
from vsdrake.vision.detection import (  # noqa: F401
    COLOURS,
    REFERENCE_MARKERS,
    TOOL_MARKERS,
    DetectorParams,
    ImageFormatError,
    MarkerSpec,
    StereoDetection,
    assign_markers,
    colour_score,
    detect_stereo_features,
    find_marker_candidates,
    refine_center,
    silhouette_center,
    silhouette_coverage,
    sphere_image_centre_offset,
    sphere_silhouette_fit,
    stereo_pairs,
)
from vsdrake.vision.noise import NoiseField, NoiseWell, add_image_noise  # noqa: F401
from vsdrake.vision.noise_estimation import algorithm1_sigma, estimate_noise_sigma, noise_eigenvalues  # noqa: F401
from vsdrake.vision.supersampling import WindowGeometry, bin_window, marker_window_half_size, window_geometry  # noqa: F401
