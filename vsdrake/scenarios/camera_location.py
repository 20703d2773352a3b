"""Stage 1 as a function (chapter 4, section 4.4): where the energy-bounded search leaves the camera.

:func:`locate_camera` runs the search (``driver="library"``: :func:`~vsdrake.search.algorithm.run_search`;
``"diagram"``: the :class:`~vsdrake.systems.search.CameraSearchDriver` LeafSystem moving the simulated camera
robot) and returns the found node and camera pose (:class:`CameraLocation`) for stage 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.config import ConfigError, check_choice
from vsdrake.diagrams.rendered_environment import RenderedEnvironment
from vsdrake.diagrams.search import build_camera_search, make_problem, simulate_camera_search, space_and_energy
from vsdrake.search.algorithm import FieldEnvironment, run_search
from vsdrake.search.space import camera_poses

__all__ = ["MODES", "DRIVERS", "CameraLocation", "locate_camera", "setup"]

#: Where N comes from.
MODES = ("fast", "rendered")
#: What runs the search: the pure loop, or the LeafSystem moving the simulated robot.
DRIVERS = ("library", "diagram")


def setup(resolution: float = 0.025, tau_delay: float = 0.0):
    """(space, calibrated energy matrix, scale), cached per (resolution, tau_delay)."""

    return space_and_energy(resolution, tau_delay)


@dataclass
class CameraLocation:
    """Where stage 1 left the camera (frames: V-bar = W; C the stereo camera, E the ee).

    Attributes
    ----------
    node : int
        Index of the final node in ``problem.space``.
    p_VC : (3,) camera centre (m).
    X_VC : (4, 4) camera pose: section 4.3.3's orientation (optical axis down, baseline +X_V).
    X_VE : (4, 4) camera-robot ee pose.
    q_V : (6,) camera-robot joints (rad), the node's IK solution.
    pictures_needed : int
        N measured there (rendered or fast, as the search saw it).
    sigma : float
        The field's noise level at p_VC (8-bit grey levels).
    reached_global_minimum : bool
        The final node's field N equals the smallest field N over all nodes.
    global_min_pictures_needed : int
        That smallest field N.
    result : SearchResult
    problem : SearchProblem
    diagram_run : DiagramSearchRun or None (``driver="diagram"``)
    environment : the environment the search measured with (FieldEnvironment / RenderedEnvironment)
    """

    node: int
    p_VC: np.ndarray
    X_VC: np.ndarray
    X_VE: np.ndarray
    q_V: np.ndarray
    pictures_needed: int
    sigma: float
    reached_global_minimum: bool
    global_min_pictures_needed: int
    result: object
    problem: object
    diagram_run: object = None
    environment: object = None


def locate_camera(
    scene=None,
    meshcat=None,
    *,
    mode: str = "fast",
    driver: str = "library",
    field="dissertation",
    seed: int = 0,
    sigma_target: float = 1.0,
    energy_bound: float = 12.0,
    energy_threshold: float = 1.0,
    k_est: float = 5.0,
    k_sd: float = 50.0,
    resolution: float = 0.025,
    tau_delay: float = 0.0,
    tie_break: str = "random",
    camera=None,
    start: int | None = None,
    problem=None,
    max_time: float = 120.0,
    q_tool=None,
    record: bool = True,
    limits=None,
) -> CameraLocation:
    """Stage 1 (Figs. 2.2-2.3): search the camera location; return where the camera ended.

    Parameters
    ----------
    scene : Scene, optional
        The cell (default ``models/scene.yaml``).
    meshcat : Meshcat, optional
        Visualise the simulated search (``driver="diagram"`` only).
    mode : {"fast", "rendered"}
    driver : {"library", "diagram"}
    field : "dissertation" | "random" | "two_minima" | NoiseField
        The environment (seeded by ``seed`` where random).
    seed : int
        Field seed, tie-break seed and (rendered) noise seed.
    sigma_target, energy_bound, energy_threshold, k_est, k_sd :
        sigma_noise_reduced, E_bound, E_T, K_est, K_sd of sections 2.3 and 4.2.
    resolution, tau_delay :
        Grid spacing (m) and the reference delay the energies assume (s, eq. 4.42).
    tie_break : {"random", "first"}
        How eq. (4.17) breaks exact ties (:class:`~vsdrake.search.algorithm.SearchConfig`).
    camera : StereoCamera, optional
        Rendered-mode rig (default ZED2 at 480 x 270).
    start : int, optional
        Start node (default: the central node).
    problem : SearchProblem, optional
        Use this problem instead of building one from the keywords above.
    max_time : float
        Simulated-time limit of the diagram driver (s).
    q_tool : (6,), optional
        The tool robot's joints during the diagram search (default its target).
    record : bool
        With ``meshcat``: record the search as its own Meshcat animation. False: the caller's recording
        session (full-sequence's, for all three stages) records it.
    """
    from dataclasses import replace

    check_choice("mode", mode, MODES)
    check_choice("driver", driver, DRIVERS)
    if meshcat is not None and driver != "diagram":
        raise ConfigError("meshcat needs driver='diagram' (the library driver moves no robot)")
    if problem is None:
        problem = make_problem(
            resolution=resolution,
            tau_delay=tau_delay,
            field=field,
            seed=seed,
            sigma_target=sigma_target,
            energy_bound=energy_bound,
            energy_threshold=energy_threshold,
            k_est=k_est,
            k_sd=k_sd,
            start=start,
            scene=scene,
        )
        problem = problem.with_config(tie_break=tie_break)
    elif scene is not None and problem.scene is None:
        problem = replace(problem, scene=scene)
    P = problem.nodes
    field_env = FieldEnvironment(P, problem.field, problem.sigma_target)
    diagram_run = None
    if driver == "library":
        if mode == "fast":
            env = field_env
        else:
            env = RenderedEnvironment(
                P, problem.q, problem.field, problem.sigma_target, scene=problem.scene, camera=camera, seed=int(seed)
            )
        result = run_search(P, problem.energy, env, problem.config, start=problem.start)
    else:
        env = None
        system = build_camera_search(
            problem, meshcat, mode=mode, camera=camera, noise_seed=int(seed), q_tool=q_tool, limits=limits
        )
        if meshcat is not None and record:
            meshcat.StartRecording()
        diagram_run = simulate_camera_search(system, max_time=max_time)
        if meshcat is not None and record:
            meshcat.StopRecording()
            meshcat.PublishRecording()
        result = diagram_run.result
    node = int(result.final_node)
    X_VC = camera_poses(P[node], problem.space.R_VC)[0]
    g_N = int(field_env.N.min())
    return CameraLocation(
        node=node,
        p_VC=P[node].copy(),
        X_VC=X_VC,
        X_VE=problem.space.X_VE[node].copy(),
        q_V=problem.q[node].copy(),
        pictures_needed=int(result.final_pictures),
        sigma=float(field_env.sigma[node]),
        reached_global_minimum=bool(field_env.N[node] == g_N),
        global_min_pictures_needed=g_N,
        result=result,
        problem=problem,
        diagram_run=diagram_run,
        environment=env,
    )
