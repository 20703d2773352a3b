"""Baselines for the camera-location search, on the same nodes, energies and environments.

* :func:`brute_force`: visit every node (nearest-energy tour from the start), then go to the best;
  energy unbounded, so it reports what visiting all nodes costs.
* :func:`greedy_nearest_best`: always move to the unexplored node nearest (Euclidean) to the best
  node explored so far, among those from which the camera can still return to it within the
  energy left (the same guarantee as eq. 4.9 applied at every step).
"""

from __future__ import annotations

import numpy as np

from vsdrake.search.algorithm import SearchResult

__all__ = ["brute_force", "greedy_nearest_best"]


def _result(path, pics, steps, E_bound, explored):
    used = float(np.sum(steps))
    b = min(explored, key=lambda k: (explored[k], k))
    rem = list(E_bound - np.cumsum(steps))
    return SearchResult(path=path, pictures=pics, energy_step=list(steps), energy_remaining=rem,
                        return_energy=[0.0] * len(path), guarded=[True] * len(path), explored=explored,
                        final_node=path[-1], final_pictures=explored[path[-1]], best_explored_node=int(b),
                        best_explored_pictures=int(explored[b]), iterations=len(path) - 1, energy_used=used,
                        energy_bound=float(E_bound))


def brute_force(energy, environment, *, start: int = 0, E_bound: float = np.inf) -> SearchResult:
    E = np.asarray(energy, float)
    m = len(E)
    cur = int(start)
    explored = {cur: environment.pictures_needed(cur)}
    path, pics, steps = [cur], [explored[cur]], [0.0]
    left = np.ones(m, bool)
    left[cur] = False
    while left.any():
        cand = np.nonzero(left)[0]
        nxt = int(cand[np.argmin(E[cur, cand])])
        steps.append(float(E[cur, nxt]))
        cur = nxt
        left[cur] = False
        explored[cur] = environment.pictures_needed(cur)
        path.append(cur)
        pics.append(explored[cur])
    best = min(explored, key=lambda k: (explored[k], k))
    if best != cur:
        steps.append(float(E[cur, best]))
        path.append(best)
        pics.append(explored[best])
    return _result(path, pics, steps, E_bound, explored)


def greedy_nearest_best(nodes, energy, environment, *, start: int = 0, E_bound: float = 12.0,
                        max_iterations: int = 10_000) -> SearchResult:
    P = np.asarray(nodes, float)
    E = np.asarray(energy, float)
    m = len(P)
    cur = int(start)
    budget = float(E_bound)
    explored = {cur: environment.pictures_needed(cur)}
    path, pics, steps = [cur], [explored[cur]], [0.0]
    left = np.ones(m, bool)
    left[cur] = False
    for _ in range(max_iterations):
        best = min(explored, key=lambda k: (explored[k], k))
        ok = left & (E[cur] + E[:, best] <= budget)
        cand = np.nonzero(ok)[0]
        if len(cand) == 0:
            break
        d = np.linalg.norm(P[cand] - P[best], axis=1)
        nxt = int(cand[np.lexsort((E[cur, cand], d))[0]])
        budget -= E[cur, nxt]
        steps.append(float(E[cur, nxt]))
        cur = nxt
        left[cur] = False
        explored[cur] = environment.pictures_needed(cur)
        path.append(cur)
        pics.append(explored[cur])
    best = min(explored, key=lambda k: (explored[k], k))
    if best != cur and E[cur, best] <= budget:
        steps.append(float(E[cur, best]))
        path.append(best)
        pics.append(explored[best])
    return _result(path, pics, steps, E_bound, explored)
