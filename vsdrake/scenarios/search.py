"""The ``camera-search`` scenario (chapter 4, section 4.4): stage 1 of Figs. 2.2-2.3 in fast mode.

The camera robot searches the realistic operational space (section 4.3, reference scene's
marker at L_M = 2.87 m, 25 mm grid) for the node whose single image needs the fewest averaged
pictures; N comes from a NoiseField (fast mode). Energies: the closed-form cost of
:mod:`vsdrake.search.energy` (physical model, tau_delay = 0), scaled so the Table 4.1 move costs
the printed 10.895 W s (the physical model gives 1.08e10 W s; see docs/errata_search_draft.md),
which is the scale on which section 4.4's E_bound = 12 W s is meaningful.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.scenarios.output import write_metrics

__all__ = ["SEARCH_SCENARIOS", "run", "setup"]

SEARCH_SCENARIOS: dict[str, str] = {
    "camera-search": "chapter 4: energy-bounded camera-location search over the realistic operational space "
    "(fast mode, NoiseField with two minima), with brute-force and greedy baselines",
}

_CACHE: dict = {}


def setup(resolution: float = 0.025, tau_delay: float = 0.0):
    """(space, calibrated energy matrix, scale), cached per (resolution, tau_delay)."""
    from vsdrake.search.energy import EnergyModel, calibrated_scale, energy_matrix, mass_matrix_diagonals
    from vsdrake.search.space import build_operational_space

    key = (float(resolution), float(tau_delay))
    if key not in _CACHE:
        space = build_operational_space(resolution=resolution)
        model = EnergyModel(tau_delay=tau_delay)
        scale = calibrated_scale(model)
        E = energy_matrix(space.q, model, M_diag=mass_matrix_diagonals(space.q)) * scale
        _CACHE[key] = (space, E, scale)
    return _CACHE[key]


def run(name: str, *, out=None, duration=None, energy_threshold: float = 1.0, k_est: float = 5.0,
        k_sd: float = 50.0, seed: int = 0, energy_bound: float = 12.0, field: str = "dissertation",
        sigma_target: float = 1.0, resolution: float = 0.025, tau_delay: float = 0.0) -> dict:
    """Run ``camera-search``; write ``out/metrics.json``; return the metrics.

    ``field``: "dissertation" (two minima, one global) or "random" (seeded by ``seed``).
    """
    from vsdrake.search.algorithm import (
        FieldEnvironment,
        SearchConfig,
        avg_dis_new,
        dissertation_field,
        random_field,
        run_search,
    )
    from vsdrake.search.baselines import brute_force, greedy_nearest_best

    if name not in SEARCH_SCENARIOS:
        raise ConfigError(f"unknown search scenario {name!r}; valid names: {sorted(SEARCH_SCENARIOS)}")
    if duration is not None:
        raise ConfigError("camera-search has no duration (it runs until the search terminates)")
    if field not in ("dissertation", "random"):
        raise ConfigError(f"field must be 'dissertation' or 'random'; got {field!r}")
    config = SearchConfig(E_bound=energy_bound, E_T=energy_threshold, K_est=k_est, K_sd=k_sd, seed=seed)
    wall0 = time.perf_counter()
    space, E, scale = setup(resolution, tau_delay)
    P = space.nodes
    noise = dissertation_field(P) if field == "dissertation" else random_field(P, seed)
    env = FieldEnvironment(P, noise, sigma_target)
    start = int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))
    r = run_search(P, E, env, config, start=start)
    g_N = int(env.N.min())
    bf = brute_force(E, env, start=start, E_bound=energy_bound)
    gr = greedy_nearest_best(P, E, env, start=start, E_bound=energy_bound)

    def summary(res):
        return {"reached_global_minimum": bool(res.final_pictures == g_N), "iterations": int(res.iterations),
                "energy_used_ws": float(res.energy_used), "final_pictures_needed": int(res.final_pictures),
                "within_energy_bound": bool(res.energy_used <= energy_bound + 1e-9)}

    metrics = {
        "scenario": name,
        "reached_global_minimum": bool(r.final_pictures == g_N),
        "iterations": int(r.iterations),
        "energy_used_ws": float(r.energy_used),
        "energy_bound_ws": float(energy_bound),
        "energy_threshold_ws": float(energy_threshold),
        "final_pictures_needed": int(r.final_pictures),
        "global_min_pictures_needed": g_N,
        "best_explored_pictures_needed": int(r.best_explored_pictures),
        "ended_at_best_explored": bool(r.ended_at_best),
        "avg_dis_new_m": avg_dis_new(P, r),
        "k_est": k_est, "k_sd_per_m": k_sd, "seed": seed, "field": field, "sigma_target": sigma_target,
        "start_node": start, "final_node": int(r.final_node), "final_position_m": P[r.final_node].tolist(),
        "path": [int(i) for i in r.path], "pictures_along_path": [int(n) for n in r.pictures],
        "energy_remaining_along_path_ws": [float(e) for e in r.energy_remaining],
        "skipped_initial_nodes": r.skipped_initial,
        "nodes": space.counts, "grid_resolution_m": resolution, "tau_delay_s": tau_delay,
        "energy_scale_to_table_4_1": scale,
        "baselines": {"brute_force": summary(bf), "greedy_nearest_best": summary(gr)},
        "camera_orientation": "optical axis down, baseline along +X_V (R_VC = diag(1, -1, -1)), section 4.3.3",
        "mode": "fast (sigma read from the NoiseField)",
        "wall_time_s": time.perf_counter() - wall0,
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_metrics(out, metrics)
    return metrics
