"""LeafSystems of the camera-location search (chapter 4, Fig. 2.3's stage 1).

- :class:`CameraSearchDriver`: runs :class:`~vsdrake.search.algorithm.CameraSearch` inside a
  diagram: commands the camera robot's joint reference node by node, waits until the robot has
  settled, reads the measured number of pictures there, picks the next node (eqs. 4.1-4.18) and
  records the path.
- :class:`CameraPosition`: p_WC of the camera frame from the plant's body poses.
- :class:`FieldNoiseLevel`: fast mode, sigma = field(p_WC).
- :class:`NoiseLevelEstimator`: rendered mode, Algorithm 1 on the (noisy) stereo pair.
- :class:`PicturesNeeded`: N^C = ceil((sigma / sigma_target)^2) (section 2.3).

Each callback calls one pure function of :mod:`vsdrake.search` / :mod:`vsdrake.vision`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageRgba8U

from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.search.algorithm import CameraSearch, SearchResult, SearchState, field_sigma, sigma_function
from vsdrake.vision.averaging import pictures_needed
from vsdrake.vision.detection import as_rgb
from vsdrake.vision.noise_estimation import estimate_noise_sigma

__all__ = [
    "CameraPosition",
    "FieldNoiseLevel",
    "NoiseLevelEstimator",
    "PicturesNeeded",
    "CameraSearchDriver",
    "DriverLog",
]


class CameraPosition(LeafSystem):
    """p_WC: the position of a frame (the stereo camera frame C) in the world, from the plant.

    .. pydrake_system::

        name: CameraPosition
        input_ports:
        - body_poses
        output_ports:
        - camera_position

    ``body_poses`` is the plant's ``get_body_poses_output_port()``; ``frame`` a frame of that plant
    (e.g. ``CellHandles.camera``).
    """

    def __init__(self, plant, frame):
        super().__init__()
        self._body_index = int(frame.body().index())
        self._X_BC = frame.GetFixedPoseInBodyFrame()
        self._poses_port = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareVectorOutputPort("camera_position", 3, self._calc_camera_position)

    def _calc_camera_position(self, context, output):
        X_WB = self._poses_port.Eval(context)[self._body_index]
        output.SetFromVector((X_WB @ self._X_BC).translation())


class FieldNoiseLevel(LeafSystem):
    """Fast mode: ``noise_sigma`` = field(p_WC), validated (ValueError for NaN or negative sigma).

    .. pydrake_system::

        name: FieldNoiseLevel
        input_ports:
        - camera_position
        output_ports:
        - noise_sigma
    """

    def __init__(self, noise_field):
        super().__init__()
        sigma_function(noise_field)  # a field that is not callable fails here, at build time
        self._field = noise_field
        self._position_port = self.DeclareVectorInputPort(name="camera_position", size=3)
        self.DeclareVectorOutputPort("noise_sigma", 1, self._calc_noise_sigma)

    def _calc_noise_sigma(self, context, output):
        output.SetFromVector(field_sigma(self._field, self._position_port.Eval(context), "camera position"))


class NoiseLevelEstimator(LeafSystem):
    """Rendered mode: sigma_a of the stereo pair by Algorithm 1 (mean of the two lenses).

    .. pydrake_system::

        name: NoiseLevelEstimator
        input_ports:
        - left_rgb_image
        - right_rgb_image
        output_ports:
        - noise_sigma

    The estimate is a cache entry of the two images, so the pair is rendered and estimated only
    when something evaluates ``noise_sigma`` (the driver does, once per explored node).
    """

    def __init__(self, camera, estimator_options: dict | None = None):
        super().__init__()
        self._camera = camera
        self._options = dict(estimator_options or {})
        model = AbstractValue.Make(ImageRgba8U(int(camera.width), int(camera.height)))
        self._left_port = self.DeclareAbstractInputPort("left_rgb_image", model)
        self._right_port = self.DeclareAbstractInputPort("right_rgb_image", model.Clone())
        self._estimate = self.DeclareCacheEntry(
            description="Algorithm 1 on both lenses",
            value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(0.0), calc=self._calc_estimate),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        self.DeclareVectorOutputPort(
            "noise_sigma", 1, self._calc_noise_sigma, prerequisites_of_calc={self._estimate.ticket()}
        )

    def _calc_estimate(self, context, value):
        sig = [
            estimate_noise_sigma(as_rgb(port.Eval(context), self._camera), **self._options)
            for port in (self._left_port, self._right_port)
        ]
        value.set_value(float(np.mean(sig)))

    def _calc_noise_sigma(self, context, output):
        output.SetFromVector([self._estimate.Eval(context)])


class PicturesNeeded(LeafSystem):
    """``pictures_needed`` = max(1, ceil((sigma / sigma_target)^2)) (section 2.3, eq. 1.5).

    .. pydrake_system::

        name: PicturesNeeded
        input_ports:
        - noise_sigma
        output_ports:
        - pictures_needed
    """

    def __init__(self, sigma_target: float):
        super().__init__()
        if not (np.isfinite(sigma_target) and sigma_target > 0):
            raise InvalidArgumentError(f"sigma_target must be a finite number > 0; got {sigma_target!r}")
        self._sigma_target = float(sigma_target)
        self._sigma_port = self.DeclareVectorInputPort(name="noise_sigma", size=1)
        self.DeclareVectorOutputPort("pictures_needed", 1, self._calc_pictures_needed)

    def _calc_pictures_needed(self, context, output):
        output.SetFromVector([pictures_needed(float(self._sigma_port.Eval(context)[0]), self._sigma_target)])


@dataclass
class DriverLog:
    """What the driver keeps in its context: the search state plus the motion bookkeeping.

    ``arrivals`` has one row per completed visit (the start included):
    (time s, node, max |q - q_node| rad, max |q_dot| rad/s, |p_WC - p_node| m or NaN).
    """

    search: SearchState | None = None
    target: int = 0
    commanded_at: float = 0.0
    done: bool = False
    arrivals: list = field(default_factory=list)


class CameraSearchDriver(LeafSystem):
    """Drives the camera robot through the section 4.2 search.

    .. pydrake_system::

        name: CameraSearchDriver
        input_ports:
        - state
        - pictures_needed
        - camera_position (optional)
        output_ports:
        - q_ref
        - node
        - search_done

    ``state`` is the camera robot's [q; q_dot] (12); ``pictures_needed`` N at the camera's
    current pose (from :class:`PicturesNeeded`); ``camera_position`` p_WC, if connected, is
    recorded at each arrival. ``q_ref`` is the IK solution of the target node (6, rad), ``node``
    its index, ``search_done`` 1 once the search is over and the camera has settled at its final
    node.

    Every ``period`` s a periodic unrestricted update checks arrival: the robot has settled at the
    target when max |q - q_node| <= ``q_tolerance`` and max |q_dot| <= ``v_tolerance``. It then
    evaluates ``pictures_needed`` if the node is unexplored (the only place it is evaluated, so a
    rendered pipeline renders once per explored node), completes the move
    (:meth:`CameraSearch.arrive`) and commands the next node (:meth:`CameraSearch.decide`). The
    first arrival takes the free picture at the start node (at t = 0 if the caller placed the robot
    there, as :func:`~vsdrake.diagrams.search.simulate_camera_search` does; otherwise after it
    has moved there). Not settled within ``max_move_time`` raises RuntimeError.

    Parameters
    ----------
    search : CameraSearch
        Nodes, energy matrix, configuration and start node.
    q_nodes : (m, 6)
        Camera-robot joints of each node (``OperationalSpace.q``).
    period : float
        Arrival-check period (s).
    q_tolerance, v_tolerance : float
        Settling band (rad, rad/s).
    max_move_time : float
        Time allowed for one move (s).
    """

    def __init__(
        self,
        search: CameraSearch,
        q_nodes,
        *,
        period: float = 0.005,
        q_tolerance: float = 1e-6,
        v_tolerance: float = 1e-4,
        max_move_time: float = 2.0,
    ):
        super().__init__()
        if not isinstance(search, CameraSearch):
            raise InvalidTypeError(f"search must be a CameraSearch; got {type(search).__name__}")
        q_nodes = np.asarray(q_nodes, float)
        if q_nodes.shape != (len(search.nodes), 6) or not np.all(np.isfinite(q_nodes)):
            raise InvalidArgumentError(f"q_nodes must be a finite ({len(search.nodes)}, 6) array; got {q_nodes.shape}")
        for name, v in (
            ("period", period),
            ("q_tolerance", q_tolerance),
            ("v_tolerance", v_tolerance),
            ("max_move_time", max_move_time),
        ):
            if not (np.isfinite(v) and v > 0):
                raise InvalidArgumentError(f"{name} must be a finite number > 0; got {v!r}")
        self._search = search
        self._q_nodes = q_nodes
        self._q_tol, self._v_tol, self._max_move = float(q_tolerance), float(v_tolerance), float(max_move_time)
        self._state_port = self.DeclareVectorInputPort(name="state", size=12)
        self._pictures_port = self.DeclareVectorInputPort(name="pictures_needed", size=1)
        self._position_port = self.DeclareVectorInputPort(name="camera_position", size=3)
        self._log = self.DeclareAbstractState(AbstractValue.Make(DriverLog(target=search.start)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(float(period), 0.0, self._update_search)
        tick = {self.abstract_state_ticket(self._log)}
        # outputs depend on the state only (no direct feedthrough: the loop through the plant and
        # the renderer is broken by the periodic update)
        self.DeclareVectorOutputPort("q_ref", 6, self._calc_q_ref, prerequisites_of_calc=tick)
        self.DeclareVectorOutputPort("node", 1, self._calc_node, prerequisites_of_calc=tick)
        self.DeclareVectorOutputPort("search_done", 1, self._calc_done, prerequisites_of_calc=tick)

    @property
    def search(self) -> CameraSearch:
        return self._search

    def _update_search(self, context, state):
        log = context.get_abstract_state(self._log).get_value()
        if log.done:
            return EventStatus.DidNothing()
        x = self._state_port.Eval(context)
        q_err = float(np.abs(x[:6] - self._q_nodes[log.target]).max())
        v_max = float(np.abs(x[6:]).max())
        t = context.get_time()
        if q_err > self._q_tol or v_max > self._v_tol:
            if t - log.commanded_at > self._max_move:
                raise RuntimeError(
                    f"camera robot did not settle at node {log.target} within {self._max_move} s "
                    f"(max |q - q_node| = {q_err:.3g} rad, max |q_dot| = {v_max:.3g} rad/s; tolerances "
                    f"{self._q_tol:g} rad, {self._v_tol:g} rad/s)"
                )
            return EventStatus.DidNothing()
        log = copy.deepcopy(log)
        s = self._search
        if log.search is None:  # t = 0: the free picture at the start node
            log.search = s.begin(self._measure(context))
        else:
            node = log.search.pending[0]
            s.arrive(log.search, self._measure(context) if s.needs_picture(log.search, node) else None)
        if self._position_port.HasValue(context):
            dp = float(np.linalg.norm(self._position_port.Eval(context) - s.nodes[log.target]))
        else:
            dp = float("nan")
        log.arrivals.append((t, int(log.target), q_err, v_max, dp))
        nxt = s.decide(log.search)
        if nxt is None:
            log.done = True
        else:
            log.target, log.commanded_at = int(nxt), t
        state.get_mutable_abstract_state(self._log).set_value(log)
        return EventStatus.Succeeded()

    def _measure(self, context) -> int:
        N = float(self._pictures_port.Eval(context)[0])
        if not (np.isfinite(N) and N >= 1 and N == int(N)):
            raise InvalidArgumentError(f"pictures_needed must be an integer >= 1; got {N!r}")
        return int(N)

    def _calc_q_ref(self, context, output):
        output.SetFromVector(self._q_nodes[context.get_abstract_state(self._log).get_value().target])

    def _calc_node(self, context, output):
        output.SetFromVector([float(context.get_abstract_state(self._log).get_value().target)])

    def _calc_done(self, context, output):
        output.SetFromVector([float(context.get_abstract_state(self._log).get_value().done)])

    def log(self, context) -> DriverLog:
        """The driver's log in ``context`` (the root context of its diagram, or its own context)."""
        try:
            own = self.GetMyContextFromRoot(context)
        except RuntimeError:  # already this system's own context
            own = context
        return own.get_abstract_state(self._log).get_value()

    def result(self, context) -> SearchResult:
        """The search result so far (as :func:`~vsdrake.search.algorithm.run_search` returns it)."""
        log = self.log(context)
        if log.search is None:
            raise RuntimeError("the search has not started (simulate at least to t = 0)")
        return self._search.result(copy.deepcopy(log.search))
