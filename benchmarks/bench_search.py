"""Benchmarks of the camera-location search (chapter 4): energy-cost rate, explorable set, iteration time.

Run: .venv/bin/python benchmarks/bench_search.py
Goal (issue "Search"): the whole explorable-set computation for a 1,000-node grid in <= 50 ms.
"""

from __future__ import annotations

import time

import numpy as np

from vsdrake.search.algorithm import FieldEnvironment, SearchConfig, dissertation_field, explorable_set, run_search
from vsdrake.search.energy import EnergyModel, calibrated_scale, energy_cost, energy_matrix, mass_matrix_diagonals
from vsdrake.search.space import build_operational_space


def best_of(fn, n=7):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main():
    t0 = time.perf_counter()
    space = build_operational_space(resolution=0.0185)
    t_space = time.perf_counter() - t0
    m = len(space.nodes)
    print(f"operational space at 18.5 mm: {space.counts} in {t_space * 1e3:.1f} ms")
    model = EnergyModel(tau_delay=0.0)
    t0 = time.perf_counter()
    M = mass_matrix_diagonals(space.q)
    print(f"mass-matrix diagonals (Drake) for {m} nodes: {(time.perf_counter() - t0) * 1e3:.1f} ms (once per grid)")

    # energy-cost evaluations per second (closed form, one row of m)
    t_row = best_of(lambda: energy_matrix(space.q, model, M_diag=M, rows=[0]))
    print(f"energy row (1 x {m}): {t_row * 1e3:.3f} ms -> {m / t_row:.3g} evaluations/s")
    t_full = best_of(lambda: energy_matrix(space.q, model, M_diag=M), n=3)
    print(f"full energy matrix ({m} x {m}): {t_full * 1e3:.1f} ms -> {m * m / t_full:.3g} evaluations/s")
    qa, qb = space.q[0], space.q[-1]
    t_one = best_of(lambda: energy_cost(qa, qb, model), n=200)
    print(f"single energy_cost call: {t_one * 1e6:.1f} us")

    # the whole explorable-set computation for one step, energies computed on the fly
    cur, best = 0, m // 2

    def explorable():
        E1 = energy_matrix(space.q, model, M_diag=M, rows=[cur])[0]
        E2 = energy_matrix(space.q, model, M_diag=M, rows=[best])[0]  # symmetric: E(P, best) = E(best, P)
        return explorable_set(E1, E2, 5.0, 10.0)

    t_exp = best_of(explorable, n=20)
    print(f"explorable set, {m} nodes, energies on the fly: {t_exp * 1e3:.3f} ms (goal <= 50 ms)")
    E = energy_matrix(space.q, model, M_diag=M) * calibrated_scale(model)
    t_exp_pre = best_of(lambda: explorable_set(E[cur], E[:, best], 5.0, 10.0), n=50)
    print(f"explorable set, {m} nodes, precomputed matrix: {t_exp_pre * 1e6:.1f} us")

    env = FieldEnvironment(space.nodes, dissertation_field(space.nodes), 1.0)
    start = int(np.argmin(np.linalg.norm(space.nodes - space.nodes.mean(0), axis=1)))
    t0 = time.perf_counter()
    r = run_search(space.nodes, E, env, SearchConfig(E_bound=12.0, E_T=1.0), start=start)
    t_run = time.perf_counter() - t0
    moves = len(r.path) - 1
    print(f"fast-mode search on {m} nodes: {moves} moves in {t_run * 1e3:.1f} ms -> {t_run / moves * 1e3:.2f} ms/iteration")
    print("rendered mode: not implemented (see the report)")


if __name__ == "__main__":
    main()
