"""Thin Drake LeafSystems wrapping vsdrake's pure functions."""

from vsdrake.systems.feedforward import IkFeedforward  # noqa: F401,E402
from vsdrake.systems.maps import CameraAndToolMap, CameraOnRobotMap  # noqa: F401
