"""Benchmarks of the camera-location search (chapter 4).

Run: .venv/bin/python benchmarks/bench_search.py [--quick] [--json out.json]

Measures (best of several runs, wall clock):

* the explorable-set computation (eqs. 4.5-4.10) for a 1,000-node grid, energies evaluated on the fly
  (goal of the Search issue: <= 50 ms) and from a precomputed matrix;
* energy-cost evaluations per second (closed form, section 4.2.4), against the named peer that
  computes the same number the long way: simulating the move on the Drake inner loop
  (``simulate_move_energy``, MultibodyPlant + RK3);
* time per search iteration in fast mode (401 and ~1,000 nodes), in rendered mode (render the stereo
  pair + eq. 1.1 noise + Algorithm 1, 480 x 270 and 960 x 540), and on the diagram driver;
* Algorithm 1 on one rendered image against skimage's ``estimate_sigma`` (a named peer).

``--quick`` shrinks every size for a smoke test (numbers then mean little).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from vsdrake.diagrams.energy import calibrated_scale, mass_matrix_diagonals, simulate_move_energy
from vsdrake.search.algorithm import FieldEnvironment, SearchConfig, dissertation_field, explorable_set, run_search
from vsdrake.search.energy import EnergyModel, energy_cost, energy_matrix, table_4_1_move
from vsdrake.search.space import build_operational_space


def best_of(fn, n=7):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def bench_explorable(out, quick):
    res = 0.04 if quick else 0.0185
    t0 = time.perf_counter()
    space = build_operational_space(resolution=res)
    out["space_build_ms"] = 1e3 * (time.perf_counter() - t0)
    m = out["explorable_nodes"] = len(space.nodes)
    print(f"operational space at {res * 1e3:.1f} mm: {space.counts} in {out['space_build_ms']:.1f} ms")
    model = EnergyModel(tau_delay=0.0)
    t0 = time.perf_counter()
    M = mass_matrix_diagonals(space.q)
    print(f"mass-matrix diagonals (Drake) for {m} nodes: {(time.perf_counter() - t0) * 1e3:.1f} ms (once per grid)")
    cur, best = 0, m // 2

    def explorable():  # one step: E(P_c, .) and E(., P_exp_min) on the fly (E symmetric), then eq. 4.9
        E1 = energy_matrix(space.q, model, M_diag=M, rows=[cur])[0]
        E2 = energy_matrix(space.q, model, M_diag=M, rows=[best])[0]
        return explorable_set(E1, E2, 5.0, 10.0)

    out["explorable_on_the_fly_ms"] = 1e3 * best_of(explorable, n=20)
    print(f"explorable set, {m} nodes, energies on the fly: {out['explorable_on_the_fly_ms']:.3f} ms (goal <= 50 ms)")
    t0 = time.perf_counter()
    E = energy_matrix(space.q, model, M_diag=M)
    out["energy_matrix_ms"] = 1e3 * (time.perf_counter() - t0)
    out["energy_evaluations_per_s_matrix"] = m * m / (out["energy_matrix_ms"] / 1e3)
    print(
        f"full energy matrix ({m} x {m}): {out['energy_matrix_ms']:.1f} ms -> "
        f"{out['energy_evaluations_per_s_matrix']:.3g} evaluations/s"
    )
    out["explorable_precomputed_us"] = 1e6 * best_of(lambda: explorable_set(E[cur], E[:, best], 5.0, 10.0), n=50)
    print(f"explorable set, {m} nodes, precomputed matrix: {out['explorable_precomputed_us']:.1f} us")
    return space, E * calibrated_scale(model)


def bench_energy_rate(out, space, quick):
    model = EnergyModel(tau_delay=0.0)
    m = len(space.q)
    t_row = best_of(lambda: energy_matrix(space.q, model, rows=[0]))
    out["energy_evaluations_per_s_row"] = m / t_row
    qa, qb = space.q[0], space.q[-1]
    t_one = best_of(lambda: energy_cost(qa, qb, model), n=200)
    out["energy_cost_single_us"] = 1e6 * t_one
    print(
        f"energy row (1 x {m}): {t_row * 1e3:.3f} ms -> {m / t_row:.3g} evaluations/s; "
        f"one energy_cost call: {t_one * 1e6:.1f} us"
    )
    if quick:
        return
    q_a, q_b = table_4_1_move()
    t0 = time.perf_counter()
    sim = simulate_move_energy(q_a, q_b, 0.0, duration=0.2)
    t_sim = time.perf_counter() - t0
    M = mass_matrix_diagonals([q_a, q_b])
    closed = float(energy_cost(q_a, q_b, model, M_diag_a=M[0], M_diag_b=M[1]))
    out["energy_simulated_move_s"] = t_sim
    out["energy_closed_form_vs_simulation_speedup"] = t_sim / t_one
    print(
        f"peer: Drake inner-loop simulation of the Table 4.1 move: {t_sim:.2f} s "
        f"({sim['motion']:.5g} vs closed form {closed:.5g} W s) -> closed form {t_sim / t_one:.3g}x faster"
    )


def bench_fast_iterations(out, quick):
    from vsdrake.diagrams.search import space_and_energy
    from vsdrake.search.algorithm import CameraSearch
    from vsdrake.search.problem import central_node

    for res in (0.05,) if quick else (0.025, 0.0185):
        space, E, _ = space_and_energy(res)
        P = space.nodes
        env = FieldEnvironment(P, dissertation_field(P), 1.0)
        cfg = SearchConfig(E_bound=12.0, E_T=1.0)
        t0 = time.perf_counter()
        search = CameraSearch(P, E, cfg, start=central_node(P))  # initial nodes (4.2.1) and distances (4.4)
        t_setup = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = run_search(P, E, env, cfg, start=search.start, initial=search.initial, distances=search._distances)
        t = time.perf_counter() - t0
        moves = len(r.path) - 1
        key = f"fast_ms_per_iteration_{len(P)}_nodes"
        out[key] = 1e3 * t / moves
        out[f"fast_setup_ms_{len(P)}_nodes"] = 1e3 * t_setup
        print(
            f"fast-mode search on {len(P)} nodes: setup (initial nodes, distances) {t_setup * 1e3:.1f} ms, then "
            f"{moves} moves in {t * 1e3:.1f} ms -> {out[key]:.2f} ms/iteration"
        )


def bench_rendered(out, quick):
    from vsdrake.camera import ZED2
    from vsdrake.diagrams.rendered_environment import RenderedEnvironment
    from vsdrake.diagrams.search import make_problem

    p = make_problem(resolution=0.05 if quick else 0.025, max_iterations=2 if quick else 8)
    for w, h in ((320, 180),) if quick else ((480, 270), (960, 540)):
        env = RenderedEnvironment(p.nodes, p.q, p.field, p.sigma_target, camera=ZED2.scaled(w, h))
        env.render(p.start)  # warm up VTK
        t0 = time.perf_counter()
        r = run_search(p.nodes, p.energy, env, p.config, start=p.start)
        t = time.perf_counter() - t0
        moves = len(r.path) - 1
        rec = list(env.records.values())
        key = f"rendered_{w}x{h}"
        out[key + "_s_per_iteration"] = t / moves
        out[key + "_render_s"] = float(np.mean([x["render_s"] for x in rec]))
        out[key + "_estimate_s"] = float(np.mean([x["estimate_s"] for x in rec]))
        print(
            f"rendered-mode search {w} x {h}: {moves} moves, {len(rec)} renders in {t:.2f} s -> "
            f"{t / moves * 1e3:.0f} ms/iteration (render pair {out[key + '_render_s'] * 1e3:.0f} ms, "
            f"Algorithm 1 on both {out[key + '_estimate_s'] * 1e3:.0f} ms)"
        )
    if quick:
        return
    from skimage.restoration import estimate_sigma

    from vsdrake.vision import add_image_noise, estimate_noise_sigma

    img = add_image_noise(env.render(p.start)[0], 8.0, np.random.default_rng(0))
    t_a1 = best_of(lambda: estimate_noise_sigma(img), n=5)
    t_sk = best_of(lambda: estimate_sigma(img, channel_axis=-1, average_sigmas=True), n=5)
    out["algorithm1_960x540_ms"], out["skimage_estimate_sigma_960x540_ms"] = 1e3 * t_a1, 1e3 * t_sk
    print(
        f"Algorithm 1 on one 960 x 540 colour image: {t_a1 * 1e3:.1f} ms; peer skimage estimate_sigma: "
        f"{t_sk * 1e3:.1f} ms (ratio {t_a1 / t_sk:.2f}); sigma 8: {estimate_noise_sigma(img):.3f} vs "
        f"{estimate_sigma(img, channel_axis=-1, average_sigmas=True):.3f}"
    )


def bench_diagram(out, quick):
    from vsdrake.diagrams.search import build_camera_search, make_problem, simulate_camera_search

    p = make_problem(resolution=0.05, max_iterations=0 if quick else 10)
    run = simulate_camera_search(build_camera_search(p), max_time=10.0)
    moves = len(run.result.path) - 1
    out["diagram_fast_wall_s_per_move"] = run.wall_time / moves
    out["diagram_fast_sim_s_per_move"] = run.sim_time / moves
    print(
        f"diagram driver (fast, inner loop on the MultibodyPlant): {moves} moves, {run.sim_time:.2f} s simulated in "
        f"{run.wall_time:.2f} s wall -> {run.wall_time / moves:.2f} s/move, real-time factor "
        f"{run.sim_time / run.wall_time:.2f}"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    ap.add_argument("--json", default=None, help="write the numbers to this file")
    args = ap.parse_args(argv)
    out = {}
    space, _ = bench_explorable(out, args.quick)
    bench_energy_rate(out, space, args.quick)
    bench_fast_iterations(out, args.quick)
    bench_rendered(out, args.quick)
    bench_diagram(out, args.quick)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, sort_keys=True)
    return out


if __name__ == "__main__":
    main()
