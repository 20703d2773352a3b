"""Thin Drake LeafSystems wrapping vsdrake's pure functions."""

from vsdrake.systems.maps import CameraAndToolMap, CameraOnRobotMap  # noqa: F401
