"""The camera-location search of section 4.2 (eqs. 4.1-4.18), as a library.

Conventions (where the text is silent):

* The node the camera starts at is photographed first (no energy) and counts as explored;
  then the camera visits the four initial nodes (section 4.2.1) in order, each under the
  same explorable-set rule as every later move (eqs. 4.5-4.10); an initial node that rule
  excludes is skipped (recorded in ``SearchResult.skipped_initial``).
* Eq. (4.16)'s expectation of the clipped normal Z_new = min(Z, N_exp_min), Z ~ N(mu, sigma),
  is evaluated in closed form by default, E[min(Z, m)] = mu Phi(a) - sigma phi(a) + m (1 - Phi(a)),
  a = (m - mu)/sigma (sigma = 0: min(mu, m)). The selection is therefore deterministic for a
  given environment; a seed only breaks exact ties (and draws random environments).
  ``SearchConfig(evaluation="sampled")`` evaluates eq. (4.16)'s sum as a Monte Carlo mean over
  ``samples`` seeded draws of Z per candidate (:func:`sampled_clipped_normal_mean`).
* Termination: no unexplored node is explorable, or ``max_iterations`` moves. The camera then
  moves to the best explored node it can reach (N_exp_min of eq. 4.8) when that is not the
  current node.
* Energies are W s; the energy matrix is given (see :mod:`vsdrake.search.energy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import ndtr

from vsdrake.config import check_choice
from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.vision.averaging import pictures_needed as _pictures_needed
from vsdrake.vision.noise import NoiseField, NoiseWell

__all__ = [
    "SearchConfig",
    "SearchResult",
    "FieldEnvironment",
    "validated_sigma",
    "field_sigma",
    "sigma_function",
    "two_minima_field",
    "lattice_local_minima",
    "estimate_pictures",
    "idw_estimate",
    "clipped_normal_mean",
    "sampled_clipped_normal_mean",
    "EVALUATIONS",
    "initial_nodes",
    "feasible_set",
    "explorable_set",
    "modified_evaluation",
    "run_search",
    "CameraSearch",
    "SearchState",
    "dissertation_field",
    "random_field",
    "avg_dis_new",
]


#: How eq. (4.16) is evaluated: the closed-form expectation or a seeded Monte Carlo mean.
EVALUATIONS = ("closed_form", "sampled")


@dataclass(frozen=True)
class SearchConfig:
    """Parameters of section 4.2 / 4.4.

    E_bound : initial energy available for moving (W s), >= 0.
    E_T : energy threshold of eqs. (4.6)/(4.9) (W s), >= 0.
    K_est : IDW exponent of eq. (4.1), > 0.
    K_sd : eq. (4.13)'s factor (1/m), >= 0.
    max_iterations : cap on the number of moves after the initial nodes.
    seed : breaks exact ties of eq. (4.17) (``tie_break="random"``).
    tie_break : "random" (a seeded uniform choice among the minimisers of eq. 4.17) or "first"
        (the lowest node index, what MATLAB's ``min`` returns). Ties are common: where
        K_sd ED_min << N_tilde - N_exp_min, eq. (4.16) evaluates to N_exp_min exactly.
    evaluation : "closed_form" (E[min(Z, N_exp_min)] exactly) or "sampled" (the mean of
        min(Z_k, N_exp_min) over ``samples`` draws Z_k ~ N(mu, sigma) per candidate, eq. 4.16's sum
        with P(Z_k) = 1/samples). The draws of move i come from ``default_rng([seed mod 2^63, 416, i])``,
        so a run is deterministic for a given seed and independent of the tie-break draws.
    samples : draws per candidate for ``evaluation="sampled"`` (integer >= 1).
    """

    E_bound: float = 12.0
    E_T: float = 2.0
    K_est: float = 5.0
    K_sd: float = 50.0
    max_iterations: int = 500
    seed: int = 0
    tie_break: str = "random"
    evaluation: str = "closed_form"
    samples: int = 1000

    def __post_init__(self):
        if not (math.isfinite(self.E_bound) and self.E_bound >= 0):
            raise InvalidArgumentError(f"E_bound must be a finite energy >= 0 W s; got {self.E_bound!r}")
        if not (math.isfinite(self.E_T) and self.E_T >= 0):
            raise InvalidArgumentError(f"E_T must be a finite energy >= 0 W s; got {self.E_T!r}")
        if not (math.isfinite(self.K_est) and self.K_est > 0):
            raise InvalidArgumentError(f"K_est must be > 0 (eq. 4.1); got {self.K_est!r}")
        if not (math.isfinite(self.K_sd) and self.K_sd >= 0):
            raise InvalidArgumentError(f"K_sd must be >= 0 1/m (eq. 4.13); got {self.K_sd!r}")
        if not (isinstance(self.max_iterations, (int, np.integer)) and self.max_iterations >= 0):
            raise InvalidArgumentError(f"max_iterations must be an integer >= 0; got {self.max_iterations!r}")
        if self.tie_break not in ("random", "first"):
            raise InvalidArgumentError(f"tie_break must be 'random' or 'first'; got {self.tie_break!r}")
        check_choice("evaluation", self.evaluation, EVALUATIONS)
        if not (
            isinstance(self.samples, (int, np.integer)) and not isinstance(self.samples, bool) and self.samples >= 1
        ):
            raise InvalidArgumentError(f"samples must be an integer >= 1 (eq. 4.16 draws); got {self.samples!r}")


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
    ties: list = field(default_factory=list)  # number of minimisers of eq. (4.17) at each search move

    @property
    def ended_at_best(self) -> bool:
        return self.final_pictures == self.best_explored_pictures


def validated_sigma(sigma, positions, label: str = "node") -> np.ndarray:
    """``sigma`` (one per row of ``positions``) as floats; ValueError naming the first invalid one.

    A noise level must be finite and >= 0 (8-bit grey levels); a field that returns NaN or a
    negative number is a bug in the field, not a very good spot.
    """
    P = np.atleast_2d(np.asarray(positions, float))
    s = np.asarray(sigma, float).reshape(-1)
    if s.size != len(P):
        raise InvalidArgumentError(f"the noise field returned {s.size} values for {len(P)} positions")
    bad = ~np.isfinite(s) | (s < 0)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise InvalidArgumentError(
            f"the noise field returned an invalid sigma {float(s[i])!r} at {label} {i} {P[i].tolist()} "
            f"({int(bad.sum())} {label}(s)); sigma must be finite and >= 0"
        )
    return s


def sigma_function(field):
    """The p -> sigma function of a NoiseField (``.sigma``) or a callable; TypeError otherwise."""
    fn = field.sigma if hasattr(field, "sigma") else field
    if not callable(fn):
        raise InvalidTypeError(f"field must be a NoiseField or a callable p -> sigma; got {type(field).__name__}")
    return fn


def field_sigma(field, positions, label: str = "node") -> np.ndarray:
    """sigma of a NoiseField (``.sigma``) or a callable p -> sigma at ``positions`` (n, 3), validated."""
    P = np.atleast_2d(np.asarray(positions, float))
    return validated_sigma(sigma_function(field)(P), P, label)


class FieldEnvironment:
    """Fast mode: N at a node from a NoiseField's sigma directly, N = max(1, ceil((sigma/sigma_target)^2)).

    ``field`` is a :class:`NoiseField` or anything with ``sigma(p)`` / a callable p -> sigma.
    """

    def __init__(self, nodes, field, sigma_target: float):
        if not (np.isfinite(sigma_target) and sigma_target > 0):
            raise InvalidArgumentError(f"sigma_target must be a finite number > 0; got {sigma_target!r}")
        self.nodes = np.asarray(nodes, float)
        self.sigma = field_sigma(field, self.nodes)
        self.sigma_target = float(sigma_target)
        self.N = np.array([_pictures_needed(s, sigma_target) for s in self.sigma], dtype=int)

    def pictures_needed(self, index: int) -> int:
        return int(self.N[index])


# -- eq. 4.1 --------------------------------------------------------------------------
def estimate_pictures(nodes, explored_idx, explored_N, K_est: float) -> np.ndarray:
    """Eq. (4.1): inverse-distance-weighted estimate N_tilde at every node (exact at explored ones)."""
    P = np.asarray(nodes, float)
    idx = np.asarray(explored_idx, int)
    if len(idx) == 0:
        raise InvalidArgumentError("eq. (4.1) needs at least one explored node")
    return idw_estimate(np.linalg.norm(P[:, None, :] - P[idx][None, :, :], axis=-1), explored_N, K_est)


def idw_estimate(distances, explored_N, K_est: float) -> np.ndarray:
    """Eq. (4.1) from the distances ED(P_x, P_i) (n, n_explored) of n nodes to the explored ones."""
    if not (np.isfinite(K_est) and K_est > 0):
        raise InvalidArgumentError(f"K_est must be > 0 (eq. 4.1); got {K_est!r}")
    D = np.asarray(distances, float)
    Ne = np.asarray(explored_N, float)
    if D.ndim != 2 or D.shape[1] != len(Ne) or len(Ne) == 0:
        raise InvalidArgumentError(f"distances must be (n, {len(Ne)}) for {len(Ne)} explored node(s); got {D.shape}")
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
        raise InvalidArgumentError("sigma must be >= 0")
    out = np.atleast_1d(np.minimum(mu, m).astype(float))
    mu, sigma, m = np.atleast_1d(mu), np.atleast_1d(sigma), np.atleast_1d(m)
    pos = sigma > 0
    a = (m[pos] - mu[pos]) / sigma[pos]
    # Phi(a) = ndtr(a), phi(a) = exp(-a^2/2)/sqrt(2 pi), 1 - Phi(a) = ndtr(-a): what scipy.stats.norm
    # evaluates, without its per-call argument checking (the search calls this once per move)
    out[pos] = mu[pos] * ndtr(a) - sigma[pos] * np.exp(-0.5 * a * a) / math.sqrt(2 * math.pi) + m[pos] * ndtr(-a)
    return out.reshape(shape) if shape else float(out[0])


def sampled_clipped_normal_mean(mu, sigma, m, samples: int, rng) -> np.ndarray:
    """Eq. (4.16) as a sum over draws: mean of min(Z_k, m), Z_k ~ N(mu, sigma^2), ``samples`` per entry.

    Each entry of ``mu`` gets its own ``samples`` standard-normal draws from ``rng`` (a
    ``numpy.random.Generator``), so the estimate's standard error is sd(min(Z, m)) / sqrt(samples).
    """
    mu, sigma, m = np.broadcast_arrays(np.asarray(mu, float), np.asarray(sigma, float), np.asarray(m, float))
    if np.any(sigma < 0):
        raise InvalidArgumentError("sigma must be >= 0")
    if not (isinstance(samples, (int, np.integer)) and samples >= 1):
        raise InvalidArgumentError(f"samples must be an integer >= 1; got {samples!r}")
    shape = mu.shape
    mu, sigma, m = (np.atleast_1d(x).reshape(-1) for x in (mu, sigma, m))
    Z = mu[:, None] + sigma[:, None] * rng.standard_normal((len(mu), int(samples)))  # eq. (4.15)
    out = np.minimum(Z, m[:, None]).mean(axis=1)  # eqs. (4.14), (4.16)
    return out.reshape(shape) if shape else float(out[0])


def modified_evaluation(
    nodes,
    candidates,
    explored_idx,
    explored_N,
    N_exp_min,
    K_est,
    K_sd,
    *,
    distances=None,
    evaluation: str = "closed_form",
    samples: int = 1000,
    rng=None,
) -> np.ndarray:
    """N_hat (eq. 4.16) at ``candidates``: clipped expectation with mu = eq. 4.1, sigma = K_sd ED_min (4.13).

    ``distances`` optionally gives ED(candidate, explored) (n_candidates, n_explored) precomputed.
    ``evaluation="sampled"`` replaces the closed form by :func:`sampled_clipped_normal_mean` with
    ``samples`` draws from ``rng`` (default ``default_rng(0)``).
    """
    P = np.asarray(nodes, float)
    cand = np.asarray(candidates, int)
    if distances is None:
        distances = np.linalg.norm(P[cand][:, None, :] - P[np.asarray(explored_idx, int)][None], axis=-1)
    D = np.asarray(distances, float)
    mu = idw_estimate(D, explored_N, K_est)
    check_choice("evaluation", evaluation, EVALUATIONS)
    if evaluation == "sampled":
        rng = np.random.default_rng(0) if rng is None else rng
        return sampled_clipped_normal_mean(mu, K_sd * D.min(axis=1), N_exp_min, samples, rng)
    return clipped_normal_mean(mu, K_sd * D.min(axis=1), N_exp_min)


# -- eqs. 4.5-4.10 ------------------------------------------------------------------
def feasible_set(E_from_current, E_bound: float) -> np.ndarray:
    """Eq. (4.5): mask of nodes with E(P_c, P) <= E_bound."""
    return np.asarray(E_from_current) <= E_bound


def explorable_set(E_from_current, E_to_best, E_bound: float, E_T: float) -> np.ndarray:
    """Eqs. (4.6)/(4.9): feasible if E_bound > E_T, else E(P_c, P) + E(P, P_exp_min) <= E_bound."""
    if E_bound < 0:
        raise InvalidArgumentError(f"E_bound must be >= 0 W s; got {E_bound!r}")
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
        raise InvalidArgumentError(f"need at least 4 nodes for the initial set; got {len(P)}")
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
        raise InvalidArgumentError("no boundary node pair is perpendicular to the first one within the tolerance")
    k, l = np.unravel_index(np.argmax(np.where(ok, D, -1)), D.shape)
    return [int(bidx[i]), int(bidx[j]), int(bidx[k]), int(bidx[l])]


# -- the search ---------------------------------------------------------------------
@dataclass
class SearchState:
    """The mutable part of a search (small, so a Drake context can hold and clone it).

    ``phase`` is "initial" (visiting the four initial nodes), "search" (eqs. 4.5-4.18),
    "return" (the final move to the best explored node) or "done". ``pending`` is the move
    :meth:`CameraSearch.decide` chose and :meth:`CameraSearch.arrive` completes: (node, guarded).
    """

    current: int
    budget: float
    explored: dict
    phase: str
    initial_left: list
    rng: np.random.Generator
    result: SearchResult
    pending: tuple | None = None


class CameraSearch:
    """The section 4.2 search as a step-by-step decision process.

    The static data (nodes, energy matrix, configuration) live here; the evolving state lives
    in a :class:`SearchState`, so the same object drives the pure loop (:func:`run_search`) and
    the Drake LeafSystem (:class:`vsdrake.systems.search.CameraSearchDriver`), which keeps the
    state in its context. Protocol::

        state = search.begin(N_start)                    # picture at the start node
        while (node := search.decide(state)) is not None:
            ...move the camera to ``node``...
            search.arrive(state, N if search.needs_picture(state, node) else None)
        result = search.result(state)

    Parameters
    ----------
    nodes : (m, 3) node positions (m).
    energy : (m, m) E[i, j] = E(P_i, P_j) in W s (>= 0, zero diagonal).
    config : SearchConfig.
    start : index of the node the camera starts at.
    initial : the four initial node indices (default :func:`initial_nodes`).
    distances : (m, m) ED(P_i, P_j) of eq. (4.4), if already computed (sweeps reuse it).
    """

    def __init__(self, nodes, energy, config: SearchConfig, *, start: int = 0, initial=None, distances=None):
        P = np.asarray(nodes, float)
        E = np.asarray(energy, float)
        m = len(P)
        if P.ndim != 2 or P.shape[1] != 3 or m == 0:
            raise InvalidArgumentError(f"nodes must be a non-empty (m, 3) array of positions; got shape {P.shape}")
        if E.shape != (m, m) or not np.all(np.isfinite(E)) or np.any(E < 0):
            raise InvalidArgumentError(f"energy must be a finite non-negative ({m}, {m}) matrix")
        if not isinstance(config, SearchConfig):
            raise InvalidTypeError(f"config must be a SearchConfig; got {type(config).__name__}")
        if int(start) != start or not 0 <= start < m:
            raise InvalidArgumentError(f"start must index a node (0..{m - 1}); got {start}")
        self.nodes, self.energy, self.config, self.start = P, E, config, int(start)
        if distances is None:
            distances = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=-1)  # eq. (4.4), once
        self._distances = np.asarray(distances, float)
        if self._distances.shape != (m, m):
            raise InvalidArgumentError(f"distances must be ({m}, {m}); got {self._distances.shape}")
        self.initial = [int(i) for i in (initial_nodes(P) if initial is None else initial)]
        bad = [i for i in self.initial if not 0 <= i < m]
        if bad:
            raise InvalidArgumentError(f"initial nodes must index nodes (0..{m - 1}); got {bad}")

    # -- helpers -----------------------------------------------------------------
    def _best(self, st: SearchState):
        """(explored indices, their N, exp_min of eq. 4.8) for the current node and budget."""
        idx = np.fromiter(st.explored.keys(), int)
        Ne = np.fromiter(st.explored.values(), float)
        return idx, Ne, exp_min_node(self.energy[st.current], st.budget, idx, Ne)

    @staticmethod
    def _check_pictures(N, node) -> int:
        if N is None or isinstance(N, bool) or not np.isfinite(N) or int(N) != N or N < 1:
            raise InvalidArgumentError(f"the number of pictures at node {node} must be an integer >= 1; got {N!r}")
        return int(N)

    # -- protocol ----------------------------------------------------------------
    def begin(self, N_start) -> SearchState:
        """The state after the free picture at the start node (section 4.2.1's convention)."""
        cur = self.start
        N0 = self._check_pictures(N_start, cur)
        budget = float(self.config.E_bound)
        res = SearchResult(
            path=[cur],
            pictures=[N0],
            energy_step=[0.0],
            energy_remaining=[budget],
            return_energy=[0.0],
            guarded=[budget <= self.config.E_T],
            explored={cur: N0},
            final_node=cur,
            final_pictures=N0,
            best_explored_node=cur,
            best_explored_pictures=N0,
            iterations=0,
            energy_used=0.0,
            energy_bound=budget,
            initial=list(self.initial),
        )
        return SearchState(
            current=cur,
            budget=budget,
            explored=res.explored,
            phase="initial",
            initial_left=list(self.initial),
            rng=np.random.default_rng(self.config.seed),
            result=res,
        )

    def needs_picture(self, state: SearchState, node: int) -> bool:
        """True if ``node`` is unexplored, i.e. :meth:`arrive` needs its N."""
        return int(node) not in state.explored

    def decide(self, state: SearchState):
        """The next node to move to (eqs. 4.5-4.18), or None when the search is over."""
        if state.pending is not None:
            raise RuntimeError(f"the move to node {state.pending[0]} has not been completed (call arrive)")
        cfg, E = self.config, self.energy
        if state.phase == "initial":
            while state.initial_left:
                node = state.initial_left.pop(0)
                if node in state.explored:
                    continue
                _, _, best = self._best(state)
                ok = explorable_set(E[state.current], E[:, best], state.budget, cfg.E_T)
                if ok[node]:
                    state.pending = (node, state.budget <= cfg.E_T)
                    return node
                state.result.skipped_initial.append(int(node))
            state.phase = "search"
        if state.phase == "search":
            if state.result.iterations < cfg.max_iterations:
                idx, Ne, best = self._best(state)
                unexplored = np.ones(len(self.nodes), bool)
                unexplored[idx] = False
                ok = explorable_set(E[state.current], E[:, best], state.budget, cfg.E_T) & unexplored
                cand = np.nonzero(ok)[0]
                if len(cand):
                    Nhat = modified_evaluation(
                        self.nodes,
                        cand,
                        idx,
                        Ne,
                        state.explored[best],
                        cfg.K_est,
                        cfg.K_sd,
                        distances=self._distances[np.ix_(cand, idx)],
                        evaluation=cfg.evaluation,
                        samples=cfg.samples,
                        rng=np.random.default_rng([int(cfg.seed) % 2**63, 416, state.result.iterations])
                        if cfg.evaluation == "sampled"
                        else None,
                    )
                    ties = np.nonzero(Nhat <= Nhat.min() + 1e-12)[0]  # eq. 4.17; the seed breaks exact ties
                    state.result.ties.append(len(ties))
                    if len(ties) > 1 and cfg.tie_break == "random":
                        pick = ties[state.rng.integers(len(ties))]
                    else:  # one minimiser, or "first": cand is sorted, so ties[0] is the lowest index
                        pick = ties[0]
                    state.result.iterations += 1
                    state.pending = (int(cand[pick]), state.budget <= cfg.E_T)
                    return state.pending[0]
            state.phase = "return"
        if state.phase == "return":
            state.phase = "done"
            _, _, best = self._best(state)
            if best != state.current and E[state.current, best] <= state.budget:
                state.pending = (int(best), True)
                return int(best)
        return None

    def arrive(self, state: SearchState, N=None) -> None:
        """Complete the pending move; ``N`` is the picture count there if the node is unexplored."""
        if state.pending is None:
            raise RuntimeError("no move is pending (call decide first)")
        node, guarded = state.pending
        if node not in state.explored:
            state.explored[node] = self._check_pictures(N, node)
        step = float(self.energy[state.current, node])
        state.budget -= step
        state.current = node
        state.pending = None
        _, _, best = self._best(state)
        res = state.result
        res.path.append(node)
        res.pictures.append(state.explored[node])
        res.energy_step.append(step)
        res.energy_remaining.append(state.budget)
        res.return_energy.append(float(self.energy[node, best]))
        res.guarded.append(bool(guarded))

    def result(self, state: SearchState) -> SearchResult:
        """The :class:`SearchResult` so far (final fields filled in from the current node)."""
        res = state.result
        res.final_node = state.current
        res.final_pictures = state.explored[state.current]
        b = min(state.explored, key=lambda k: (state.explored[k], k))
        res.best_explored_node, res.best_explored_pictures = int(b), int(state.explored[b])
        res.energy_used = float(self.config.E_bound - state.budget)
        return res


def run_search(
    nodes, energy, environment, config: SearchConfig, *, start: int = 0, initial=None, distances=None
) -> SearchResult:
    """Run the section 4.2 search to the end (the library loop around :class:`CameraSearch`).

    Parameters
    ----------
    nodes : (m, 3) node positions (m).
    energy : (m, m) E[i, j] = E(P_i, P_j) in W s (>= 0, zero diagonal).
    environment : object with ``pictures_needed(index) -> int``.
    config : SearchConfig.
    start : index of the node the camera starts at.
    initial : the four initial node indices (default :func:`initial_nodes`).
    distances : (m, m) node distances (eq. 4.4), if already computed.
    """
    search = CameraSearch(nodes, energy, config, start=start, initial=initial, distances=distances)
    state = search.begin(environment.pictures_needed(search.start))
    while (node := search.decide(state)) is not None:
        search.arrive(state, environment.pictures_needed(node) if search.needs_picture(state, node) else None)
    return search.result(state)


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
    return NoiseField(
        base_sigma=base_sigma,
        wells=(NoiseWell(tuple(local), 0.45 * base_sigma, w), NoiseWell(tuple(glob), 0.75 * base_sigma, w)),
        min_sigma=0.5,
    )


def random_field(nodes, seed: int, *, base_sigma: float = 12.0, n_wells: int = 3) -> NoiseField:
    """A seeded random field: ``n_wells`` Gaussian wells at random nodes with random depths and widths."""
    rng = np.random.default_rng(seed)
    P = np.asarray(nodes, float)
    ext = float(np.linalg.norm(P.max(0) - P.min(0)))
    wells = tuple(
        NoiseWell(
            tuple(P[rng.integers(len(P))]),
            float(rng.uniform(0.2, 0.8) * base_sigma),
            float(rng.uniform(0.08, 0.2) * ext),
        )
        for _ in range(n_wells)
    )
    return NoiseField(base_sigma=base_sigma, wells=wells, min_sigma=0.5)


def two_minima_field(nodes, seed: int, *, base_sigma: float = 12.0, max_tries: int = 100) -> NoiseField:
    """A seeded version of section 4.4's setting: exactly two minima over the lattice, one global.

    The global well (depth U(0.65, 0.8) base) and the local one (U(0.35, 0.55) base) sit at random
    nodes at least 0.6 x (the largest distance from the global one) apart, each of width
    U(0.12, 0.18) x extent. A draw whose sigma over ``nodes`` does not have exactly two lattice
    minima (:func:`lattice_local_minima`; the wells merged, or the local one sat on the boundary
    slope of the other) is redrawn from the same generator.
    """
    rng = np.random.default_rng(seed)
    P = np.asarray(nodes, float)
    ext = float(np.linalg.norm(P.max(0) - P.min(0)))
    for _ in range(max_tries):
        g = P[rng.integers(len(P))]
        d = np.linalg.norm(P - g, axis=1)
        far = np.nonzero(d >= 0.6 * d.max())[0]
        loc = P[far[rng.integers(len(far))]]
        wells = (
            NoiseWell(tuple(g), float(rng.uniform(0.65, 0.8) * base_sigma), float(rng.uniform(0.12, 0.18) * ext)),
            NoiseWell(tuple(loc), float(rng.uniform(0.35, 0.55) * base_sigma), float(rng.uniform(0.12, 0.18) * ext)),
        )
        field = NoiseField(base_sigma=base_sigma, wells=wells, min_sigma=0.5)
        if len(lattice_local_minima(P, field.sigma(P))) == 2:
            return field
    raise InvalidArgumentError(
        f"no two-minima field found in {max_tries} draws for these {len(P)} nodes"
    )  # pragma: no cover


def lattice_local_minima(nodes, values, resolution: float | None = None) -> np.ndarray:
    """Indices of strict-or-plateau local minima of ``values`` over the lattice's 26-neighbourhood.

    A node is a local minimum if no lattice neighbour (|di|, |dj|, |dk| <= 1) has a smaller value;
    a plateau of equal values counts once (its lowest index). Isolated nodes (no neighbour, e.g.
    the lone tip node (1.67, 0, 1.35) of the 25 mm space) are not counted.
    """
    P = np.asarray(nodes, float)
    v = np.asarray(values, float)
    if resolution is None:
        D = np.linalg.norm(P[:, None] - P[None], axis=-1)
        np.fill_diagonal(D, np.inf)
        resolution = float(D.min())
    K = np.round(P / resolution).astype(int)
    index = {tuple(k): i for i, k in enumerate(K.tolist())}
    steps = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)]
    minima = []
    for i, k in enumerate(K):
        nb = [index.get((k[0] + a, k[1] + b, k[2] + c)) for a, b, c in steps]
        nb = [j for j in nb if j is not None]
        if nb and all(v[j] > v[i] or (v[j] == v[i] and j > i) for j in nb):
            minima.append(i)
    return np.array(minima, int)
