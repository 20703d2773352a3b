"""LeafSystems of the HIL camera path (the red blocks of Figs. 2.4-2.8).

- :class:`ImageNoise`: eqs. (1.1)-(1.2) on a rendered image, sigma from a
  :class:`~vsdrake.vision.NoiseField` at the camera position.
- :class:`ImageAverager`: the mean of N frames taken at one pose (eqs. 1.4-1.5).
- :class:`FeaturesFromImages`: marker detection in the stereo pair, with the
  output ports of the analytic map systems (``image_features``,
  ``features_valid``), so a diagram switches between ``features="model"`` and
  ``features="rendered"`` (:func:`vsdrake.diagrams.stereo_rig.add_feature_source`).

Each is a thin shell over a pure function of :mod:`vsdrake.vision`.
"""

from __future__ import annotations

import functools

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import ClippingRange, ColorRenderCamera, QueryObject, RenderCameraCore
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem, ValueProducer
from pydrake.systems.sensors import CameraInfo, ImageRgba8U

from vsdrake.camera.stereo import ZED2, StereoCamera
from vsdrake.errors import InvalidArgumentError
from vsdrake.maps import ToolModel, VisualModel, h_map, psi
from vsdrake.vision.averaging import average_images
from vsdrake.vision.detection import (
    REFERENCE_MARKERS,
    TOOL_MARKERS,
    DetectorParams,
    MarkerSpec,
    as_rgb,
    detect_stereo_features,
)
from vsdrake.vision.noise import NoiseField, add_image_noise
from vsdrake.vision.render_windows import detector_read_regions, render_rectangles
from vsdrake.vision.supersampling import bin_window, marker_window_half_size, window_geometry

__all__ = [
    "ImageNoise",
    "ImageAverager",
    "FeaturesFromImages",
    "SupersampledStereoWindows",
    "WindowedStereoRender",
    "CameraFeedCut",
    "TrackedPrediction",
]


@functools.lru_cache(maxsize=512)
def _window_geometry(camera: StereoCamera, uc: int, vc: int, half: int, k: int):
    """window_geometry, cached: it depends on the window centre only through its rounded pixel (read-only result)."""
    return window_geometry(camera, uc, vc, half, k)


def _image_value(camera: StereoCamera):
    return AbstractValue.Make(ImageRgba8U(int(camera.width), int(camera.height)))


def _to_rgba8(rgb, out: ImageRgba8U) -> None:
    """Write an (H, W, 3) array (uint8 or float, rounded and clipped) into an ImageRgba8U."""
    if rgb.dtype != np.uint8:
        rgb = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
    out.mutable_data[:, :, :3] = rgb
    out.mutable_data[:, :, 3] = 255


class ImageNoise(LeafSystem):
    """Additive Gaussian (eq. 1.1) and optional Poisson (eq. 1.2) noise on an RGBA image, 8-bit output.

    .. pydrake_system::

        name: ImageNoise
        input_ports:
        - rgb_image
        - camera_position (optional)
        output_ports:
        - rgb_image
        - noise_sigma

    sigma = ``noise_field(p_WC)`` with p_WC from the ``camera_position`` input
    (3, world frame, m); if that port is not connected, ``default_position``
    is used. The noise realisation is a function of the seed and the context
    time only, so the same seed and time give the same image (and frames at
    different times are independent).

    Parameters
    ----------
    noise_field : NoiseField or float
        sigma in 8-bit grey levels (a float means a constant field).
    camera : StereoCamera
        Image size.
    seed : int
        Use different seeds for the two lenses.
    poisson_gain : float, optional
        Signal-dependent part a (variance a w), eq. (1.2).
    default_position : (3,) array
        Camera position used when ``camera_position`` is not connected.
    """

    def __init__(
        self,
        noise_field,
        camera: StereoCamera = ZED2,
        *,
        seed: int = 0,
        poisson_gain: float | None = None,
        default_position=(0.0, 0.0, 0.0),
    ):
        super().__init__()
        self._field = noise_field if isinstance(noise_field, NoiseField) else NoiseField.constant(float(noise_field))
        if int(seed) != seed or seed < 0:
            raise InvalidArgumentError(f"seed must be an integer >= 0; got {seed!r}")
        self._seed = int(seed)
        self._gain = poisson_gain
        self._default_position = np.asarray(default_position, float)
        self._field.sigma(self._default_position)  # validates the position
        self._camera = camera
        self._image_port = self.DeclareAbstractInputPort("rgb_image", _image_value(camera))
        self._position_port = self.DeclareVectorInputPort(name="camera_position", size=3)
        self.DeclareAbstractOutputPort(
            "rgb_image",
            lambda: _image_value(camera),
            self._calc_noisy_image,
            prerequisites_of_calc={self.all_input_ports_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort("noise_sigma", BasicVector(1), self._calc_noise_sigma)

    def _sigma(self, context) -> float:
        p = self._position_port.Eval(context) if self._position_port.HasValue(context) else self._default_position
        return float(self._field.sigma(p))

    def _calc_noise_sigma(self, context, output):
        output.SetFromVector([self._sigma(context)])

    def _calc_noisy_image(self, context, output):
        rgb = as_rgb(self._image_port.Eval(context), self._camera)
        rng = np.random.default_rng([self._seed, int(round(context.get_time() * 1e6))])
        noisy = add_image_noise(rgb, self._sigma(context), rng, poisson_gain=self._gain)
        _to_rgba8(noisy, output.get_mutable_value())


class ImageAverager(LeafSystem):
    """The mean of N frames taken at one pose, eqs. (1.4)-(1.5): in blocks, or running while the camera is still.

    .. pydrake_system::

        name: ImageAverager
        input_ports:
        - rgb_image
        - motion (optional)
        output_ports:
        - rgb_image
        - frames_averaged

    Every ``period`` seconds the input frame is taken (abstract state).

    - ``mode="block"`` (eq. 1.5 as printed): when N frames have been taken, their mean (rounded
      to 8 bits) is latched on ``rgb_image`` and the sum restarts; the measurement rate is
      1 / (N period). Before the first N frames the output is the mean of the frames so far.
    - ``mode="running"``: the output is the recursive mean m += (frame - m) / n with
      n = min(frames since the last restart, N), updated at every frame, so the rate stays
      1 / period. After N frames it is an exponential average of weight 1 / N (noise variance
      sigma^2 / (2N - 1)). The average restarts from the newest frame when the ``motion`` input
      (e.g. the markers' predicted image features, from the encoders) has moved by more than
      ``motion_tolerance_px`` since the average began: frames of a moving camera are not
      averaged together.

    ``frames_averaged`` says how many frames the output holds (0 before the first update).
    Rounding to 8 bits adds 1/sqrt(12) = 0.29 grey levels of noise: sigma_out^2 = sigma^2 / N + 1/12.
    """

    def __init__(
        self,
        num_frames: int,
        period: float,
        camera: StereoCamera = ZED2,
        *,
        mode: str = "block",
        motion_size: int = 0,
        motion_tolerance_px: float = 0.05,
    ):
        super().__init__()
        if int(num_frames) != num_frames or num_frames < 1:
            raise InvalidArgumentError(f"num_frames must be an integer >= 1; got {num_frames!r}")
        if not (np.isfinite(period) and period > 0):
            raise InvalidArgumentError(f"period must be > 0 s; got {period!r}")
        if mode not in ("block", "running"):
            raise InvalidArgumentError(f"mode must be 'block' or 'running'; got {mode!r}")
        if not (np.isfinite(motion_tolerance_px) and motion_tolerance_px > 0):
            raise InvalidArgumentError(f"motion_tolerance_px must be > 0; got {motion_tolerance_px!r}")
        self._n = int(num_frames)
        self._mode = mode
        self._tol = float(motion_tolerance_px)
        self._camera = camera
        self._image_port = self.DeclareAbstractInputPort("rgb_image", _image_value(camera))
        self._motion_port = self.DeclareVectorInputPort("motion", max(int(motion_size), 1))
        shape = (int(camera.height), int(camera.width), 3)
        self._state = self.DeclareAbstractState(
            AbstractValue.Make({"sum": np.zeros(shape), "count": 0, "mean": np.zeros(shape), "held": 0, "ref": None})
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(float(period), 0.0, self._take_frame)
        self.DeclareAbstractOutputPort(
            "rgb_image",
            lambda: _image_value(camera),
            self._calc_average,
            prerequisites_of_calc={self.abstract_state_ticket(self._state)},
        )
        self.DeclareVectorOutputPort(
            "frames_averaged",
            BasicVector(1),
            self._calc_frames_averaged,
            prerequisites_of_calc={self.abstract_state_ticket(self._state)},
        )

    @property
    def num_frames(self) -> int:
        return self._n

    @property
    def mode(self) -> str:
        return self._mode

    def _moved(self, context, ref) -> tuple[bool, object]:
        if not self._motion_port.HasValue(context):
            return False, None
        m = np.array(self._motion_port.Eval(context), float)
        if ref is None:
            return True, m
        d = np.abs(m - ref)
        return bool(np.any(d[np.isfinite(d)] > self._tol) or np.any(np.isfinite(m) != np.isfinite(ref))), m

    def _take_frame(self, context, state):
        old = context.get_abstract_state(self._state).get_value()
        frame = as_rgb(self._image_port.Eval(context), self._camera).astype(float)
        if self._mode == "running":
            moved, m = self._moved(context, old["ref"])
            if old["count"] == 0 or moved:
                new = {"sum": old["sum"], "count": 1, "mean": frame, "held": 1, "ref": m}
            else:
                n = min(old["count"] + 1, self._n)
                mean = old["mean"] + (frame - old["mean"]) / n
                new = {"sum": old["sum"], "count": n, "mean": mean, "held": n, "ref": old["ref"]}
            state.get_mutable_abstract_state(self._state).set_value(new)
            return
        total = old["sum"] + frame
        count = old["count"] + 1
        new = {"sum": total, "count": count, "mean": old["mean"], "held": old["held"], "ref": None}
        if count >= self._n:  # eq. (1.5): N frames taken, latch their mean and start again
            new = {
                "sum": np.zeros_like(total),
                "count": 0,
                "mean": average_images([total / count]),
                "held": count,
                "ref": None,
            }
        elif old["held"] < self._n:  # still filling the first batch: show the running mean
            new["mean"], new["held"] = total / count, count
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _calc_average(self, context, output):
        _to_rgba8(context.get_abstract_state(self._state).get_value()["mean"], output.get_mutable_value())

    def _calc_frames_averaged(self, context, output):
        output.SetFromVector([float(context.get_abstract_state(self._state).get_value()["held"])])


class FeaturesFromImages(LeafSystem):
    """Stereo features of markers detected in the rendered (or noisy, or averaged) images.

    .. pydrake_system::

        name: FeaturesFromImages
        input_ports:
        - left_rgb_image
        - right_rgb_image
        - predicted_features (optional)
        - left_full_rgb_image (optional)
        - right_full_rgb_image (optional)
        output_ports:
        - image_features
        - features_valid

    ``image_features`` is [u_l, u_r, v] per marker in the given order (3n
    values, pixels, :mod:`vsdrake.camera`'s convention; NaN where invalid) and
    ``features_valid`` 1 per detected marker, else 0: the ports of
    :class:`~vsdrake.systems.CameraOnRobotMap` / ``CameraAndToolMap``.

    Identities are assigned against ``predicted_features`` (3n; e.g. the
    previous output through a delay, or an estimator's model features; NaN
    entries are not searched) or, if that port is not connected, against
    ``nominal_features``. With ``roi=True`` only windows around the
    predictions are searched (tracking; the full frame if a marker is lost).
    When ``left_rgb_image`` / ``right_rgb_image`` hold only the rendered tracking windows
    (:class:`WindowedStereoRender`), connect the full frames to ``left_full_rgb_image`` /
    ``right_full_rgb_image``: they are evaluated (rendered) only when a marker is lost.

    Parameters
    ----------
    markers : sequence of MarkerSpec
    nominal_features : array (3n,)
        Default prediction, e.g. the analytic map at the nominal poses.
    camera : StereoCamera
        Intrinsics of the rig (the images must have its size).
    params : DetectorParams
    roi : bool
    """

    def __init__(
        self,
        markers,
        nominal_features,
        camera: StereoCamera = ZED2,
        params: DetectorParams = DetectorParams(),
        *,
        roi: bool = False,
    ):
        super().__init__()
        self._markers = tuple(markers)
        if not self._markers or not all(isinstance(m, MarkerSpec) for m in self._markers):
            raise InvalidArgumentError("markers must be a non-empty sequence of MarkerSpec")
        n = len(self._markers)
        nominal = np.asarray(nominal_features, float).reshape(-1)
        if nominal.size != 3 * n:
            raise InvalidArgumentError(f"nominal_features must have {3 * n} entries; got {nominal.size}")
        self._nominal = nominal
        self._camera = camera
        self._params = params
        self._roi = bool(roi)
        self._left_port = self.DeclareAbstractInputPort("left_rgb_image", _image_value(camera))
        self._right_port = self.DeclareAbstractInputPort("right_rgb_image", _image_value(camera))
        self._predicted_port = self.DeclareVectorInputPort(name="predicted_features", size=3 * n)
        self._full_ports = [
            self.DeclareAbstractInputPort(f"{s}_full_rgb_image", _image_value(camera)) for s in ("left", "right")
        ]
        self._detection = self.DeclareCacheEntry(
            description="stereo detection",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_detection),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        self.DeclareVectorOutputPort(
            "image_features",
            BasicVector(3 * n),
            self._calc_image_features,
            prerequisites_of_calc={self._detection.ticket()},
        )
        self.DeclareVectorOutputPort(
            "features_valid",
            BasicVector(n),
            self._calc_features_valid,
            prerequisites_of_calc={self._detection.ticket()},
        )

    @classmethod
    def for_tool(cls, scene, camera: StereoCamera = ZED2, *, q_V=None, q_T=None, **kwargs) -> "FeaturesFromImages":
        """I1, I2 (I3 if ``scene.tool.use_third_marker``), predicted by H at q_T (default q_T_target)."""

        model = ToolModel.from_scene(scene, q_V=q_V, camera=camera)
        q_T = scene.q_T_target() if q_T is None else q_T
        kwargs.setdefault("params", DetectorParams(marker_diameter=float(scene.marker_diameter)))
        return cls(TOOL_MARKERS[: model.n_points], h_map(q_T, model, allow_behind=True), camera, **kwargs)

    @classmethod
    def for_reference(cls, scene, camera: StereoCamera = ZED2, *, q_V=None, **kwargs) -> "FeaturesFromImages":
        """R1..R3, predicted by Psi at q_V (default q-bar_V)."""

        model = VisualModel.from_scene(scene, camera=camera)
        q_V = scene.q_V_nominal() if q_V is None else q_V
        kwargs.setdefault("params", DetectorParams(marker_diameter=float(scene.marker_diameter)))
        return cls(REFERENCE_MARKERS, psi(q_V, model, allow_behind=True), camera, **kwargs)

    @property
    def markers(self) -> tuple:
        return self._markers

    @property
    def params(self) -> DetectorParams:
        return self._params

    @property
    def roi(self) -> bool:
        return self._roi

    def _calc_detection(self, context, value):
        predicted = self._predicted_port.Eval(context) if self._predicted_port.HasValue(context) else self._nominal
        left, right = self._left_port.Eval(context), self._right_port.Eval(context)

        def full():  # only on a fallback: HasValue evaluates (renders) a connected port
            if all(port.HasValue(context) for port in self._full_ports):
                return tuple(port.Eval(context) for port in self._full_ports)
            return left, right

        detection = detect_stereo_features(
            left,
            right,
            self._markers,
            predicted,
            self._camera,
            self._params,
            roi=self._roi,
            full_frames=full,
        )
        value.set_value(detection)

    def _calc_image_features(self, context, output):
        output.SetFromVector(self._detection.Eval(context).flat_features)

    def _calc_features_valid(self, context, output):
        output.SetFromVector(self._detection.Eval(context).valid.astype(float))


def _declare_stereo_image_outputs(system: LeafSystem, camera) -> None:
    """``left_rgb_image`` / ``right_rgb_image`` outputs of ``camera``'s size, computed by ``system._calc_image(context,
    output, lens)`` from all its inputs (the rig's image outputs, as the RgbdSensor pair's)."""
    for lens, name in enumerate(("left", "right")):
        system.DeclareAbstractOutputPort(
            f"{name}_rgb_image",
            lambda: _image_value(camera),
            lambda context, output, lens=lens: system._calc_image(context, output, lens),
            prerequisites_of_calc={system.all_input_ports_ticket()},
        )


class SupersampledStereoWindows(LeafSystem):
    """The stereo pair with pixel-area integration in windows around the predicted markers.

    .. pydrake_system::

        name: SupersampledStereoWindows
        input_ports:
        - geometry_query
        - left_rgb_image
        - right_rgb_image
        - predicted_features
        output_ports:
        - left_rgb_image
        - right_rgb_image

    Each output is its lens's full frame (from the ``RgbdSensor``) with every predicted
    marker's window replaced by the pixel-area integrated render of that window
    (:mod:`vsdrake.vision.supersampling`: a virtual camera at the lens, turned to the
    window, ~k x k rays per sensor pixel, each ray binned into the pixel it crosses,
    rounded to 8 bits). Markers whose prediction is NaN, behind the camera or out of the
    image keep the point-sampled frame. The window half-size follows the predicted depth
    (disparity) so that the marker and ``margin_px`` of background fit in.

    Parameters
    ----------
    camera : StereoCamera
        The rig's intrinsics (the images must have its size).
    lenses : ((FrameId, RigidTransform), (FrameId, RigidTransform))
        Parent body frame and pose of the left and right lens (the RgbdSensors' mounting).
    n_markers : int
        Markers in ``predicted_features`` ([u_l, u_r, v] each, rig pixels).
    samples_per_pixel : int
        k (>= 2; 1 would only re-render the point-sampled frame).
    marker_diameter : float
        m, for the window size.
    renderer_name : str
    """

    def __init__(
        self,
        camera: StereoCamera,
        lenses,
        n_markers: int,
        *,
        samples_per_pixel: int = 3,
        marker_diameter: float = 0.012,
        margin_px: float = 12.0,
        renderer_name: str = "vtk",
    ):
        super().__init__()
        k = int(samples_per_pixel)
        if k != samples_per_pixel or k < 2:
            raise InvalidArgumentError(f"samples_per_pixel must be an integer >= 2; got {samples_per_pixel!r}")
        if int(n_markers) != n_markers or n_markers < 1:
            raise InvalidArgumentError(f"n_markers must be an integer >= 1; got {n_markers!r}")
        if not (np.isfinite(marker_diameter) and marker_diameter > 0):
            raise InvalidArgumentError(f"marker_diameter must be > 0 m; got {marker_diameter!r}")
        if len(lenses) != 2:
            raise InvalidArgumentError(f"lenses must be (left, right); got {len(lenses)}")
        self._camera, self._k, self._n = camera, k, int(n_markers)
        self._lenses = tuple(lenses)
        self._diameter, self._margin, self._renderer = float(marker_diameter), float(margin_px), renderer_name
        self._query_port = self.DeclareAbstractInputPort("geometry_query", AbstractValue.Make(QueryObject()))
        self._image_ports = [
            self.DeclareAbstractInputPort(f"{s}_rgb_image", _image_value(camera)) for s in ("left", "right")
        ]
        self._predicted_port = self.DeclareVectorInputPort("predicted_features", 3 * self._n)
        _declare_stereo_image_outputs(self, camera)

    @property
    def samples_per_pixel(self) -> int:
        return self._k

    def windows(self, predicted, lens: int):
        """WindowGeometry of every marker with a usable prediction, for lens 0 (left) or 1 (right)."""
        cam = self._camera
        out = []
        for u_l, u_r, v in np.asarray(predicted, float).reshape(self._n, 3):
            disparity = u_l - u_r
            u = u_l if lens == 0 else u_r
            if not (np.isfinite(disparity) and disparity > 0 and np.isfinite(v)):
                continue
            depth = cam.f_u * cam.baseline / disparity
            half = marker_window_half_size(cam, depth, self._diameter, self._margin)
            if not (-half <= u <= cam.width - 1 + half and -half <= v <= cam.height - 1 + half):
                continue
            out.append(_window_geometry(cam, int(round(u)), int(round(v)), int(half), self._k))
        return out

    def _calc_image(self, context, output, lens: int):
        source = self._image_ports[lens].Eval(context)
        as_rgb(source, self._camera)  # validates the size
        out = output.get_mutable_value()
        out.mutable_data[:] = source.data  # one contiguous copy (RGBA), the windows are written into it
        out.mutable_data[:, :, 3] = 255
        frame = out.mutable_data
        windows = (
            self.windows(self._predicted_port.Eval(context), lens) if self._predicted_port.HasValue(context) else []
        )
        if windows:
            query = self._query_port.Eval(context)
            frame_id, X_BL = self._lenses[lens]
            for g in windows:
                info = CameraInfo(g.size, g.size, g.focal, g.focal, g.size / 2, g.size / 2)  # +1/2: errata V1
                core = RenderCameraCore(self._renderer, info, ClippingRange(0.05, 20.0), RigidTransform())
                X_BV = X_BL.multiply(RigidTransform(RotationMatrix(g.R_LV), np.zeros(3)))
                virtual = query.RenderColorImage(ColorRenderCamera(core, False), frame_id, X_BV)
                patch = bin_window(g, np.asarray(virtual.data)[:, :, :3])
                frame[g.y0 : g.y0 + g.height, g.x0 : g.x0 + g.width, :3] = np.clip(np.rint(patch), 0, 255).astype(
                    np.uint8
                )


class WindowedStereoRender(LeafSystem):
    """The stereo pair rendered only where the tracking detector reads it (the speed issue, item 3).

    .. pydrake_system::

        name: WindowedStereoRender
        input_ports:
        - geometry_query
        - predicted_features
        - left_full_rgb_image
        - right_full_rgb_image
        output_ports:
        - left_rgb_image
        - right_rgb_image

    Beside the rig's ``RgbdSensor`` pair: each output is a frame of the rig's size in which only
    the regions a :class:`FeaturesFromImages` with ``roi=True`` reads around ``predicted_features``
    are rendered (:func:`vsdrake.vision.render_windows.detector_read_regions`), by cameras of the
    window's size whose principal point is the rig's minus the window origin (the same rays), each
    extended to contain the principal point (Drake's ``CameraInfo`` requires it) and padded by
    ``pad_px`` against FXAA's screen-space filter
    (:func:`~vsdrake.vision.render_windows.render_rectangles`). The other pixels are black.
    When the detector searches the whole frame from the start (a colour with an incomplete
    prediction), the output is the full frame, evaluated from ``left_full_rgb_image`` /
    ``right_full_rgb_image`` (connect the rig's sensors: they render only when evaluated). A marker
    lost in its window is the detector's case: connect the full frames to its own
    ``*_full_rgb_image`` inputs too.

    ``stats`` counts renders, rendered pixels and full frames (diagnostics and benchmarks only).

    Parameters
    ----------
    camera : StereoCamera
        The rig's intrinsics (image size, the detector's scale).
    info : CameraInfo
        The rig's ``CameraInfo`` (its principal point is VTK's, docs/errata.md V1).
    lenses : ((FrameId, RigidTransform), (FrameId, RigidTransform))
        Parent body frame and pose of the left and right sensor (the RgbdSensors' mounting).
    colours : sequence of str
        Each marker's colour, in ``predicted_features``' order.
    params : DetectorParams
        The detector's (``roi_half_size_px``, ``marker_diameter``).
    clipping : (near, far)
        The rig's colour-camera clipping range (m).
    """

    def __init__(
        self,
        camera: StereoCamera,
        info: CameraInfo,
        lenses,
        colours,
        params: DetectorParams,
        *,
        clipping=(0.05, 20.0),
        pad_px: int = 8,
        overhead_px: float = 8000.0,
        renderer_name: str = "vtk",
    ):
        super().__init__()
        if (info.width(), info.height()) != (int(camera.width), int(camera.height)):
            raise InvalidArgumentError(
                f"info is {info.width()} x {info.height()} but the camera is {camera.width} x {camera.height}"
            )
        if len(lenses) != 2:
            raise InvalidArgumentError(f"lenses must be (left, right); got {len(lenses)}")
        self._colours = tuple(colours)
        if not self._colours:
            raise InvalidArgumentError("colours must name at least one marker's colour")
        if not isinstance(params, DetectorParams):
            raise InvalidArgumentError(f"params must be a DetectorParams; got {type(params).__name__}")
        self._camera, self._info, self._lenses, self._params = camera, info, tuple(lenses), params
        self._clipping = ClippingRange(*clipping)
        self._pad, self._overhead, self._renderer = int(pad_px), float(overhead_px), renderer_name
        self.stats = {"renders": 0, "pixels": 0, "full_frames": 0, "frames": 0}
        self._blank = np.zeros((info.height(), info.width(), 4), np.uint8)
        self._blank[:, :, 3] = 255
        n = len(self._colours)
        self._query_port = self.DeclareAbstractInputPort("geometry_query", AbstractValue.Make(QueryObject()))
        self._predicted_port = self.DeclareVectorInputPort("predicted_features", 3 * n)
        self._full_ports = [
            self.DeclareAbstractInputPort(f"{s}_full_rgb_image", _image_value(camera)) for s in ("left", "right")
        ]
        self._regions = self.DeclareCacheEntry(
            description="rendered regions",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(None), calc=self._calc_regions),
            prerequisites_of_calc={self.input_port_ticket(self._predicted_port.get_index())},
        )
        _declare_stereo_image_outputs(self, camera)

    def regions(self, predicted):
        """Per lens, the (keep, render) rectangles for ``predicted``; None: the full frame."""
        rects = detector_read_regions(
            predicted, self._colours, self._camera, self._params.roi_half_size_px, self._params.marker_diameter
        )
        if rects is None:
            return None
        c = (self._info.center_x(), self._info.center_y())
        W, H = self._info.width(), self._info.height()
        return tuple(render_rectangles(r, W, H, c, pad_px=self._pad, overhead_px=self._overhead) for r in rects)

    def _calc_regions(self, context, value):
        value.set_value(self.regions(self._predicted_port.Eval(context)))

    def _calc_image(self, context, output, lens: int):
        regions = self._regions.Eval(context)
        out = output.get_mutable_value()
        self.stats["frames"] += 1
        if regions is None:
            self.stats["full_frames"] += 1
            out.mutable_data[:] = self._full_ports[lens].Eval(context).data
            return
        data = out.mutable_data
        data[:] = self._blank  # black, alpha 255 (one contiguous copy)
        if not regions[lens]:
            return
        query = self._query_port.Eval(context)
        frame_id, X_BS = self._lenses[lens]
        info = self._info
        for (kx0, ky0, kx1, ky1), (x0, y0, x1, y1) in regions[lens]:
            window = CameraInfo(
                x1 - x0, y1 - y0, info.focal_x(), info.focal_y(), info.center_x() - x0, info.center_y() - y0
            )
            core = RenderCameraCore(self._renderer, window, self._clipping, RigidTransform())
            image = query.RenderColorImage(ColorRenderCamera(core, False), frame_id, X_BS)
            data[ky0:ky1, kx0:kx1] = image.data[ky0 - y0 : ky1 - y0, kx0 - x0 : kx1 - x0]
            self.stats["renders"] += 1
            self.stats["pixels"] += (x1 - x0) * (y1 - y0)


class CameraFeedCut(LeafSystem):
    """A zero-order hold that stops taking samples at ``cut_time``: the camera feed is cut there.

    .. pydrake_system::

        name: CameraFeedCut
        input_ports:
        - u0
        output_ports:
        - y0

    Until ``cut_time`` it is a ``ZeroOrderHold(period, size)`` (samples at k period); afterwards
    it keeps the last sample. For the test that the closed loop really uses its camera: with the
    feed cut after the first frame, only the encoders and the model move the features.
    """

    def __init__(self, period: float, size: int, cut_time: float):
        super().__init__()
        if not (np.isfinite(period) and period > 0):
            raise InvalidArgumentError(f"period must be > 0 s; got {period!r}")
        if not (np.isfinite(cut_time) and cut_time >= 0):
            raise InvalidArgumentError(f"cut_time must be >= 0 s; got {cut_time!r}")
        self._cut = float(cut_time)
        self._input = self.DeclareVectorInputPort("u0", int(size))
        self._state = self.DeclareDiscreteState(int(size))
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), 0.0, self._sample)
        self.DeclareStateOutputPort("y0", self._state)

    def get_input_port(self):  # the ZeroOrderHold API the frame-hold helpers use
        return self._input

    def get_output_port(self):
        return LeafSystem.get_output_port(self, 0)

    def SetVectorState(self, context, value):
        context.SetDiscreteState(self._state, value)

    def _sample(self, context, discrete_state):
        if context.get_time() <= self._cut + 1e-12:
            discrete_state.set_value(self._state, self._input.Eval(context))


class TrackedPrediction(LeafSystem):
    """Where to look for each marker in the next frame: its last detection, else the model's estimate.

    .. pydrake_system::

        name: TrackedPrediction
        input_ports:
        - tracked_features
        - tracked_valid
        - estimated_features
        output_ports:
        - predicted_features

    ``tracked_features`` is the latest frame's detection carried forward by the encoders
    (:class:`~vsdrake.systems.maps.FramePrediction`), ``tracked_valid`` its validity; a marker
    that was not detected (or is NaN) falls back to ``estimated_features`` (the analytic map at
    the encoder angles, eq. 6.24). The integrated windows and the detector's search regions are
    centred on this prediction: an encoder offset d_q or a camera-mount error moves the model's
    estimate by several pixels, and an off-centre window biases the window path by up to half a
    virtual pixel (docs/errata.md V11), while the tracked marker stays within the rounding of the
    window centre.
    """

    def __init__(self, n_points: int):
        super().__init__()
        if int(n_points) != n_points or n_points < 1:
            raise InvalidArgumentError(f"n_points must be an integer >= 1; got {n_points!r}")
        self._n = int(n_points)
        self._tracked = self.DeclareVectorInputPort("tracked_features", 3 * self._n)
        self._valid = self.DeclareVectorInputPort("tracked_valid", self._n)
        self._estimate = self.DeclareVectorInputPort("estimated_features", 3 * self._n)
        self.DeclareVectorOutputPort("predicted_features", 3 * self._n, self._calc)

    def _calc(self, context, output):
        tracked = self._tracked.Eval(context).reshape(self._n, 3)
        use = (self._valid.Eval(context) > 0.5) & np.all(np.isfinite(tracked), axis=1)
        out = self._estimate.Eval(context).reshape(self._n, 3).copy()
        out[use] = tracked[use]
        output.SetFromVector(out.ravel())
