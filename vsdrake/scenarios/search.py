"""The ``camera-search`` scenario (chapter 4, section 4.4): stage 1 of Figs. 2.2-2.3.

The camera robot searches the realistic operational space (section 4.3, the reference scene's
marker at L_M = 2.87 m, 25 mm grid) for the node whose single image needs the fewest averaged
pictures. N at a node comes from

* ``mode="fast"``: the NoiseField's sigma at the node, N = ceil((sigma / sigma_target)^2);
* ``mode="rendered"``: the ZED 2 rig's rendered stereo pair (480 x 270 by default) with eq. (1.1)'s
  noise of that sigma, sigma estimated by Algorithm 1 (:mod:`vsdrake.search.environment`).

``driver="library"`` runs :func:`~vsdrake.search.algorithm.run_search`; ``driver="diagram"`` runs
the :class:`~vsdrake.systems.search.CameraSearchDriver` LeafSystem, which moves the camera robot
node by node through the inner loop on the MultibodyPlant (:mod:`vsdrake.diagrams.search`).

Energies: the closed-form cost of :mod:`vsdrake.search.energy` (physical model, tau_delay = 0),
scaled so the Table 4.1 move costs the printed 10.895 W s (the physical model gives 1.08e10 W s;
docs/errata.md section 12), the scale on which section 4.4's E_bound = 12 W s is meaningful.

:func:`~vsdrake.scenarios.camera_location.locate_camera` is stage 1 as a function: it returns the found node
and camera pose (:class:`~vsdrake.scenarios.camera_location.CameraLocation`) for stage 2.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsdrake.camera import ZED2
from vsdrake.config import ConfigError, check_choice
from vsdrake.diagrams.energy import simulate_move_energy
from vsdrake.diagrams.scene import build_scene, record_scene_animation, scene_plant
from vsdrake.diagrams.video import annotate_recording, path_motion
from vsdrake.models.limits import LimitsSpec, resolve_limits
from vsdrake.models.scene import load_scene
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.camera_location import DRIVERS, MODES, locate_camera, setup
from vsdrake.scenarios.output import save_figures, save_recording, write_metrics
from vsdrake.scenarios.plots import search_iterations_figure, search_map_figure
from vsdrake.scenarios.registry import get_scenario, scenarios_of
from vsdrake.search.algorithm import FieldEnvironment, avg_dis_new
from vsdrake.search.analysis import regime
from vsdrake.search.baselines import brute_force, cheapest_first, gp_lcb, greedy_nearest_best

__all__ = ["CameraSearchOptions", "SearchRun", "search_metrics", "search_figures", "saturated_path_energy", "run"]


@dataclass
class CameraSearchOptions:
    """Options of ``camera-search`` (chapter 4).

    ``field``: "dissertation" (two minima, one global), "two_minima" or "random" (seeded by ``seed``).
    ``mode``: "fast" (default) or "rendered"; ``features`` model|rendered means the same (``model`` = fast).
    ``driver``: "library" or "diagram" (the LeafSystem on the simulated robot). ``camera_width``: rendered-mode
    image width in pixels (16:9). ``baselines``: also run brute force, cheapest-first, greedy and GP-LCB on the
    fast-mode environment. The search's own parameters (E_T, K_est, K_sd, E_bound) are checked where the
    search is built (:func:`~vsdrake.diagrams.search.make_problem`).
    """

    energy_threshold: float = 1.0
    k_est: float = 5.0
    k_sd: float = 50.0
    seed: int = 0
    energy_bound: float = 12.0
    field: str = "dissertation"
    sigma_target: float = 1.0
    resolution: float = 0.025
    tau_delay: float = 0.0
    mode: str | None = None
    features: str | None = None
    driver: str = "library"
    tie_break: str = "random"
    camera_width: int = 480
    baselines: bool = True
    #: Actuator limits (docs/limits.md). "irb4600": after the search (which plans with the closed-form energy
    #: of eq. 4.19), every move of its path is simulated on the saturating inner loop, and the energies and
    #: times are reported beside the closed form's (metrics ``limits``).
    limits: str | LimitsSpec = "ideal"

    def __post_init__(self):
        check_choice("field", self.field, ("dissertation", "random", "two_minima"))
        if self.features is not None:
            check_choice("features", self.features, ("model", "rendered"))
            implied = "fast" if self.features == "model" else "rendered"
            if self.mode is not None and self.mode != implied:
                raise ConfigError(
                    f"features={self.features!r} means mode={implied!r}, but mode={self.mode!r} was given"
                )
        check_choice("mode", self.resolved_mode, MODES)
        check_choice("driver", self.driver, DRIVERS)
        resolve_limits(self.limits)  # LimitsError names what is wrong
        w = self.camera_width
        if int(w) != w or not 64 <= w <= 1920 or (w * 9) % 16:
            raise ConfigError(f"camera_width must be a multiple of 16 in [64, 1920] (16:9 images); got {w!r}")

    @property
    def resolved_mode(self) -> str:
        if self.features is not None:
            return "fast" if self.features == "model" else "rendered"
        return "fast" if self.mode is None else self.mode


class SearchRun(Scenario):
    """The ``search`` kind: the energy-bounded camera-location search (Algorithm 1) and its baselines."""

    Config = CameraSearchOptions

    def warm_up(self) -> None:
        setup()  # the default grid's energy matrix, cached

    films = True

    def run(self, config=None, *, out=None, meshcat=None):
        config = self.configure() if config is None else config
        metrics, loc, pictures_needed = _search(self.name, config)
        metrics.update(self.provenance(config))
        problem, path = loc.problem, list(loc.result.path)
        scene = problem.scene if problem.scene is not None else load_scene()
        t, q_V = path_motion(problem.q[path])  # the path replayed kinematically (--meshcat, --video)
        motion = {"t": t, "q_V": q_V, "q_T": np.tile(scene.q_T_target(), (len(t), 1))}
        if meshcat is not None:
            diagram = build_scene(scene, meshcat)
            record_scene_animation(diagram, meshcat, t, motion["q_V"], motion["q_T"])
            annotate_recording(meshcat, scene, path_points=problem.nodes[path], plant=scene_plant(diagram))
        if out is not None:
            out = Path(out)
            out.mkdir(parents=True, exist_ok=True)
            write_metrics(out, metrics)
            figures = search_figures(problem, loc.result, pictures_needed, title=self.name, outcome=metrics["outcome"])
            save_figures(out, figures)
            if meshcat is not None:
                save_recording(out, meshcat)
        result = self.result(config, metrics, {}, out)
        result.motion = motion
        return result


def run(name: str = "camera-search", *, out=None, **options) -> dict:
    """Run search scenario ``name`` with ``options`` (:class:`CameraSearchOptions` fields); return its metrics."""
    scenario = get_scenario(name)
    if not isinstance(scenario, SearchRun):
        raise ConfigError(f"{name} is not a search scenario; valid names: {sorted(scenarios_of(SearchRun))}")
    return scenario.run(scenario.configure(options), out=out).metrics


def saturated_path_energy(problem, path, limits, *, tau_delay: float = 0.0) -> dict:
    """Every move of ``path`` simulated on the inner loop with saturating drives (docs/limits.md).

    The search plans with eq. (4.19)'s closed form (a linear response, no limit); with limits the response is
    no longer linear, so each move is simulated (:func:`~vsdrake.diagrams.energy.simulate_move_energy`, its
    ``motion`` energy: gravity removed, as the closed form). Energies in W s, physical and on the search's
    (Table 4.1-calibrated) scale.
    """
    scale = float(problem.energy_scale)
    moves = []
    for a, b in zip(path[:-1], path[1:]):
        sim = simulate_move_energy(problem.space.q[a], problem.space.q[b], tau_delay, limits=limits)
        closed = float(problem.energy[a, b])
        moves.append(
            {
                "from": int(a),
                "to": int(b),
                "closed_form_ws": closed,
                "simulated_ws": sim["motion"] * scale,
                "closed_form_physical_ws": closed / scale,
                "simulated_physical_ws": sim["motion"],
                "time_to_0_1deg_s": sim["time_to_0_1deg_s"],
            }
        )
    total = lambda key: float(sum(m[key] for m in moves))  # noqa: E731
    return {
        "limits": resolve_limits(limits).name,
        "moves": moves,
        "energy_closed_form_ws": total("closed_form_ws"),
        "energy_simulated_ws": total("simulated_ws"),
        "energy_simulated_physical_ws": total("simulated_physical_ws"),
        "move_time_s": total("time_to_0_1deg_s"),
        "note": "the search's own choices use the closed form (a linear response); these are the same moves "
        "simulated with the irb4600 drives: simulated_ws on the search's calibrated scale "
        "(x energy_scale_to_table_4_1), *_physical_ws in the motor model's own W s",
    }


def search_figures(problem, result, pictures_needed, *, title: str, outcome: str | None = None) -> dict:
    """The search's plots as {file name: figure}: ``search_path.png`` (``result``'s path over the noise field's N
    at every node of ``problem``, ``pictures_needed``) and ``search_iterations.png`` (N and the energy per step).

    ``problem``: the :class:`~vsdrake.search.problem.SearchProblem` (nodes, grid, E_T); ``result``: its
    :class:`~vsdrake.search.algorithm.SearchResult`; ``outcome``: the metrics' global / aggressive / conservative.
    """
    head = f"{title}: {outcome} outcome, " if outcome else f"{title}: "
    return {
        "search_path.png": search_map_figure(
            problem.nodes,
            pictures_needed,
            result.path,
            resolution=float(problem.space.resolution),
            title=f"{head}{len(result.path) - 1} moves, {result.energy_used:.3g} of {result.energy_bound:g} W s "
            "(chapter 4, Algorithm 1)",
        ),
        "search_iterations.png": search_iterations_figure(
            result.pictures,
            result.energy_step,
            result.energy_remaining,
            energy_bound=float(result.energy_bound),
            energy_threshold=float(problem.config.E_T),
            global_min_pictures=int(np.min(pictures_needed)),
            guarded=result.guarded,
            title=f"{title}: pictures needed and energy per step",
        ),
    }


def search_metrics(name: str, config: CameraSearchOptions) -> dict:
    """Locate the camera with ``config`` and return the run's metrics (and the baselines')."""
    return _search(name, config)[0]


def _search(name: str, config: CameraSearchOptions):
    """(metrics, the :class:`~vsdrake.scenarios.camera_location.CameraLocation`, N of the noise field at every
    node) of a search with ``config``."""
    c = config
    energy_threshold, k_est, k_sd, seed, energy_bound = c.energy_threshold, c.k_est, c.k_sd, c.seed, c.energy_bound
    field, sigma_target, resolution, tau_delay = c.field, c.sigma_target, c.resolution, c.tau_delay
    mode, driver, tie_break, camera_width, baselines = (
        c.resolved_mode,
        c.driver,
        c.tie_break,
        c.camera_width,
        c.baselines,
    )
    camera = None
    if mode == "rendered":
        camera = ZED2.scaled(int(camera_width), int(camera_width) * 9 // 16)
    wall0 = time.perf_counter()
    loc = locate_camera(
        mode=mode,
        driver=driver,
        field=field,
        seed=seed,
        sigma_target=sigma_target,
        energy_bound=energy_bound,
        energy_threshold=energy_threshold,
        k_est=k_est,
        k_sd=k_sd,
        resolution=resolution,
        tau_delay=tau_delay,
        tie_break=tie_break,
        camera=camera,
    )
    r, problem = loc.result, loc.problem
    P, E, start = problem.nodes, problem.energy, problem.start
    fast = FieldEnvironment(P, problem.field, problem.sigma_target)
    g_N = loc.global_min_pictures_needed

    def summary(res):
        return {
            "reached_global_minimum": bool(fast.N[res.final_node] == g_N),
            "iterations": int(res.iterations),
            "nodes_explored": len(res.explored),
            "moves": len(res.path) - 1,
            "energy_used_ws": float(res.energy_used),
            "final_pictures_needed": int(fast.N[res.final_node]),
            "within_energy_bound": bool(res.energy_used <= energy_bound + 1e-9),
        }

    metrics = {
        "scenario": name,
        "reached_global_minimum": loc.reached_global_minimum,
        "outcome": regime(r, g_N)
        if mode == "fast"
        else (
            "global"
            if loc.reached_global_minimum
            else "aggressive"
            if any(fast.N[k] == g_N for k in r.explored)
            else "conservative"
        ),
        "iterations": int(r.iterations),
        "energy_used_ws": float(r.energy_used),
        "energy_bound_ws": float(energy_bound),
        "energy_threshold_ws": float(energy_threshold),
        "final_pictures_needed": int(r.final_pictures),
        "final_pictures_needed_field": int(fast.N[r.final_node]),
        "global_min_pictures_needed": g_N,
        "best_explored_pictures_needed": int(r.best_explored_pictures),
        "ended_at_best_explored": bool(r.ended_at_best),
        "avg_dis_new_m": avg_dis_new(P, r),
        "k_est": k_est,
        "k_sd_per_m": k_sd,
        "seed": seed,
        "field": field,
        "sigma_target": sigma_target,
        "tie_break": tie_break,
        "mode": mode,
        "driver": driver,
        "start_node": int(start),
        "final_node": int(r.final_node),
        "final_position_m": P[r.final_node].tolist(),
        "final_q_rad": loc.q_V.tolist(),
        "final_X_VC": loc.X_VC.tolist(),
        "path": [int(i) for i in r.path],
        "pictures_along_path": [int(n) for n in r.pictures],
        "energy_remaining_along_path_ws": [float(e) for e in r.energy_remaining],
        "skipped_initial_nodes": r.skipped_initial,
        "nodes": problem.space.counts,
        "grid_resolution_m": resolution,
        "tau_delay_s": tau_delay,
        "energy_scale_to_table_4_1": problem.energy_scale,
        "camera_orientation": "optical axis down, baseline along +X_V (R_VC = diag(1, -1, -1)), section 4.3.3",
    }
    if resolve_limits(c.limits) is not None:
        metrics["limits"] = saturated_path_energy(problem, r.path, c.limits, tau_delay=tau_delay)
    if mode == "rendered":
        explored = sorted(r.explored)
        diff = [int(r.explored[k]) - int(fast.N[k]) for k in explored]
        metrics["rendered"] = {
            "camera_px": [int(camera.width), int(camera.height)],
            "explored_nodes": explored,
            "pictures_needed_rendered_minus_field": diff,
            "max_abs_difference": int(np.max(np.abs(diff))),
            "mean_relative_difference": float(np.mean([d / fast.N[k] for d, k in zip(diff, explored)])),
        }
        if loc.environment is not None:
            rec = loc.environment.records
            metrics["rendered"]["mean_render_s"] = float(np.mean([v["render_s"] for v in rec.values()]))
            metrics["rendered"]["mean_estimate_s"] = float(np.mean([v["estimate_s"] for v in rec.values()]))
    if loc.diagram_run is not None:
        a = loc.diagram_run.arrivals
        metrics["diagram"] = {
            "sim_time_s": loc.diagram_run.sim_time,
            "sim_wall_s": loc.diagram_run.wall_time,
            "max_settle_joint_error_rad": float(a[:, 2].max()),
            "max_camera_position_error_m": float(np.nanmax(a[:, 4])),
            "arrival_times_s": a[:, 0].tolist(),
        }
    if baselines:
        metrics["baselines_environment"] = "fast (the NoiseField's N)"
        metrics["baselines"] = {
            "brute_force": summary(brute_force(E, fast, start=start, E_bound=np.inf)),
            "cheapest_first": summary(cheapest_first(E, fast, start=start, E_bound=energy_bound)),
            "greedy_nearest_best": summary(greedy_nearest_best(P, E, fast, start=start, E_bound=energy_bound)),
            "gp_lcb": summary(gp_lcb(P, E, fast, start=start, E_bound=energy_bound)),
        }
        metrics["baselines"]["brute_force"]["within_energy_bound"] = bool(
            metrics["baselines"]["brute_force"]["energy_used_ws"] <= energy_bound
        )
    metrics["wall_time_s"] = time.perf_counter() - wall0
    return metrics, loc, np.asarray(fast.N)
