"""Baselines for the camera-location search, on the same nodes, energies and environments.

* :func:`brute_force`: visit every node (nearest-energy tour from the start), then go to the best;
  energy unbounded, so it reports what visiting all nodes costs.
* :func:`greedy_nearest_best`: always move to the unexplored node nearest (Euclidean) to the best
  node explored so far, among those from which the camera can still return to it within the
  energy left (the same guarantee as eq. 4.9 applied at every step).
* :func:`cheapest_first`: the bounded version of brute force: always the unexplored node that is
  cheapest to reach, under the same return guarantee (an exhaustive sweep that stops when the
  energy runs out).
* :func:`gp_lcb`: Gaussian-process Bayesian optimisation (GP-BO) under the same return guarantee:
  a zero-noise GP on N with a squared-exponential kernel, next node = argmin of the lower
  confidence bound mu - kappa sigma among the explorable nodes.

Every baseline, like the search, starts with the free picture at the start node; ``iterations``
counts the moves to new nodes (the final move back to the best node is not an iteration).
"""

from __future__ import annotations

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.search.algorithm import SearchResult

__all__ = ["brute_force", "greedy_nearest_best", "cheapest_first", "gp_lcb"]


def _result(path, pics, steps, E_bound, explored, iterations=None):
    used = float(np.sum(steps))
    b = min(explored, key=lambda k: (explored[k], k))
    rem = list(E_bound - np.cumsum(steps))
    return SearchResult(
        path=path,
        pictures=pics,
        energy_step=list(steps),
        energy_remaining=rem,
        return_energy=[0.0] * len(path),
        guarded=[True] * len(path),
        explored=explored,
        final_node=path[-1],
        final_pictures=explored[path[-1]],
        best_explored_node=int(b),
        best_explored_pictures=int(explored[b]),
        iterations=len(explored) - 1 if iterations is None else int(iterations),
        energy_used=used,
        energy_bound=float(E_bound),
    )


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


def greedy_nearest_best(
    nodes, energy, environment, *, start: int = 0, E_bound: float = 12.0, max_iterations: int = 10_000
) -> SearchResult:
    """Greedy: visit the candidate nearest the best node explored so far (ties: the cheapest move),
    keeping the same return guarantee as the search (eq. 4.9 at every step)."""
    P = np.asarray(nodes, float)
    E = np.asarray(energy, float)

    def choose(cur, cand, explored):
        best = min(explored, key=lambda k: (explored[k], k))
        d = np.linalg.norm(P[cand] - P[best], axis=1)
        return cand[np.lexsort((E[cur, cand], d))[0]]

    return _guarded_walk(choose, E, environment, start, E_bound, max_iterations)


def _guarded_walk(choose, energy, environment, start, E_bound, max_iterations):
    """Shared loop: ``choose(cur, candidates, explored) -> node``; candidates keep the return guarantee."""
    E = np.asarray(energy, float)
    if not (np.isfinite(E_bound) and E_bound >= 0):
        raise InvalidArgumentError(f"E_bound must be a finite energy >= 0 W s; got {E_bound!r}")
    m = len(E)
    cur = int(start)
    budget = float(E_bound)
    explored = {cur: environment.pictures_needed(cur)}
    path, pics, steps = [cur], [explored[cur]], [0.0]
    left = np.ones(m, bool)
    left[cur] = False
    for _ in range(max_iterations):
        best = min(explored, key=lambda k: (explored[k], k))
        cand = np.nonzero(left & (E[cur] + E[:, best] <= budget))[0]  # eq. (4.9) at every step
        if len(cand) == 0:
            break
        nxt = int(choose(cur, cand, explored))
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


def cheapest_first(
    energy, environment, *, start: int = 0, E_bound: float = 12.0, max_iterations: int = 10_000
) -> SearchResult:
    """Bounded brute force: the cheapest unexplored node to reach next, always able to return."""
    E = np.asarray(energy, float)
    return _guarded_walk(
        lambda cur, cand, explored: cand[np.argmin(E[cur, cand])], E, environment, start, E_bound, max_iterations
    )


def gp_posterior(X_train, y_train, X_query, length_scale: float):
    """(mean, std) of a zero-noise GP with k(a, b) = s^2 exp(-|a - b|^2 / (2 l^2)) and a constant mean.

    The constant mean and the signal variance s^2 are the sample mean and variance of ``y_train``
    (s^2 = 1 with a single sample); a 1e-9 s^2 jitter keeps the Cholesky factor positive definite.
    """
    X = np.asarray(X_train, float)
    y = np.asarray(y_train, float)
    Q = np.asarray(X_query, float)
    mean0 = float(y.mean())
    s2 = float(y.var()) if len(y) > 1 and y.var() > 0 else 1.0

    def k(A, B):
        d2 = np.sum((A[:, None, :] - B[None, :, :]) ** 2, axis=-1)
        return s2 * np.exp(-0.5 * d2 / length_scale**2)

    L = np.linalg.cholesky(k(X, X) + 1e-9 * s2 * np.eye(len(X)))
    alpha = np.linalg.solve(L.T, np.linalg.solve(L, y - mean0))
    Kq = k(Q, X)
    v = np.linalg.solve(L, Kq.T)
    mu = mean0 + Kq @ alpha
    var = np.maximum(s2 - np.sum(v * v, axis=0), 0.0)
    return mu, np.sqrt(var)


def gp_lcb(
    nodes,
    energy,
    environment,
    *,
    start: int = 0,
    E_bound: float = 12.0,
    kappa: float = 2.0,
    length_scale: float | None = None,
    max_iterations: int = 10_000,
) -> SearchResult:
    """GP-BO baseline: next node = argmin mu - kappa sigma (GP-LCB, Srinivas et al. 2010) among the
    unexplored nodes from which the camera can still return to its best node.

    ``length_scale`` defaults to 0.1 x the largest node distance (not fitted: a fixed prior, the
    way a user without knowledge of the field would set it); kappa = 2 is the usual default.
    """
    P = np.asarray(nodes, float)
    if not (np.isfinite(kappa) and kappa >= 0):
        raise InvalidArgumentError(f"kappa must be a finite number >= 0; got {kappa!r}")
    if length_scale is None:
        length_scale = 0.1 * float(np.linalg.norm(P.max(0) - P.min(0)))
    if not (np.isfinite(length_scale) and length_scale > 0):
        raise InvalidArgumentError(f"length_scale must be > 0 m; got {length_scale!r}")

    def choose(cur, cand, explored):
        idx = np.fromiter(explored.keys(), int)
        y = np.fromiter(explored.values(), float)
        mu, sd = gp_posterior(P[idx], y, P[cand], length_scale)
        return cand[np.argmin(mu - kappa * sd)]

    return _guarded_walk(choose, energy, environment, start, E_bound, max_iterations)
