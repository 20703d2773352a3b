"""LeafSystems for the analytic camera maps (the blue "model" blocks of Figs. 2.7-2.9).

Their ports match the rendered-image path (``FeaturesFromImages``), so a
diagram can switch between analytic and rendered features.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.maps.mimo import (
    ToolModel,
    VisualModel,
    h_map,
    points_in_camera_visual,
    psi,
    tool_points_in_camera,
    tool_view_margin,
)
from vsdrake.maps.references import reference_tied_features

__all__ = ["CameraOnRobotMap", "CameraAndToolMap", "FramePrediction", "ReferenceTiedTarget"]


class _FeatureMap(LeafSystem):
    def __init__(self, n_points: int):
        super().__init__()
        self._n = n_points
        self._q_port = self.DeclareVectorInputPort(name="q", size=6)
        # The outputs are functions of q alone: only a new q invalidates them (not every time or state change of
        # the diagram, which all-sources outputs subscribe to).
        q_only = {self.input_port_ticket(self._q_port.get_index())}
        self.DeclareVectorOutputPort(
            "image_features", BasicVector(3 * n_points), self._calc_image_features, prerequisites_of_calc=q_only
        )
        self.DeclareVectorOutputPort(
            "features_valid", BasicVector(n_points), self._calc_features_valid, prerequisites_of_calc=q_only
        )
        self.DeclareVectorOutputPort(
            "view_margin", BasicVector(1), self._calc_view_margin, prerequisites_of_calc=q_only
        )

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

    def _calc_view_margin(self, context, output):
        output.SetAtIndex(0, tool_view_margin(self._q_port.Eval(context), self._model))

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
            raise InvalidTypeError(f"feature_map must be callable q -> features; got {type(feature_map).__name__}")
        if int(n_points) != n_points or n_points < 1:
            raise InvalidArgumentError(f"n_points must be an integer >= 1; got {n_points!r}")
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


class ReferenceTiedTarget(LeafSystem):
    """Desired tool features tied to the observed reference markers R1..R3 (issue 11, item 3).

    .. pydrake_system::

        name: ReferenceTiedTarget
        input_ports:
        - reference_features
        - reference_valid
        output_ports:
        - desired_features
        - reference_frames
        - reference_rms_px
        - tracked_references
        - tracked_valid

    The camera is held still while the tool moves (section 6.1), so each reference marker's
    features are a constant of the run, and each marker is estimated on its own from the
    frames in which it is seen (the tool robot may hide one marker at the start and another at
    the target). At t = 0 (an initialization event) and then every ``period`` s (the camera's
    frames) the input is read while some marker has fewer than ``num_frames`` readings. A
    marker's first valid reading only *seeds* its track: its window was centred on the model's
    prediction, which a camera-mount error moves by several pixels (an off-centre window
    biases the window path, docs/errata.md V11). Its next ``num_frames`` valid readings, whose
    windows follow ``tracked_references`` (connect it to the reference detector's prediction
    through a :class:`~vsdrake.systems.vision.TrackedPrediction`), go into a running mean.
    Once every marker has a track, the camera pose relative to the workpiece is estimated
    from the tracks and the target's tool markers are projected through it
    (:func:`vsdrake.maps.references.reference_tied_features`); ``reference_rms_px`` is that
    pose's image residual (a few hundredths of a pixel; larger if a reading was biased, e.g. by
    a partly hidden marker). Until then the output is ``fallback`` (the model-generated target,
    eq. 6.21) and ``reference_rms_px`` is NaN. ``reference_frames`` is the fewest readings
    averaged for any marker.

    Parameters
    ----------
    p_BR : (n, 3) reference markers, p_BI_target : (k, 3) the target's tool markers, both in the
        same frame B (V-bar); camera : the model's StereoCamera (pixels of the input);
    fallback : (3k,) ; period : s ; num_frames : int >= 1 ;
    cut_time : s, optional: the camera feed is cut there (no frame is taken after it).
    """

    def __init__(
        self, p_BR, p_BI_target, camera, fallback, period: float, num_frames: int = 15, cut_time: float | None = None
    ):
        super().__init__()
        self._cut = np.inf if cut_time is None else float(cut_time)
        if not (np.isfinite(period) and period > 0):
            raise InvalidArgumentError(f"period must be > 0 s; got {period!r}")
        if isinstance(num_frames, bool) or int(num_frames) != num_frames or num_frames < 1:
            raise InvalidArgumentError(f"num_frames must be an integer >= 1; got {num_frames!r}")
        self._p_BR = np.asarray(p_BR, float)
        self._p_BI = np.asarray(p_BI_target, float)
        self._camera = camera
        self._num = int(num_frames)
        n_ref, k = self._p_BR.shape[0], self._p_BI.shape[0]
        fallback = np.asarray(fallback, float)
        if fallback.shape != (3 * k,):
            raise InvalidArgumentError(f"fallback must hold {3 * k} features; got shape {fallback.shape}")
        self._n_ref, self._k = n_ref, k
        m = 3 * n_ref
        #: state slices: per-marker sums of the averaged readings, readings per marker, tracks, rms, desired
        ends = np.cumsum([m, n_ref, m, 1, 3 * k])
        self._sum, self._count, self._track, self._rms, self._desired = (
            slice(0, ends[0]),
            slice(ends[0], ends[1]),
            slice(ends[1], ends[2]),
            ends[2],
            slice(ends[3], ends[4]),
        )
        self._features = self.DeclareVectorInputPort("reference_features", m)
        self._valid = self.DeclareVectorInputPort("reference_valid", n_ref)
        self._state = self.DeclareDiscreteState(
            np.r_[np.zeros(m), np.zeros(n_ref), np.full(m, np.nan), np.nan, fallback]
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._take)
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), 0.0, self._take)
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort("desired_features", 3 * k, self._calc_desired, ticket)
        self.DeclareVectorOutputPort("reference_frames", 1, self._calc_frames, ticket)
        self.DeclareVectorOutputPort("reference_rms_px", 1, self._calc_rms, ticket)
        self.DeclareVectorOutputPort("tracked_references", m, self._calc_track, ticket)
        self.DeclareVectorOutputPort("tracked_valid", n_ref, self._calc_track_valid, ticket)

    def _x(self, context):
        return context.get_discrete_state(self._state).get_value()

    def _take(self, context, discrete_state):
        x = self._x(context).copy()
        counts = x[self._count]
        if counts.min() >= self._num or context.get_time() > self._cut + 1e-12:
            return
        f = self._features.Eval(context).reshape(self._n_ref, 3)
        seen = (self._valid.Eval(context) > 0.5) & np.all(np.isfinite(f), axis=1)
        if not np.any(seen):
            return
        sums = x[self._sum].reshape(self._n_ref, 3)
        track = x[self._track].reshape(self._n_ref, 3)
        for i in np.flatnonzero(seen):
            if not np.all(np.isfinite(track[i])):  # the seed reading
                track[i] = f[i]
            elif counts[i] < self._num:
                sums[i] += f[i]
                counts[i] += 1
                track[i] = sums[i] / counts[i]
        x[self._sum], x[self._count], x[self._track] = sums.ravel(), counts, track.ravel()
        if np.all(np.isfinite(track)):
            x[self._desired], _, x[self._rms] = reference_tied_features(
                track.ravel(), self._p_BR, self._p_BI, self._camera
            )
        discrete_state.set_value(self._state, x)

    def _calc_desired(self, context, output):
        output.SetFromVector(self._x(context)[self._desired])

    def _calc_frames(self, context, output):
        output.SetAtIndex(0, self._x(context)[self._count].min())

    def _calc_rms(self, context, output):
        output.SetAtIndex(0, self._x(context)[self._rms])

    def _calc_track(self, context, output):
        output.SetFromVector(self._x(context)[self._track])

    def _calc_track_valid(self, context, output):
        track = self._x(context)[self._track].reshape(self._n_ref, 3)
        output.SetFromVector(np.all(np.isfinite(track), axis=1).astype(float))
