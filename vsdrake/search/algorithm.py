"""The camera-location search of section 4.2 (eqs. 4.1-4.18), as a library.

Conventions (where the text is silent):

* The node the camera starts at is photographed first (no energy) and counts as explored;
  then the camera visits the four initial nodes (section 4.2.1) in order, each under the
  same explorable-set rule as every later move (eqs. 4.5-4.10); an initial node that rule
  excludes is skipped (recorded in ``SearchResult.skipped_initial``).
* Eq. (4.16)'s expectation of the clipped normal Z_new = min(Z, N_exp_min), Z ~ N(mu, sigma),
  is evaluated in closed form, E[min(Z, m)] = mu Phi(a) - sigma phi(a) + m (1 - Phi(a)),
  a = (m - mu)/sigma (sigma = 0: min(mu, m)). The selection is therefore deterministic for a
  given environment; a seed only breaks exact ties (and draws random environments).
* Termination: no unexplored node is explorable, or ``max_iterations`` moves. The camera then
  moves to the best explored node it can reach (N_exp_min of eq. 4.8) when that is not the
  current node.
* Energies are W s; the energy matrix is given (see :mod:`vsdrake.search.energy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from vsdrake.vision.averaging import pictures_needed as _pictures_needed
from vsdrake.vision.noise import NoiseField, NoiseWell

__all__ = [
    "SearchConfig",
    "SearchResult",
    "FieldEnvironment",
    "estimate_pictures",
    "clipped_normal_mean",
    "initial_nodes",
    "feasible_set",
    "explorable_set",
    "modified_evaluation",
    "run_search",
    "dissertation_field",
    "random_field",
    "avg_dis_new",
]


@dataclass(frozen=True)
class SearchConfig:
    """Parameters of section 4.2 / 4.4.

    E_bound : initial energy available for moving (W s), >= 0.
    E_T : energy threshold of eqs. (4.6)/(4.9) (W s), >= 0.
    K_est : IDW exponent of eq. (4.1), > 0.
    K_sd : eq. (4.13)'s factor (1/m), >= 0.
    max_iterations : cap on the number of moves after the initial nodes.
    """

    E_bound: float = 12.0
    E_T: float = 2.0
    K_est: float = 5.0
    K_sd: float = 50.0
    max_iterations: int = 500
    seed: int = 0

    def __post_init__(self):
        if not (math.isfinite(self.E_bound) and self.E_bound >= 0):
            raise ValueError(f"E_bound must be a finite energy >= 0 W s; got {self.E_bound!r}")
        if not (math.isfinite(self.E_T) and self.E_T >= 0):
            raise ValueError(f"E_T must be a finite energy >= 0 W s; got {self.E_T!r}")
        if not (math.isfinite(self.K_est) and self.K_est > 0):
            raise ValueError(f"K_est must be > 0 (eq. 4.1); got {self.K_est!r}")
        if not (math.isfinite(self.K_sd) and self.K_sd >= 0):
            raise ValueError(f"K_sd must be >= 0 1/m (eq. 4.13); got {self.K_sd!r}")
        if not (isinstance(self.max_iterations, (int, np.integer)) and self.max_iterations >= 0):
            raise ValueError(f"max_iterations must be an integer >= 0; got {self.max_iterations!r}")


@dataclass
class SearchResult:
    """What the search did. Arrays are per visited node, in order (path[0] = start)."""

    path: list
    pictures: list  # N measured at each visited node
    energy_step: list  # energy of the move that reached it (0 for the start)
    energy_remaining: list  # E_bound after that move
    return_energy: list  # E(current, best explored node reachable) after the move
    guarded: list  # True where the move was chosen under E_bound <= E_T (eq. 4.9)
    explored: dict  # node index -> N
    final_node: int
    final_pictures: int
    best_explored_node: int
    best_explored_pictures: int
    iterations: int  # moves after the initial nodes
    energy_used: float
    energy_bound: float
    skipped_initial: list = field(default_factory=list)
    initial: list = field(default_factory=list)

    @property
    def ended_at_best(self) -> bool:
        return self.final_pictures == self.best_explored_pictures


class FieldEnvironment:
    """Fast mode: N at a node from a NoiseField's sigma directly, N = max(1, ceil((sigma/sigma_target)^2)).

    ``field`` is a :class:`NoiseField` or anything with ``sigma(p)`` / a callable p -> sigma.
    """

    def __init__(self, nodes, field, sigma_target: float):
        if not (np.isfinite(sigma_target) and sigma_target > 0):
            raise ValueError(f"sigma_target must be a finite number > 0; got {sigma_target!r}")
        self.nodes = np.asarray(nodes, float)
        fn = field.sigma if hasattr(field, "sigma") else field
        sigma = np.asarray(fn(self.nodes), float).reshape(len(self.nodes))
        bad = ~np.isfinite(sigma) | (sigma < 0)
        if bad.any():
            i = int(np.nonzero(bad)[0][0])
            raise ValueError(
                f"the noise field returned an invalid sigma {float(sigma[i])!r} at node {i} {self.nodes[i].tolist()} "
                f"({int(bad.sum())} node(s)); sigma must be finite and >= 0"
            )
        self.sigma = sigma
        self.sigma_target = float(sigma_target)
        self.N = np.array([_pictures_needed(s, sigma_target) for s in sigma], dtype=int)

    def pictures_needed(self, index: int) -> int:
        return int(self.N[index])


# -- eq. 4.1 --------------------------------------------------------------------------
def estimate_pictures(nodes, explored_idx, explored_N, K_est: float) -> np.ndarray:
    """Eq. (4.1): inverse-distance-weighted estimate N_tilde at every node (exact at explored ones)."""
    if not (np.isfinite(K_est) and K_est > 0):
        raise ValueError(f"K_est must be > 0 (eq. 4.1); got {K_est!r}")
    P = np.asarray(nodes, float)
    idx = np.asarray(explored_idx, int)
    Ne = np.asarray(explored_N, float)
    if len(idx) == 0:
        raise ValueError("eq. (4.1) needs at least one explored node")
    D = np.linalg.norm(P[:, None, :] - P[idx][None, :, :], axis=-1)
    zero = D == 0
    with np.errstate(divide="ignore"):
        logD = np.log(np.where(zero, 1.0, D))
    logw = -K_est * logD
    logw -= logw.max(axis=1, keepdims=True)  # scale-free: ED^-K normalised, no overflow at large K
    w = np.exp(logw)
    est = (w @ Ne) / w.sum(axis=1)
    hit = zero.any(axis=1)
    est[hit] = Ne[np.argmax(zero[hit], axis=1)]
    return est


def clipped_normal_mean(mu, sigma, m) -> np.ndarray:
    """E[min(Z, m)] for Z ~ N(mu, sigma^2) (eqs. 4.14-4.16), closed form."""
    mu, sigma, m = np.broadcast_arrays(np.asarray(mu, float), np.asarray(sigma, float), np.asarray(m, float))
    shape = mu.shape
    if np.any(sigma < 0):
        raise ValueError("sigma must be >= 0")
    out = np.atleast_1d(np.minimum(mu, m).astype(float))
    mu, sigma, m = np.atleast_1d(mu), np.atleast_1d(sigma), np.atleast_1d(m)
    pos = sigma > 0
    a = (m[pos] - mu[pos]) / sigma[pos]
    out[pos] = mu[pos] * norm.cdf(a) - sigma[pos] * norm.pdf(a) + m[pos] * norm.sf(a)
    return out.reshape(shape) if shape else float(out[0])


def modified_evaluation(nodes, candidates, explored_idx, explored_N, N_exp_min, K_est, K_sd) -> np.ndarray:
    """N_hat (eq. 4.16) at ``candidates``: clipped expectation with mu = eq. 4.1, sigma = K_sd ED_min."""
    P = np.asarray(nodes, float)
    cand = np.asarray(candidates, int)
    mu = estimate_pictures(P, explored_idx, explored_N, K_est)[cand]
    ed_min = np.linalg.norm(P[cand][:, None, :] - P[np.asarray(explored_idx, int)][None], axis=-1).min(axis=1)
    return clipped_normal_mean(mu, K_sd * ed_min, N_exp_min)


# -- eqs. 4.5-4.10 ------------------------------------------------------------------
def feasible_set(E_from_current, E_bound: float) -> np.ndarray:
    """Eq. (4.5): mask of nodes with E(P_c, P) <= E_bound."""
    return np.asarray(E_from_current) <= E_bound


def explorable_set(E_from_current, E_to_best, E_bound: float, E_T: float) -> np.ndarray:
    """Eqs. (4.6)/(4.9): feasible if E_bound > E_T, else E(P_c, P) + E(P, P_exp_min) <= E_bound."""
    if E_bound < 0:
        raise ValueError(f"E_bound must be >= 0 W s; got {E_bound!r}")
    E1 = np.asarray(E_from_current)
    if E_bound > E_T:
        return E1 <= E_bound
    return E1 + np.asarray(E_to_best) <= E_bound


def exp_min_node(E_from_current, E_bound, explored_idx, explored_N) -> int:
    """Eqs. (4.7)-(4.8): the explored node with the fewest pictures within the feasible set."""
    idx = np.asarray(explored_idx, int)
    Ne = np.asarray(explored_N, float)
    feas = np.asarray(E_from_current)[idx] <= E_bound
    if not feas.any():
        raise RuntimeError("no explored node is feasible (the current node always is): inconsistent energies")
    cand = np.nonzero(feas)[0]
    return int(idx[cand[np.argmin(Ne[cand])]])


def initial_nodes(nodes, resolution: float | None = None, *, perpendicular_tol: float = 0.1) -> list:
    """Section 4.2.1: the two farthest-apart boundary nodes, then the farthest pair perpendicular to them.

    Boundary nodes: lattice nodes with fewer than 6 of their 6 axis neighbours in the set
    (``resolution`` = lattice spacing; estimated from the nearest-neighbour distance if None).
    Perpendicular: |cos| of the angle between the two lines <= ``perpendicular_tol``.
    """
    P = np.asarray(nodes, float)
    if len(P) < 4:
        raise ValueError(f"need at least 4 nodes for the initial set; got {len(P)}")
    if resolution is None:
        D = np.linalg.norm(P[:, None] - P[None], axis=-1)
        np.fill_diagonal(D, np.inf)
        resolution = float(D.min())
    keys = {tuple(k) for k in np.round(P / resolution).astype(int).tolist()}
    K = np.round(P / resolution).astype(int)
    steps = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    nb = np.array([[tuple(k + s) in keys for s in steps] for k in K])
    bidx = np.nonzero(nb.sum(axis=1) < 6)[0]
    B = P[bidx]
    D = np.linalg.norm(B[:, None] - B[None], axis=-1)
    i, j = np.unravel_index(np.argmax(D), D.shape)
    u = (B[j] - B[i]) / D[i, j]
    V = B[None, :, :] - B[:, None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(V @ u) / D
    ok = (cos <= perpendicular_tol) & (D > 0)
    used = np.zeros(len(B), bool)
    used[[i, j]] = True
    ok &= ~used[:, None] & ~used[None, :]
    if not ok.any():
        raise ValueError("no boundary node pair is perpendicular to the first one within the tolerance")
    k, l = np.unravel_index(np.argmax(np.where(ok, D, -1)), D.shape)
    return [int(bidx[i]), int(bidx[j]), int(bidx[k]), int(bidx[l])]


# -- the search ---------------------------------------------------------------------
def run_search(nodes, energy, environment, config: SearchConfig, *, start: int = 0, initial=None) -> SearchResult:
    """Run the section 4.2 search.

    Parameters
    ----------
    nodes : (m, 3) node positions (m).
    energy : (m, m) E[i, j] = E(P_i, P_j) in W s (>= 0, zero diagonal).
    environment : object with ``pictures_needed(index) -> int``.
    config : SearchConfig.
    start : index of the node the camera starts at.
    initial : the four initial node indices (default :func:`initial_nodes`).
    """
    P = np.asarray(nodes, float)
    E = np.asarray(energy, float)
    m = len(P)
    if E.shape != (m, m) or not np.all(np.isfinite(E)) or np.any(E < 0):
        raise ValueError(f"energy must be a finite non-negative ({m}, {m}) matrix")
    if not 0 <= start < m:
        raise ValueError(f"start must index a node (0..{m - 1}); got {start}")
    rng = np.random.default_rng(config.seed)
    initial = list(initial_nodes(P) if initial is None else initial)
    budget = float(config.E_bound)
    cur = int(start)
    explored = {cur: environment.pictures_needed(cur)}
    res = SearchResult(path=[cur], pictures=[explored[cur]], energy_step=[0.0], energy_remaining=[budget],
                       return_energy=[0.0], guarded=[budget <= config.E_T], explored=explored, final_node=cur,
                       final_pictures=explored[cur], best_explored_node=cur, best_explored_pictures=explored[cur],
                       iterations=0, energy_used=0.0, energy_bound=budget, initial=initial)
    unexplored = np.ones(m, bool)
    unexplored[cur] = False

    def state():
        idx = np.fromiter(explored.keys(), int)
        Ne = np.fromiter(explored.values(), float)
        best = exp_min_node(E[cur], budget, idx, Ne)
        return idx, Ne, best

    def move(nxt, guarded):
        nonlocal cur, budget
        step = float(E[cur, nxt])
        budget -= step
        cur = int(nxt)
        if cur not in explored:
            explored[cur] = environment.pictures_needed(cur)
            unexplored[cur] = False
        idx, Ne, best = state()
        res.path.append(cur)
        res.pictures.append(explored[cur])
        res.energy_step.append(step)
        res.energy_remaining.append(budget)
        res.return_energy.append(float(E[cur, best]))
        res.guarded.append(bool(guarded))

    for node in initial:
        if node in explored:
            continue
        idx, Ne, best = state()
        ok = explorable_set(E[cur], E[:, best], budget, config.E_T)
        if ok[node]:
            move(node, budget <= config.E_T)
        else:
            res.skipped_initial.append(int(node))

    while res.iterations < config.max_iterations:
        idx, Ne, best = state()
        ok = explorable_set(E[cur], E[:, best], budget, config.E_T) & unexplored
        cand = np.nonzero(ok)[0]
        if len(cand) == 0:
            break
        Nhat = modified_evaluation(P, cand, idx, Ne, explored[best], config.K_est, config.K_sd)
        ties = np.nonzero(Nhat <= Nhat.min() + 1e-12)[0]
        nxt = cand[ties[rng.integers(len(ties))]] if len(ties) > 1 else cand[ties[0]]
        move(nxt, budget <= config.E_T)
        res.iterations += 1

    idx, Ne, best = state()
    if best != cur and E[cur, best] <= budget:
        move(best, True)
    res.final_node = cur
    res.final_pictures = explored[cur]
    b = min(explored, key=lambda k: (explored[k], k))
    res.best_explored_node, res.best_explored_pictures = int(b), int(explored[b])
    res.energy_used = float(config.E_bound - budget)
    return res


def avg_dis_new(nodes, result: SearchResult) -> float:
    """Eq. (4.84): mean distance from each newly explored node to the nearest previously explored one."""
    P = np.asarray(nodes, float)
    seen = [result.path[0]]
    d = []
    for n in result.path[1:]:
        if n in seen:
            continue
        d.append(float(np.linalg.norm(P[seen] - P[n], axis=1).min()))
        seen.append(n)
    return float(np.mean(d)) if d else 0.0


# -- environments -------------------------------------------------------------------
def dissertation_field(nodes, base_sigma: float = 12.0) -> NoiseField:
    """Section 4.4's setting: two minima in the operational space, only one global.

    A local minimum near one end of the space's longest axis (sigma down to 0.55 base) and a
    deeper global one near the other end (down to 0.25 base), both of width 0.15 x extent.
    """
    P = np.asarray(nodes, float)
    c = P.mean(axis=0)
    _, _, Vt = np.linalg.svd(P - c, full_matrices=False)
    s = (P - c) @ Vt[0]
    lo, hi = P[np.argmin(s)], P[np.argmax(s)]
    ext = float(s.max() - s.min())
    local = c + 0.6 * (lo - c)
    glob = c + 0.7 * (hi - c)
    w = 0.18 * ext
    return NoiseField(base_sigma=base_sigma, wells=(NoiseWell(tuple(local), 0.45 * base_sigma, w),
                                                    NoiseWell(tuple(glob), 0.75 * base_sigma, w)), min_sigma=0.5)


def random_field(nodes, seed: int, *, base_sigma: float = 12.0, n_wells: int = 3) -> NoiseField:
    """A seeded random field: ``n_wells`` Gaussian wells at random nodes with random depths and widths."""
    rng = np.random.default_rng(seed)
    P = np.asarray(nodes, float)
    ext = float(np.linalg.norm(P.max(0) - P.min(0)))
    wells = tuple(
        NoiseWell(tuple(P[rng.integers(len(P))]), float(rng.uniform(0.2, 0.8) * base_sigma),
                  float(rng.uniform(0.08, 0.2) * ext))
        for _ in range(n_wells)
    )
    return NoiseField(base_sigma=base_sigma, wells=wells, min_sigma=0.5)
