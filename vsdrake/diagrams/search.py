"""Stage 1 of Figs. 2.2-2.3 as a diagram: the camera-location search on the simulated cell.

                      .--------------------------.   q_ref   .-----------------------------.
  pictures_needed --> |  CameraSearchDriver      | --------> | inner loop (both IRB 4600s, |
  camera_position --> |  (eqs. 4.1-4.18)         |           | MultibodyPlant, Fig. 5.1)   |
  state ------------> |                          |           '-----------------------------'
                      '--------------------------'              | body poses   | SceneGraph
                                                     CameraPosition            |
  fast:      camera_position -> FieldNoiseLevel -----------------.             |
  rendered:  RgbdSensor pair -> ImageNoise (sigma = field(p_WC)) -> NoiseLevelEstimator (Algorithm 1)
                                                                  '-> noise_sigma -> PicturesNeeded

The camera robot moves through the inner loop (the corrected Youla loop with feedback
linearisation, :func:`vsdrake.diagrams.inner_loop.add_inner_loop`); its reference is the node's
IK solution, a step (tau_delay = 0) or, if the problem's energies assume eq. (4.42)'s delayed
input, through a first-order ``LinearSystem`` with time constant tau_delay. The tool robot holds
``q_tool``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem

from vsdrake.diagrams.energy import calibrated_scale, mass_matrix_diagonals
from vsdrake.diagrams.inner_loop import add_inner_loop
from vsdrake.diagrams.scene import CAMERA_ROBOT, TOOL_ROBOT
from vsdrake.diagrams.simulation import make_simulator, simulator_config
from vsdrake.diagrams.stereo_rig import add_stereo_rig
from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.models.scene import load_scene
from vsdrake.progress import periodic as progress_periodic
from vsdrake.search.algorithm import CameraSearch, SearchConfig, SearchResult
from vsdrake.search.energy import EnergyModel, energy_matrix
from vsdrake.search.environment import default_search_camera
from vsdrake.search.problem import SearchProblem, central_node, make_field
from vsdrake.search.space import build_operational_space
from vsdrake.systems.search import (
    CameraPosition,
    CameraSearchDriver,
    DriverLog,
    FieldNoiseLevel,
    NoiseLevelEstimator,
    PicturesNeeded,
)
from vsdrake.systems.vision import ImageNoise
from vsdrake.vision.noise import NoiseField

__all__ = [
    "MODES",
    "CameraSearchHandles",
    "build_camera_search",
    "simulate_camera_search",
    "DiagramSearchRun",
    "space_and_energy",
    "make_problem",
]

_CACHE: dict = {}


def space_and_energy(resolution: float = 0.025, tau_delay: float = 0.0, *, calibrate: bool = True):
    """(space, energy matrix, scale) for the reference scene, cached per (resolution, tau_delay, calibrate)."""
    key = (float(resolution), float(tau_delay), bool(calibrate))
    if key not in _CACHE:
        space = build_operational_space(resolution=resolution)
        model = EnergyModel(tau_delay=tau_delay)
        scale = calibrated_scale(model) if calibrate else 1.0
        E = energy_matrix(space.q, model, M_diag=mass_matrix_diagonals(space.q)) * scale
        E.setflags(write=False)
        _CACHE[key] = (space, E, scale)
    return _CACHE[key]


def make_problem(
    *,
    resolution: float = 0.025,
    tau_delay: float = 0.0,
    field: str | object = "dissertation",
    seed: int = 0,
    sigma_target: float = 1.0,
    energy_bound: float = 12.0,
    energy_threshold: float = 1.0,
    k_est: float = 5.0,
    k_sd: float = 50.0,
    max_iterations: int = 500,
    start: int | None = None,
    scene=None,
    calibrate: bool = True,
) -> SearchProblem:
    """Section 4.4's problem on the reference scene's operational space (defaults: E_bound = 12 W s,
    E_T = 1 W s, K_est = 5, K_sd = 50 1/m, the two-minima field, start at the central node).

    ``field`` is a name of :data:`FIELDS` (seeded by ``seed``) or a NoiseField / callable.
    """
    config = SearchConfig(
        E_bound=energy_bound, E_T=energy_threshold, K_est=k_est, K_sd=k_sd, max_iterations=max_iterations, seed=seed
    )
    space, E, scale = space_and_energy(resolution, tau_delay, calibrate=calibrate)
    noise = make_field(field, space.nodes, seed) if isinstance(field, str) else field
    start = central_node(space.nodes) if start is None else start
    return SearchProblem(space, E, noise, float(sigma_target), config, start, scale, float(tau_delay), scene)


#: Where N comes from: the field directly ("fast") or rendered images and Algorithm 1 ("rendered").
MODES = ("fast", "rendered")


@dataclass
class CameraSearchHandles:
    """A built camera search (:func:`build_camera_search`): its Diagram and what :func:`simulate_camera_search` needs."""

    diagram: object
    problem: SearchProblem
    driver: CameraSearchDriver
    plant: object
    q_tool: np.ndarray
    delayed_reference: object = None
    mode: str = "fast"


def build_camera_search(
    problem: SearchProblem,
    meshcat=None,
    *,
    mode: str = "fast",
    camera=None,
    noise_seed: int = 0,
    tau: float = 0.01,
    period: float = 0.005,
    q_tolerance: float = 1e-6,
    v_tolerance: float = 1e-4,
    max_move_time: float | None = None,
    q_tool=None,
    estimator_options: dict | None = None,
    limits=None,
) -> CameraSearchHandles:
    """The search driver on the two-robot inner loop: a Diagram named ``"camera_search"`` in its handles.

    .. pydrake_system::

        name: camera_search
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - camera_position
        - noise_sigma
        - pictures_needed
        - node
        - search_done

    Parameters
    ----------
    problem : SearchProblem
        Nodes, energies, field, sigma_target, configuration, start node, scene.
    meshcat : Meshcat, optional
        Adds a ``MeshcatVisualizer``.
    mode : {"fast", "rendered"}
        N from the field at the camera position, or from the rendered stereo pair (``camera``,
        default ZED2 at 480 x 270) with eq. (1.1)'s noise of sigma = field(p_WC) and Algorithm 1.
    noise_seed : int
        Seeds of the two ``ImageNoise`` systems (left ``noise_seed``, right ``noise_seed + 1``).
    tau : float
        Inner-loop time constant tau_in (s).
    period, q_tolerance, v_tolerance, max_move_time :
        The driver's arrival check (see :class:`CameraSearchDriver`); ``max_move_time`` defaults
        to 2 s + 20 tau_delay.
    q_tool : (6,), optional
        Tool-robot joints (default ``scene.q_T_target()``).
    estimator_options : dict, optional
        Keyword arguments of :func:`vsdrake.vision.estimate_noise_sigma` (rendered mode).
    limits : {None, "ideal", "irb4600"} or JointLimits
        The inner loop's actuator limits (docs/limits.md): the moves are governed and the drives saturate.
    """

    if mode not in MODES:
        raise InvalidArgumentError(f"mode must be one of {list(MODES)}; got {mode!r}")
    if not isinstance(problem, SearchProblem):
        raise InvalidTypeError(f"problem must be a SearchProblem; got {type(problem).__name__}")
    scene = load_scene() if problem.scene is None else problem.scene
    q_tool = scene.q_T_target() if q_tool is None else np.asarray(q_tool, float)
    builder = DiagramBuilder()
    loop = add_inner_loop(builder, scene, meshcat, tau=tau, limits=limits)
    plant = loop.plant
    search = CameraSearch(problem.nodes, problem.energy, problem.config, start=problem.start)
    if max_move_time is None:
        max_move_time = 2.0 + 20.0 * problem.tau_delay
    driver = builder.AddNamedSystem(
        "camera_search_driver",
        CameraSearchDriver(
            search,
            problem.q,
            period=period,
            q_tolerance=q_tolerance,
            v_tolerance=v_tolerance,
            max_move_time=max_move_time,
        ),
    )
    builder.Connect(loop.outputs[f"{CAMERA_ROBOT}.state"], driver.GetInputPort("state"))
    delayed = None
    if problem.tau_delay > 0:  # eq. (4.42): r(t) = q_a + (q_b - q_a)(1 - exp(-t / tau_delay))
        td = problem.tau_delay
        delayed = builder.AddNamedSystem(
            "delayed_reference", LinearSystem(-np.eye(6) / td, np.eye(6) / td, np.eye(6), np.zeros((6, 6)))
        )
        builder.Connect(driver.GetOutputPort("q_ref"), delayed.get_input_port())
        builder.Connect(delayed.get_output_port(), loop.inputs[f"{CAMERA_ROBOT}.q_ref"])
    else:
        builder.Connect(driver.GetOutputPort("q_ref"), loop.inputs[f"{CAMERA_ROBOT}.q_ref"])
    tool_ref = builder.AddNamedSystem("tool_robot_q_ref", ConstantVectorSource(q_tool))
    builder.Connect(tool_ref.get_output_port(), loop.inputs[f"{TOOL_ROBOT}.q_ref"])
    for name in (CAMERA_ROBOT, TOOL_ROBOT):
        zero = builder.AddNamedSystem(f"{name}_d_q", ConstantVectorSource(np.zeros(6)))
        builder.Connect(zero.get_output_port(), loop.inputs[f"{name}.d_q"])

    position = builder.AddNamedSystem("camera_position", CameraPosition(plant, loop.handles.camera))
    builder.Connect(plant.get_body_poses_output_port(), position.GetInputPort("body_poses"))
    builder.Connect(position.GetOutputPort("camera_position"), driver.GetInputPort("camera_position"))
    if mode == "fast":
        level = builder.AddNamedSystem("field_noise_level", FieldNoiseLevel(problem.field))
        builder.Connect(position.GetOutputPort("camera_position"), level.GetInputPort("camera_position"))
        sigma_port = level.GetOutputPort("noise_sigma")
    else:
        if not isinstance(problem.field, NoiseField):
            raise InvalidTypeError(
                f"rendered mode needs a NoiseField (ImageNoise evaluates it); got {type(problem.field).__name__}"
            )
        camera = default_search_camera() if camera is None else camera
        rig = add_stereo_rig(
            builder,
            plant,
            loop.scene_graph,
            camera,
            lens_frames=(loop.handles.camera_left, loop.handles.camera_right),
            export=False,
        )
        estimator = builder.AddNamedSystem("noise_level_estimator", NoiseLevelEstimator(camera, estimator_options))
        for k, (lens, sensor) in enumerate(rig.sensors.items()):
            noise = builder.AddNamedSystem(f"{lens}_noise", ImageNoise(problem.field, camera, seed=noise_seed + k))
            builder.Connect(sensor.color_image_output_port(), noise.GetInputPort("rgb_image"))
            builder.Connect(position.GetOutputPort("camera_position"), noise.GetInputPort("camera_position"))
            builder.Connect(
                noise.GetOutputPort("rgb_image"),
                estimator.GetInputPort("left_rgb_image" if k == 0 else "right_rgb_image"),
            )
        sigma_port = estimator.GetOutputPort("noise_sigma")
    pictures = builder.AddNamedSystem("pictures_needed", PicturesNeeded(problem.sigma_target))
    builder.Connect(sigma_port, pictures.GetInputPort("noise_sigma"))
    builder.Connect(pictures.GetOutputPort("pictures_needed"), driver.GetInputPort("pictures_needed"))

    for name in (CAMERA_ROBOT, TOOL_ROBOT):
        builder.ExportOutput(loop.outputs[f"{name}.state"], f"{name}.state")
    builder.ExportOutput(position.GetOutputPort("camera_position"), "camera_position")
    builder.ExportOutput(sigma_port, "noise_sigma")
    builder.ExportOutput(pictures.GetOutputPort("pictures_needed"), "pictures_needed")
    builder.ExportOutput(driver.GetOutputPort("node"), "node")
    builder.ExportOutput(driver.GetOutputPort("search_done"), "search_done")
    diagram = builder.Build()
    diagram.set_name("camera_search")
    return CameraSearchHandles(diagram, problem, driver, plant, q_tool, delayed, mode)


@dataclass
class DiagramSearchRun:
    """Outcome of :func:`simulate_camera_search`."""

    result: SearchResult
    log: DriverLog
    sim_time: float
    wall_time: float

    @property
    def arrivals(self) -> np.ndarray:
        """(time s, node, max |q - q_node| rad, max |q_dot| rad/s, |p_WC - p_node| m) per visit."""
        return np.array(self.log.arrivals, float)


def simulate_camera_search(
    system: CameraSearchHandles, *, max_time: float = 60.0, max_step: float = 1e-3, accuracy: float = 1e-7, context=None
) -> DiagramSearchRun:
    """Simulate a :func:`build_camera_search` system until the search is over (or ``max_time``).

    Places the camera robot at the start node's joints (and the delayed reference's state there),
    the tool robot at ``q_tool``, and integrates the continuous plant with error-controlled RK3.

    Raises
    ------
    RuntimeError
        If the search has not finished by ``max_time`` s of simulated time.
    """
    h, diagram = system, system.diagram
    p = h.problem
    ctx = diagram.CreateDefaultContext() if context is None else context
    q0 = p.q[p.start]
    h.plant.SetPositions(h.plant.GetMyMutableContextFromRoot(ctx), np.r_[q0, h.q_tool])
    if h.delayed_reference is not None:
        h.delayed_reference.GetMyMutableContextFromRoot(ctx).SetContinuousState(q0)
    sim = make_simulator(diagram, ctx, simulator_config(accuracy, max_step_size=max_step))
    done_port = diagram.GetOutputPort("search_done")

    tick = progress_periodic("search simulated t =", max_time)

    def monitor(root):
        if tick is not None:
            tick(root.get_time())
        return (
            EventStatus.ReachedTermination(diagram, "search done")
            if done_port.Eval(root)[0] > 0.5
            else EventStatus.DidNothing()
        )

    sim.set_monitor(monitor)
    wall0 = time.perf_counter()
    sim.Initialize()
    sim.AdvanceTo(max_time)
    wall = time.perf_counter() - wall0
    if done_port.Eval(ctx)[0] < 0.5:
        raise RuntimeError(f"the camera search did not finish within {max_time} s of simulated time")
    return DiagramSearchRun(h.driver.result(ctx), h.driver.log(ctx), float(ctx.get_time()), wall)
