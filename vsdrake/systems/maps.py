"""LeafSystems for the analytic camera maps (the blue "model" blocks of Figs. 2.7-2.9).

Their ports match the rendered-image path (``FeaturesFromImages``), so a
diagram can switch between analytic and rendered features.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vsdrake.maps.mimo import (
    ToolModel,
    VisualModel,
    h_map,
    points_in_camera_visual,
    psi,
    tool_points_in_camera,
)

__all__ = ["CameraOnRobotMap", "CameraAndToolMap", "FramePrediction"]


class _FeatureMap(LeafSystem):
    def __init__(self, n_points: int):
        super().__init__()
        self._n = n_points
        self._q_port = self.DeclareVectorInputPort(name="q", size=6)
        self.DeclareVectorOutputPort(
            "image_features", BasicVector(3 * n_points), self._calc_image_features
        )
        self.DeclareVectorOutputPort("features_valid", BasicVector(n_points), self._calc_features_valid)
        self.DeclareVectorOutputPort("view_margin", BasicVector(1), self._calc_view_margin)

    def _points(self, q):  # pragma: no cover - overridden
        raise NotImplementedError

    def _features(self, q):  # pragma: no cover - overridden
        raise NotImplementedError

    def _camera(self):  # pragma: no cover - overridden
        raise NotImplementedError

    def _calc_image_features(self, context, output):
        q = self._q_port.Eval(context)
        # Markers behind the camera have no image: NaN, with features_valid = 0.
        output.SetFromVector(self._features(q))

    def _calc_view_margin(self, context, output):
        output.SetAtIndex(0, self._camera().view_margin(self._points(self._q_port.Eval(context))))

    def _calc_features_valid(self, context, output):
        q = self._q_port.Eval(context)
        if getattr(self._model, "literal_projection", False):  # the printed scenarios' algebra: always "seen"
            output.SetFromVector(np.ones(self._n))
            return
        output.SetFromVector(self._camera().visible(self._points(q)).astype(float))


class CameraOnRobotMap(_FeatureMap):
    """Psi of eq. (3.129): camera-robot joints -> stereo features of R1..R3.

    .. pydrake_system::

        name: CameraOnRobotMap
        input_ports:
        - q
        output_ports:
        - image_features
        - features_valid
        - view_margin

    ``image_features`` is [u_l, u_r, v] per reference marker (9 values, pixels);
    ``features_valid`` is 1 per marker that is in front of the camera, inside
    both images and within the depth range, else 0 (a marker behind the camera
    has NaN features). ``view_margin`` is :meth:`StereoCamera.view_margin` of the
    markers (px to the nearest image border, < 0 when any is out of view).
    """

    def __init__(self, model: VisualModel):
        self._model = model
        super().__init__(model.n_points)

    def _points(self, q):
        return points_in_camera_visual(q, self._model)

    def _features(self, q):
        return psi(q, self._model, allow_behind=True)

    def _camera(self):
        return self._model.camera


class CameraAndToolMap(_FeatureMap):
    """H of eq. (3.154): tool-robot joints -> stereo features of the tool markers.

    .. pydrake_system::

        name: CameraAndToolMap
        input_ports:
        - q
        output_ports:
        - image_features
        - features_valid
        - view_margin

    The camera is static at the pose stored in the :class:`ToolModel`.
    """

    def __init__(self, model: ToolModel):
        self._model = model
        super().__init__(model.n_points)

    def _points(self, q):
        return tool_points_in_camera(q, self._model)

    def _features(self, q):
        return h_map(q, self._model, allow_behind=True)

    def _camera(self):
        return self._model.camera


class FramePrediction(LeafSystem):
    """The latest camera frame's features carried forward to now by the encoders.

    .. pydrake_system::

        name: FramePrediction
        input_ports:
        - frame_features
        - frame_q
        - q
        output_ports:
        - image_features

    A camera delivers a frame every 1 / fps s; the controller runs faster. Between frames the
    joints move, and the encoders (read at every update) say by how much. The output is

        p(t) = p_frame + F(q(t)) - F(q_frame)

    with F the controller's analytic map (H or Psi) and q_frame the encoder reading held at the
    frame's instant: the camera fixes where the markers are, the encoders and the model only
    the small increment since the frame (a first-order error in the model's parameters scales
    the increment, not the measurement). Missing markers (NaN) stay missing.

    Parameters
    ----------
    feature_map : callable
        q (6,) -> features (3n,), e.g. ``lambda q: h_map(q, model, allow_behind=True)``.
    n_points : int
    """

    def __init__(self, feature_map, n_points: int):
        super().__init__()
        if not callable(feature_map):
            raise TypeError(f"feature_map must be callable q -> features; got {type(feature_map).__name__}")
        if int(n_points) != n_points or n_points < 1:
            raise ValueError(f"n_points must be an integer >= 1; got {n_points!r}")
        self._map = feature_map
        self._frame = self.DeclareVectorInputPort("frame_features", 3 * int(n_points))
        self._frame_q = self.DeclareVectorInputPort("frame_q", 6)
        self._q = self.DeclareVectorInputPort("q", 6)
        self.DeclareVectorOutputPort("image_features", BasicVector(3 * int(n_points)), self._calc)

    def _calc(self, context, output):
        frame = self._frame.Eval(context)
        q, q_frame = self._q.Eval(context), self._frame_q.Eval(context)
        if np.array_equal(q, q_frame):
            output.SetFromVector(frame)
            return
        output.SetFromVector(frame + (np.asarray(self._map(q)) - np.asarray(self._map(q_frame))))
