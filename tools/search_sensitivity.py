#!/usr/bin/env python
"""Chapter 4's sensitivity study (issue 16): writes docs/search_sensitivity.md and .json.

1. The search against the bounded baselines, per cell: the Table 4.1 row the energy is calibrated
   to, per-move / holding / picture costs (:class:`vsdrake.search.sensitivity.CostModel`) and the
   field family; 100 seeded fields per cell, Wilson 95 % intervals, paired differences.
2. Section 4.2.4's tau_delay rule: planned with E(tau_est), paid with E(tau_true).
3. Tables 4.2-4.3 under both evaluations of eq. 4.16 (closed form and sampled).

The 25 mm grid (401 nodes), the central start, section 4.4's K_est = 5, K_sd = 50; E_bound = 12 W s,
E_T = 2 W s for parts 1-2 (Fig. 4.16 / S-A8), E_bound = 20 W s for part 3 (section 4.4's tables).
The tests (tests/search/test_sensitivity.py) re-run a few cells on their first seeds and compare
with the per-seed outcomes recorded in the JSON.

Usage::

    python tools/search_sensitivity.py [--fields 100] [--table-fields 20] [--samples 1000]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vsdrake.diagrams.energy import calibrated_scale, mass_matrix_diagonals  # noqa: E402
from vsdrake.diagrams.inner_loop import controller_model  # noqa: E402
from vsdrake.models.irb4600 import motor_electrics  # noqa: E402
from vsdrake.models.scene import load_scene  # noqa: E402
from vsdrake.search.algorithm import SearchConfig, avg_dis_new  # noqa: E402
from vsdrake.search.analysis import SENSITIVITY_VALUES, TABLE_4_2, TABLE_4_3, Trials  # noqa: E402
from vsdrake.search.energy import TABLE_4_1, EnergyModel, energy_matrix  # noqa: E402
from vsdrake.search.sensitivity import (  # noqa: E402
    Cell,
    CostModel,
    augmented_energy,
    cell_row,
    run_cell,
    tau_delay_rule,
    wilson_interval,
)
from vsdrake.search.space import build_operational_space  # noqa: E402

CONFIG = SearchConfig(E_bound=12.0, E_T=2.0, K_est=5.0, K_sd=50.0)
FAST = ("search", "cheapest_first", "greedy_nearest_best", "gp_lcb")
SLOW = ("search", "cheapest_first", "greedy_nearest_best")  # GP-LCB is cubic in the nodes explored

#: (cell, methods). One-at-a-time around the reference cell (tau_d = 0, no costs, two-minima fields).
CELLS = [
    *[(Cell(tau_delay=td), FAST if td == 0 else SLOW) for td in sorted(TABLE_4_1)],
    *[(Cell(costs=CostModel(per_move=c)), FAST) for c in (0.01, 0.05, 0.2)],
    (Cell(tau_delay=1.0, costs=CostModel(per_move=0.05)), SLOW),
    *[(Cell(costs=CostModel(holding=h)), FAST) for h in (1.0, 10.0)],
    (Cell(tau_delay=1.0, costs=CostModel(holding=0.1)), SLOW),
    (Cell(costs=CostModel(picture=0.05)), FAST),
    (Cell(costs=CostModel(holding=0.05, picture_time=1.0)), FAST),
    (Cell(field="random"), FAST),
    (Cell(tau_delay=0.2, field="random"), SLOW),
    (Cell(tau_delay=1.0, field="random"), SLOW),
    (Cell(costs=CostModel(per_move=0.05), field="random"), FAST),
]
TAU_TRUE = 0.4


def hold_profile(q) -> np.ndarray:
    """Holding power P = sum_k R i_g,k^2 against gravity at each node (Drake), normalised to mean 1."""
    plant = controller_model(load_scene())
    ctx = plant.CreateDefaultContext()
    g = np.empty((len(q), 6))
    for i, qi in enumerate(q):
        x = np.zeros(plant.num_positions())
        x[:6] = qi
        plant.SetPositions(ctx, x)
        g[i] = -plant.CalcGravityGeneralizedForces(ctx)[:6]
    _, _, P = motor_electrics(g, np.zeros_like(g))
    P = P.sum(axis=1)
    return P / P.mean()


def cell_key(cell: Cell) -> str:
    c = cell.costs
    return (
        f"tau={cell.tau_delay:g}|move={c.per_move:g}|hold={c.holding:g}|pic={c.picture:g}"
        f"|pictime={c.picture_time:g}|field={cell.field}"
    )


def cell_energy(cell: Cell, energy_by_tau, profile) -> np.ndarray:
    return augmented_energy(energy_by_tau[cell.tau_delay], cell.costs, move_time=cell.move_time, hold_profile=profile)


def bits(x) -> str:
    return "".join("1" if v else "0" for v in x)


def _pct(x) -> str:
    return f"{100 * x:.0f}"


def _ci(ci) -> str:
    return f"[{_pct(ci[0])}, {_pct(ci[1])}]"


def sensitivity(space, energy_by_tau, profile, n_fields: int) -> list:
    trials = {f: Trials(space.nodes, energy_by_tau[0.0], range(n_fields), field=f) for f in ("two_minima", "random")}
    out = []
    for cell, methods in CELLS:
        t0 = time.perf_counter()
        o = run_cell(trials[cell.field], cell_energy(cell, energy_by_tau, profile), config=CONFIG, methods=methods)
        row = cell_row(o)
        out.append({"key": cell_key(cell), "label": cell.label, "outcomes": {m: bits(v) for m, v in o.items()}, **row})
        print(
            f"{cell.label}: " + ", ".join(f"{m} {int(v.sum())}" for m, v in o.items()),
            f"({time.perf_counter() - t0:.0f} s)",
        )
    return out


def tables(space, E20, n_fields: int, samples: int) -> dict:
    trials = Trials(space.nodes, E20, range(n_fields), field="two_minima")
    out = {}
    for evaluation in ("closed_form", "sampled"):
        for parameter in ("K_est", "K_sd"):
            rows = []
            for v in SENSITIVITY_VALUES:
                kw = {"K_est": 5.0, "K_sd": 50.0, parameter: float(v)}
                cfg = SearchConfig(E_bound=20.0, E_T=2.0, evaluation=evaluation, samples=samples, **kw)
                t0 = time.perf_counter()
                res = trials.run(cfg)
                ties = np.concatenate([np.asarray(r.ties) for r in res])
                succ = [r.final_pictures == t.global_N for r, t in zip(res, trials.trials)]
                rows.append(
                    {
                        parameter: float(v),
                        "iterations": [int(r.iterations) for r in res],
                        "avg_dis_new_m": [avg_dis_new(space.nodes, r) for r in res],
                        "success": bits(succ),
                        "tied_fraction": float(np.mean(ties > 1)) if len(ties) else 0.0,
                    }
                )
                print(
                    evaluation,
                    parameter,
                    v,
                    f"{np.mean(rows[-1]['iterations']):.1f}",
                    sum(succ),
                    f"({time.perf_counter() - t0:.0f} s)",
                )
            out[f"{evaluation}|{parameter}"] = rows
    return out


def write_markdown(path: Path, data: dict) -> None:
    n = data["fields"]
    L = [
        "# Chapter 4: how far the search's conclusions hold (issue 16)",
        "",
        "Written by `tools/search_sensitivity.py` (do not edit by hand); per-seed outcomes in",
        "`docs/search_sensitivity.json`, checked on their first seeds by `tests/search/test_sensitivity.py`.",
        "Errata: docs/errata.md section 12 (S-A11 … S-A15, E9). Setting: the 25 mm grid (401 nodes), central",
        f"start, K_est = 5, K_sd = 50, E_bound = {CONFIG.E_bound:g} W s, E_T = {CONFIG.E_T:g} W s, seeded tie-break,",
        "closed-form eq. 4.16; success = ended at the global minimum. Each cell: the same seeded fields for every",
        "method; 95 % Wilson intervals; the paired difference search − baseline with Newcombe's hybrid-score",
        "interval (paired proportions) and McNemar's exact p. Energies: the closed-form cost calibrated to the",
        "cell's Table 4.1 row (`calibrated_scale`), plus the cell's costs (`vsdrake.search.sensitivity`):",
        "per move (W s), holding (W, mean over the nodes, shaped by Drake's gravity torques, charged over",
        "the row's settling time t_s and the picture time), picture (W s per arrival; one picture per arrival",
        "makes it enter exactly like the per-move cost, so those two cells agree to the field).",
        "",
        "Why τ_d = 0.2 fails (errata E9): its energies make the crossing into the flipped-wrist corner",
        "(36 nodes with q5 < 0, among them initial node 0) cost ~3.4 W s, affordable, where τ_d = 0 charges",
        "369 W s (node 0 skipped, A2) and τ_d ≥ 0.4 at most ~1 W s. The search goes in and out for node 0, later",
        "goes back in, and ends there with ~1.6 W s left: eq. 4.8's N_exp_min is the best explored node",
        "*feasible* from the current one, so eq. 4.9 then guarantees a return only within the corner.",
        "",
        f"## 1. Success rate, {n} fields per cell (%; [95 % CI])",
        "",
        "| cell | search | cheapest-first | greedy | GP-LCB | search − cheapest-first [CI], p | search − greedy [CI] "
        "| search − GP-LCB [CI] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in data["cells"]:
        m = r["methods"]

        def cellv(name):
            if name not in m:
                return "—"
            return f"{_pct(m[name]['rate'])} {_ci(m[name]['ci'])}"

        pc = r["paired"]["cheapest_first"]
        pg = r["paired"]["greedy_nearest_best"]
        pl = r["paired"].get("gp_lcb")
        gp = f"{pl['difference'] * 100:+.0f} {_ci(pl['ci'])}" if pl else "—"
        L.append(
            f"| {r['label']} | {cellv('search')} | {cellv('cheapest_first')} | {cellv('greedy_nearest_best')} | "
            f"{cellv('gp_lcb')} | {pc['difference'] * 100:+.0f} {_ci(pc['ci'])}, p = {pc['p_mcnemar']:.2g} | "
            f"{pg['difference'] * 100:+.0f} {_ci(pg['ci'])} | {gp} |"
        )
    L += ["", "### What the intervals support", "", *data["conclusions"], ""]
    rule = data["tau_delay_rule"]
    L += [
        f"## 2. Section 4.2.4's τ_delay rule (true τ_d = {rule['tau_true']:g} s, {n} fields)",
        "",
        "The search plans with energies calibrated to the τ_est row; the arm pays the τ_true row's. A move the",
        "true energy left cannot pay for is not made.",
        "",
        "| τ_est (s) | nodes explored (plan) | nodes reached | completed its path | ended at the best node reached | "
        "ended at the global minimum |",
        "|---|---|---|---|---|---|",
    ]
    for r in rule["rows"]:
        L.append(
            f"| {r['tau_est']:g} | {r['nodes_planned']:.1f} | {r['nodes_reached']:.1f} | {_pct(r['completed'])} % | "
            f"{_pct(r['ended_at_best'])} % | {_pct(r['global'])} % |"
        )
    L += [
        "",
        *rule["conclusions"],
        "",
        "The rule holds at its two ends: an estimate far below the truth (τ_est = 0) explores few nodes and",
        "ends at the best node it reached; every estimate above the truth plans hundreds of nodes and runs out",
        "of energy before it can return. It is not monotone in between: τ_est = 0.2 s, also an overestimate of",
        "the cost, completes every path but ends at its best node in 21 % only (the flipped-wrist corner, E9).",
        "",
    ]
    tf = data["table_fields"]
    L += [
        f"## 3. Tables 4.2–4.3 under both evaluations of eq. 4.16 ({tf} two-minima fields, E_bound = 20 W s)",
        "",
        f"Sampled: the mean of min(Z_k, N_exp_min) over {data['samples']} seeded draws per candidate",
        '(`SearchConfig(evaluation="sampled")`). Mean iterations / mean Avg_Dis_new (m) / success (%) /',
        "fraction of moves whose eq. 4.17 had more than one minimiser.",
        "",
    ]
    for parameter, printed in (("K_est", TABLE_4_2), ("K_sd", TABLE_4_3)):
        L += [
            f"**{'Table 4.2' if parameter == 'K_est' else 'Table 4.3'}** ({parameter})",
            "",
            f"| {parameter} | printed | closed form | sampled |",
            "|---|---|---|---|",
        ]
        cf = {r[parameter]: r for r in data["tables"][f"closed_form|{parameter}"]}
        sa = {r[parameter]: r for r in data["tables"][f"sampled|{parameter}"]}

        def fmt(r):
            s = r["success"]
            return (
                f"{np.mean(r['iterations']):.1f} / {np.mean(r['avg_dis_new_m']):.3f} / "
                f"{_pct(s.count('1') / len(s))} / {r['tied_fraction']:.2f}"
            )

        for v in SENSITIVITY_VALUES:
            p = printed[v]
            L.append(
                f"| {v:g} | {p[0]} / {p[1]:.3f} / {'YES' if p[2] else 'NO'} | {fmt(cf[float(v)])} | {fmt(sa[float(v)])} |"
            )
        L.append("")
    L += [*data["table_conclusions"], ""]
    path.write_text("\n".join(L))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument("--fields", type=int, default=100)
    ap.add_argument("--table-fields", type=int, default=20)
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "search_sensitivity")
    ap.add_argument("--markdown-only", action="store_true", help="rewrite the .md from the recorded .json")
    args = ap.parse_args(argv)
    if args.markdown_only:
        data = json.loads(args.out.with_suffix(".json").read_text())
        data["conclusions"], data["tau_delay_rule"]["conclusions"], data["table_conclusions"] = conclusions(data)
        write_markdown(args.out.with_suffix(".md"), data)
        return
    t0 = time.perf_counter()
    space = build_operational_space(resolution=0.025)
    M = mass_matrix_diagonals(space.q)
    energy_by_tau = {}
    for td in sorted(TABLE_4_1):
        model = EnergyModel(tau_delay=td)
        energy_by_tau[td] = energy_matrix(space.q, model, M_diag=M) * calibrated_scale(model)
    profile = hold_profile(space.q)
    print(f"set-up {time.perf_counter() - t0:.0f} s; holding profile {profile.min():.2f} … {profile.max():.2f}")
    data = {"fields": args.fields, "table_fields": args.table_fields, "samples": args.samples}
    data["hold_profile_range"] = [float(profile.min()), float(profile.max())]
    data["cells"] = sensitivity(space, energy_by_tau, profile, args.fields)
    trials = Trials(space.nodes, energy_by_tau[0.0], range(args.fields), field="two_minima")
    rows = tau_delay_rule(trials, energy_by_tau, TAU_TRUE, sorted(TABLE_4_1), CONFIG)
    data["tau_delay_rule"] = {"tau_true": TAU_TRUE, "rows": rows}
    for r in rows:
        print("tau rule", r)
    data["tables"] = tables(space, energy_by_tau[0.0], args.table_fields, args.samples)
    args.out.with_suffix(".json").write_text(json.dumps(data, indent=1))
    data["conclusions"], data["tau_delay_rule"]["conclusions"], data["table_conclusions"] = conclusions(data)
    write_markdown(args.out.with_suffix(".md"), data)
    print(f"wrote {args.out}.md/.json in {time.perf_counter() - t0:.0f} s")


def conclusions(data) -> tuple[list, list, list]:
    """Sentences generated from the numbers, stated only as far as the intervals go."""
    from scipy.stats import spearmanr

    ahead = {"cheapest_first": [], "search": [], "none": []}
    out = []
    for r in data["cells"]:
        pc = r["paired"]["cheapest_first"]
        lo, hi = pc["ci"]
        if hi < 0:
            ahead["cheapest_first"].append(r["label"])
            verdict = "cheapest-first reaches the global minimum more often (the interval excludes 0)"
        elif lo > 0:
            ahead["search"].append(r["label"])
            verdict = "the search reaches the global minimum more often (the interval excludes 0)"
        else:
            ahead["none"].append(r["label"])
            verdict = "no difference resolved (the interval contains 0)"
        out.append(
            f"- {r['label']}: search − cheapest-first {pc['difference'] * 100:+.0f} {_ci(pc['ci'])} pp, "
            f"McNemar p = {pc['p_mcnemar']:.2g}: {verdict}."
        )
    n = len(data["cells"])
    summary = [
        f"Of {n} cells, cheapest-first is ahead of the search (95 % interval of the paired difference below 0) in "
        f"{len(ahead['cheapest_first'])}: {'; '.join(ahead['cheapest_first']) or '—'}. The search is ahead in "
        f"{len(ahead['search'])}: {'; '.join(ahead['search']) or '—'}. Not resolved in {len(ahead['none'])}. "
        'Neither "cheapest-first beats the search" nor the reverse holds in general: which one is ahead depends on '
        "the calibration row and on costs the dissertation does not model.",
        "",
    ]
    rule = []
    for r in data["tau_delay_rule"]["rows"]:
        k = round(r["ended_at_best"] * data["fields"])
        lo, hi = wilson_interval(k, data["fields"])
        rule.append(
            f"- τ_est = {r['tau_est']:g} s: {r['nodes_planned']:.1f} nodes planned, completed its path in "
            f"{_pct(r['completed'])} %, ended at the best node reached in {_pct(r['ended_at_best'])} % {_ci((lo, hi))}."
        )
    tables = []
    for parameter, printed in (("K_est", TABLE_4_2), ("K_sd", TABLE_4_3)):
        vals = list(SENSITIVITY_VALUES)
        rho_p = spearmanr(vals, [printed[v][1] for v in vals])[0]
        parts = []
        for evaluation in ("closed_form", "sampled"):
            rows = {r[parameter]: r for r in data["tables"][f"{evaluation}|{parameter}"]}
            adn = [float(np.mean(rows[float(v)]["avg_dis_new_m"])) for v in vals]
            its = [float(np.mean(rows[float(v)]["iterations"])) for v in vals]
            tied = np.mean([rows[float(v)]["tied_fraction"] for v in vals])
            parts.append(
                f"{evaluation.replace('_', ' ')}: ρ(Avg_Dis_new) = {spearmanr(vals, adn)[0]:+.2f}, "
                f"ρ(iterations) = {spearmanr(vals, its)[0]:+.2f}, moves with tied minimisers {100 * tied:.0f} %"
            )
        rho_i = spearmanr(vals, [printed[v][0] for v in vals])[0]
        tables.append(
            f"- {parameter}: Spearman ρ with {parameter}, printed: ρ(Avg_Dis_new) = {rho_p:+.2f}, "
            f"ρ(iterations) = {rho_i:+.2f}; " + "; ".join(parts) + "."
        )
    return summary + out, rule, tables


if __name__ == "__main__":
    main()
