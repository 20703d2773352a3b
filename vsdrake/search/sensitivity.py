"""How far section 4.4's conclusions hold: the energy calibration, the cost model and the field family.

Section 4.4 states E_bound = 12 W s, but not which tau_delay its energies assumed; vsdrake
calibrates the closed-form energy to one row of Table 4.1 (docs/errata.md E7). This module
measures what that choice, and costs the dissertation leaves out, do to the comparison of the
search with its baselines, as success rates over seeded fields with 95 % confidence intervals.

Cost model (:class:`CostModel`, every figure on the calibrated W s scale of section 4.4):

* ``per_move`` (W s): a fixed cost of every move between two distinct nodes (brake release,
  acceleration overhead);
* ``holding`` (W): the power of holding the arm against gravity, charged over the move's duration
  (Table 4.1's settling time t_s of the calibration row: the loop is linear, so every move lasts the
  same) and over ``picture_time`` at the node reached. Holding power varies with the pose; the
  profile ``hold_profile`` (one weight per node, mean 1) gives its shape (the script takes it from
  Drake's gravity torques, P = sum_k R i_g,k^2);
* ``picture`` (W s): the energy of the one picture taken at each node reached (section 4.2.1, step
  3). One picture per arrival makes it enter exactly like ``per_move``; it is kept as its own axis so
  that the table says so.

The augmented energy is E'[i, j] = E[i, j] + per_move + picture + holding (t_s (w_i + w_j)/2 +
picture_time w_j) for i != j, E'[i, i] = 0; the search and every baseline budget with the same E'.

Outcome of one run: success = ended at the global minimum (Fig. 4.16's "global"). A cell reports, per
method, the number of successes over the fields with a Wilson 95 % interval, and for each baseline
the paired difference search - baseline with Newcombe's hybrid-score interval for paired proportions
(method 10 of Newcombe 1998) and McNemar's exact p-value.

The tau_delay rule of section 4.2.4 (:func:`replay_with_true_energy`): the search budgets with an
estimate at tau_est; the arm spends the energy of the true tau_true. A move the true budget cannot
pay for is not made; the camera stays where it ran out.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri
from scipy.stats import binom

from vsdrake.errors import InvalidArgumentError
from vsdrake.search.algorithm import SearchConfig, SearchResult
from vsdrake.search.analysis import Trials
from vsdrake.search.energy import TABLE_4_1

__all__ = [
    "CostModel",
    "Cell",
    "METHODS",
    "augmented_energy",
    "wilson_interval",
    "paired_difference",
    "run_cell",
    "replay_with_true_energy",
    "tau_delay_rule",
    "cell_row",
]

#: Methods a cell can compare (the search and the bounded baselines of :mod:`vsdrake.search.baselines`).
METHODS = ("search", "cheapest_first", "greedy_nearest_best", "gp_lcb")


@dataclass(frozen=True)
class CostModel:
    """Costs the dissertation's E(P_a, P_b) leaves out (module docstring); all >= 0."""

    per_move: float = 0.0  # W s per move
    holding: float = 0.0  # W (mean over the nodes)
    picture: float = 0.0  # W s per picture (one per arrival)
    picture_time: float = 0.0  # s of holding per picture

    def __post_init__(self):
        for name in ("per_move", "holding", "picture", "picture_time"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InvalidArgumentError(f"{name} must be a finite number >= 0; got {v!r}")


@dataclass(frozen=True)
class Cell:
    """One cell of the study: the calibration row, the costs and the field family."""

    tau_delay: float = 0.0
    costs: CostModel = CostModel()
    field: str = "two_minima"

    def __post_init__(self):
        if float(self.tau_delay) not in TABLE_4_1:
            raise InvalidArgumentError(
                f"Table 4.1 has no row for tau_delay = {self.tau_delay!r}; rows: {sorted(TABLE_4_1)}"
            )

    @property
    def move_time(self) -> float:
        """Table 4.1's settling time t_s (s) of the calibration row."""
        return TABLE_4_1[float(self.tau_delay)][1]

    @property
    def label(self) -> str:
        c = self.costs
        parts = [f"τ_d = {self.tau_delay:g}"]
        if c.per_move:
            parts.append(f"move {c.per_move:g} W s")
        if c.holding:
            parts.append(f"hold {c.holding:g} W")
        if c.picture:
            parts.append(f"picture {c.picture:g} W s")
        if c.picture_time:
            parts.append(f"picture time {c.picture_time:g} s")
        parts.append(self.field)
        return ", ".join(parts)


def augmented_energy(energy, costs: CostModel, *, move_time: float = 0.0, hold_profile=None) -> np.ndarray:
    """E' = E + the costs of :class:`CostModel` on every move i -> j, i != j (module docstring).

    ``hold_profile`` : (m,) holding-power weights, mean 1 (default: uniform).
    """
    E = np.asarray(energy, float)
    m = len(E)
    if E.shape != (m, m):
        raise InvalidArgumentError(f"energy must be a square matrix; got {E.shape}")
    if not (math.isfinite(move_time) and move_time >= 0):
        raise InvalidArgumentError(f"move_time must be a finite number >= 0 s; got {move_time!r}")
    w = np.ones(m) if hold_profile is None else np.asarray(hold_profile, float)
    if w.shape != (m,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InvalidArgumentError(f"hold_profile must be {m} finite weights >= 0")
    extra = (
        costs.per_move
        + costs.picture
        + costs.holding * (move_time * 0.5 * (w[:, None] + w[None, :]) + costs.picture_time * w[None, :])
    )
    out = E + extra
    np.fill_diagonal(out, 0.0)
    return out


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n."""
    if not (0 <= k <= n and n >= 1):
        raise InvalidArgumentError(f"need 0 <= k <= n, n >= 1; got k = {k}, n = {n}")
    z = float(ndtri(0.5 + confidence / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(centre - half, 0.0), min(centre + half, 1.0)


def paired_difference(a, b, confidence: float = 0.95) -> dict:
    """p_a - p_b for paired successes ``a``, ``b`` (bool arrays over the same fields).

    Interval: Newcombe's hybrid score method for paired proportions (Wilson limits of each margin
    combined with the phi correlation of the pairs). ``p_mcnemar``: exact two-sided McNemar test on
    the discordant pairs (1 if there are none).
    """
    a = np.asarray(a, bool)
    b = np.asarray(b, bool)
    if a.shape != b.shape or a.ndim != 1 or len(a) == 0:
        raise InvalidArgumentError("a and b must be equal-length non-empty 1-d arrays of outcomes")
    n = len(a)
    n11 = int(np.sum(a & b))
    n10 = int(np.sum(a & ~b))
    n01 = int(np.sum(~a & b))
    n00 = n - n11 - n10 - n01
    p1, p2 = (n11 + n10) / n, (n11 + n01) / n
    l1, u1 = wilson_interval(n11 + n10, n, confidence)
    l2, u2 = wilson_interval(n11 + n01, n, confidence)
    den = (n11 + n10) * (n01 + n00) * (n11 + n01) * (n10 + n00)
    phi = (n11 * n00 - n10 * n01) / math.sqrt(den) if den > 0 else 0.0
    d = p1 - p2
    lo = d - math.sqrt(max((p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2, 0.0))
    hi = d + math.sqrt(max((u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2, 0.0))
    disc = n10 + n01
    p = min(1.0, 2.0 * float(binom.cdf(min(n10, n01), disc, 0.5))) if disc else 1.0  # exact McNemar
    return {
        "difference": d,
        "ci": (max(lo, -1.0), min(hi, 1.0)),
        "a_only": n10,
        "b_only": n01,
        "p_mcnemar": p,
    }


def _successes(trials: Trials, results) -> np.ndarray:
    return np.array([r.final_pictures == t.global_N for r, t in zip(results, trials.trials)], bool)


def run_cell(
    trials: Trials,
    energy,
    *,
    config: SearchConfig = SearchConfig(),
    methods=("search", "cheapest_first", "greedy_nearest_best"),
) -> dict:
    """Outcomes of every method on every field of ``trials`` with the energy matrix ``energy``.

    Returns {method: bool array of successes (one per field, in the order of ``trials.seeds``)}.
    The baselines get ``config.E_bound``.
    """
    bad = [m for m in methods if m not in METHODS]
    if bad or "search" not in methods:
        raise InvalidArgumentError(f"methods must include 'search' and be among {list(METHODS)}; got {list(methods)}")
    t = copy.copy(trials)
    t.energy = np.asarray(energy, float)
    out = {"search": _successes(t, t.run(config))}
    for name in methods:
        if name != "search":
            out[name] = _successes(t, t.run_baseline(name, config.E_bound))
    return out


def cell_row(outcomes: dict, confidence: float = 0.95) -> dict:
    """Rates with Wilson intervals, and the paired difference search - each baseline."""
    s = outcomes["search"]
    n = len(s)
    row = {"n": n, "methods": {}, "paired": {}}
    for name, x in outcomes.items():
        k = int(np.sum(x))
        row["methods"][name] = {"successes": k, "rate": k / n, "ci": wilson_interval(k, n, confidence)}
    for name, x in outcomes.items():
        if name != "search":
            row["paired"][name] = paired_difference(s, x, confidence)
    return row


def replay_with_true_energy(result: SearchResult, true_energy, E_bound: float) -> dict:
    """The path of ``result`` (planned with estimated energies) paid with ``true_energy``.

    The camera makes the planned moves while the true energy left covers the next one; then it
    stops. Returns the node it stops at, its N, the best N among the nodes it reached, whether it
    ended at that best node, the number of nodes it reached and the true energy spent (W s).
    """
    E = np.asarray(true_energy, float)
    left = float(E_bound)
    path = [int(result.path[0])]
    for nxt in result.path[1:]:
        step = float(E[path[-1], nxt])
        if step > left + 1e-12:
            break
        left -= step
        path.append(int(nxt))
    N = {n: result.explored[n] for n in path}
    final = path[-1]
    best = min(N.values())
    return {
        "final_node": final,
        "final_pictures": int(N[final]),
        "best_reached_pictures": int(best),
        "ended_at_best": bool(N[final] == best),
        "completed": len(path) == len(result.path),
        "nodes_reached": len(set(path)),
        "energy_spent": float(E_bound) - left,
        "path": path,
    }


def tau_delay_rule(trials: Trials, energy_by_tau: dict, tau_true: float, tau_estimates, config: SearchConfig) -> list:
    """Section 4.2.4's rule measured: one row per tau_est (search planned with E(tau_est), paid at tau_true).

    Row: tau_est, mean nodes explored in the plan, mean nodes reached, mean spread (the largest distance of a reached node from the
    start, m), the fraction of runs that completed their planned path, that ended at the best node
    they reached, and that ended at the global minimum.
    """
    if tau_true not in energy_by_tau:
        raise InvalidArgumentError(
            f"energy_by_tau has no matrix for tau_true = {tau_true}; has {sorted(energy_by_tau)}"
        )
    E_true = np.asarray(energy_by_tau[tau_true], float)
    rows = []
    for te in tau_estimates:
        t = copy.copy(trials)
        t.energy = np.asarray(energy_by_tau[te], float)
        results = t.run(config)
        rep = [replay_with_true_energy(r, E_true, config.E_bound) for r in results]
        spread = [float(np.linalg.norm(t.nodes[x["path"]] - t.nodes[x["path"][0]], axis=1).max()) for x in rep]
        rows.append(
            {
                "tau_est": float(te),
                "nodes_planned": float(np.mean([len(r.explored) for r in results])),
                "nodes_reached": float(np.mean([x["nodes_reached"] for x in rep])),
                "spread_m": float(np.mean(spread)),
                "ended_at_best": float(np.mean([x["ended_at_best"] for x in rep])),
                "completed": float(np.mean([x["completed"] for x in rep])),
                "global": float(np.mean([x["final_pictures"] == tr.global_N for x, tr in zip(rep, t.trials)])),
            }
        )
    return rows
