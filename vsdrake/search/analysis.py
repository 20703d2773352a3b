"""Section 4.4 reproduced as numbers: Fig. 4.16's E_T regimes, Tables 4.2-4.3, baselines side by side.

The dissertation reports one run per setting (one field, one start). Here every cell is a success
rate over seeded trials (:class:`Trials`): either seeded two-minima fields with the central start
(``field="two_minima"``, the default: section 4.4's "two minimums, only one is the global"), seeded
three-well fields (``"random"``), or the fixed two-minima field with seeded random start nodes
(``field="dissertation"``).

Outcome of one run, in Fig. 4.16's terms (:func:`regime`):

* ``"global"``: ended at the global minimum (N = min over all nodes);
* ``"aggressive"``: explored the global minimum but ended elsewhere (could not return);
* ``"conservative"``: never explored the global minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.search.algorithm import (
    FieldEnvironment,
    SearchConfig,
    SearchResult,
    avg_dis_new,
    initial_nodes,
    run_search,
)
from vsdrake.search.baselines import brute_force, cheapest_first, gp_lcb, greedy_nearest_best
from vsdrake.search.problem import central_node, make_field

__all__ = [
    "TABLE_4_2",
    "TABLE_4_3",
    "FIG_4_16_REGIMES",
    "SENSITIVITY_VALUES",
    "Trials",
    "regime",
    "summarize",
    "energy_threshold_table",
    "sensitivity_table",
    "baseline_table",
]

#: Table 4.2 as printed: K_est -> (iterations, Avg_Dis_new m, reached the global minimum); K_sd = 50.
TABLE_4_2 = {
    90: (93, 0.059, False),
    70: (83, 0.066, False),
    50: (67, 0.073, True),
    30: (46, 0.085, True),
    10: (38, 0.097, True),
    5: (47, 0.102, True),
    1: (20, 0.131, False),
}
#: Table 4.3 as printed: K_sd (1/m) -> (iterations, Avg_Dis_new m, reached); K_est = 5.
TABLE_4_3 = {
    90: (36, 0.086, False),
    70: (62, 0.079, True),
    50: (67, 0.073, True),
    30: (84, 0.066, True),
    10: (127, 0.060, True),
    5: (176, 0.046, True),
    1: (264, 0.037, False),
}
#: Fig. 4.16 (E_bound = 12 W s, K_est = 5, K_sd = 50): E_T ranges (W s) of the three regimes.
FIG_4_16_REGIMES = {"aggressive": (0.0, 0.5), "global": (0.5, 3.0), "conservative": (3.0, 12.0)}
#: The K values of Tables 4.2-4.3.
SENSITIVITY_VALUES = (90, 70, 50, 30, 10, 5, 1)


def regime(result: SearchResult, global_N: int) -> str:
    """Fig. 4.16's outcome of one run: "global", "aggressive" or "conservative" (module docstring)."""
    if result.final_pictures == global_N:
        return "global"
    return "aggressive" if result.best_explored_pictures == global_N else "conservative"


@dataclass
class Trial:
    seed: int
    start: int
    environment: FieldEnvironment

    @property
    def global_N(self) -> int:
        return int(self.environment.N.min())


class Trials:
    """Seeded trials on one node set and energy matrix (initial nodes and distances computed once).

    Parameters
    ----------
    nodes, energy : the operational space's nodes (m, 3) and E (m, m) in W s.
    seeds : iterable of int, >= 1 of them.
    field : "two_minima" | "random" (one seeded field per seed, start = ``start``) or
        "dissertation" (the fixed field; seed s draws the start node uniformly with
        ``default_rng(s)``; seed 0 keeps the central start).
    sigma_target : float
    start : int, optional
        Start node of the seeded-field trials (default: the central node).
    """

    def __init__(
        self,
        nodes,
        energy,
        seeds=range(20),
        *,
        field: str = "two_minima",
        sigma_target: float = 1.0,
        start: int | None = None,
    ):
        self.nodes = np.asarray(nodes, float)
        self.energy = np.asarray(energy, float)
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise InvalidArgumentError("Trials needs at least one seed")
        self.field = field
        self.initial = initial_nodes(self.nodes)
        self.distances = np.linalg.norm(self.nodes[:, None] - self.nodes[None], axis=-1)
        c = central_node(self.nodes) if start is None else int(start)
        self.trials = []
        for s in self.seeds:
            if field == "dissertation":
                st = c if s == 0 else int(np.random.default_rng(s).integers(len(self.nodes)))
                env = (
                    FieldEnvironment(self.nodes, make_field("dissertation", self.nodes), sigma_target)
                    if not self.trials
                    else self.trials[0].environment
                )
            else:
                st = c
                env = FieldEnvironment(self.nodes, make_field(field, self.nodes, s), sigma_target)
            self.trials.append(Trial(s, st, env))

    def run(self, config: SearchConfig) -> list[SearchResult]:
        """The search on every trial (config.seed replaced by the trial's seed)."""
        from dataclasses import replace

        return [
            run_search(
                self.nodes,
                self.energy,
                t.environment,
                replace(config, seed=t.seed),
                start=t.start,
                initial=self.initial,
                distances=self.distances,
            )
            for t in self.trials
        ]

    def run_baseline(self, name: str, E_bound: float, **kw) -> list[SearchResult]:
        """A baseline of :mod:`vsdrake.search.baselines` on every trial."""
        out = []
        for t in self.trials:
            if name == "brute_force":
                out.append(brute_force(self.energy, t.environment, start=t.start, E_bound=E_bound))
            elif name == "cheapest_first":
                out.append(cheapest_first(self.energy, t.environment, start=t.start, E_bound=E_bound, **kw))
            elif name == "greedy_nearest_best":
                out.append(
                    greedy_nearest_best(self.nodes, self.energy, t.environment, start=t.start, E_bound=E_bound, **kw)
                )
            elif name == "gp_lcb":
                out.append(gp_lcb(self.nodes, self.energy, t.environment, start=t.start, E_bound=E_bound, **kw))
            else:
                raise InvalidArgumentError(
                    "baseline must be one of ['brute_force', 'cheapest_first', 'gp_lcb', "
                    f"'greedy_nearest_best']; got {name!r}"
                )
        return out


def summarize(trials: Trials, results) -> dict:
    """Success rate, regime fractions and means over the trials (energies W s, distances m)."""
    res = list(results)
    g = np.array([t.global_N for t in trials.trials])
    reg = [regime(r, gn) for r, gn in zip(res, g)]
    final = np.array([r.final_pictures for r in res], float)
    return {
        "n": len(res),
        "success_rate": float(np.mean([x == "global" for x in reg])),
        "aggressive_rate": float(np.mean([x == "aggressive" for x in reg])),
        "conservative_rate": float(np.mean([x == "conservative" for x in reg])),
        "iterations": float(np.mean([r.iterations for r in res])),
        "nodes_explored": float(np.mean([len(r.explored) for r in res])),
        "moves": float(np.mean([len(r.path) - 1 for r in res])),
        "avg_dis_new_m": float(np.mean([avg_dis_new(trials.nodes, r) for r in res])),
        "energy_used_ws": float(np.mean([r.energy_used for r in res])),
        "final_pictures": float(final.mean()),
        "final_over_global": float(np.mean(final / g)),
        "within_bound": bool(all(r.energy_used <= r.energy_bound + 1e-9 for r in res)),
    }


def energy_threshold_table(
    trials: Trials,
    thresholds=(0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 6.0, 12.0),
    *,
    E_bound: float = 12.0,
    K_est: float = 5.0,
    K_sd: float = 50.0,
    **config,
) -> list[dict]:
    """Fig. 4.16: one row per E_T with :func:`summarize`'s numbers (``E_T`` added)."""
    return [
        {
            "E_T": float(et),
            **summarize(
                trials, trials.run(SearchConfig(E_bound=E_bound, E_T=float(et), K_est=K_est, K_sd=K_sd, **config))
            ),
        }
        for et in thresholds
    ]


def sensitivity_table(
    trials: Trials,
    parameter: str,
    values=SENSITIVITY_VALUES,
    *,
    E_bound: float = 20.0,
    E_T: float = 2.0,
    K_est: float = 5.0,
    K_sd: float = 50.0,
    **config,
) -> list[dict]:
    """Table 4.2 (``parameter="K_est"``, K_sd fixed) or 4.3 (``"K_sd"``, K_est fixed): one row per value.

    Defaults are section 4.4's: E_bound = 20 W s, E_T = 2 W s, K_est = 5, K_sd = 50 1/m.
    """
    if parameter not in ("K_est", "K_sd"):
        raise InvalidArgumentError(f"parameter must be 'K_est' or 'K_sd'; got {parameter!r}")
    rows = []
    for v in values:
        kw = {"K_est": K_est, "K_sd": K_sd, parameter: float(v)}
        rows.append(
            {
                parameter: float(v),
                **summarize(trials, trials.run(SearchConfig(E_bound=E_bound, E_T=E_T, **kw, **config))),
            }
        )
    return rows


def baseline_table(
    trials: Trials,
    *,
    E_bound: float = 12.0,
    E_T: float = 2.0,
    K_est: float = 5.0,
    K_sd: float = 50.0,
    baselines=("brute_force", "cheapest_first", "greedy_nearest_best", "gp_lcb"),
    **config,
) -> dict:
    """The search and the baselines on the same trials: {method: :func:`summarize` row}.

    Brute force is unbounded (it reports what visiting every node costs); the others get E_bound.
    """
    out = {
        "search": summarize(
            trials, trials.run(SearchConfig(E_bound=E_bound, E_T=E_T, K_est=K_est, K_sd=K_sd, **config))
        )
    }
    for name in baselines:
        out[name] = summarize(trials, trials.run_baseline(name, np.inf if name == "brute_force" else E_bound))
    return out
