"""Stereo camera model (dissertation section 3.2): projection, triangulation, visibility."""

from vsdrake.camera.stereo import (  # noqa: F401
    ZED2,
    InvalidDisparityError,
    InvalidPointError,
    PointBehindCameraError,
    StereoCamera,
    marker_depth_limit,
)
