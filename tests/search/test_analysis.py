"""Section 4.4 as success rates over 20 seeded two-minima fields: Fig. 4.16's E_T regimes, Tables 4.2-4.3,
and the baselines side by side. Measured numbers are in the comments; where the dissertation's trend
does not reproduce, the test asserts what was measured and docs/errata.md section 12 records it."""

import numpy as np
import pytest

from vsdrake.search.algorithm import FieldEnvironment, SearchConfig, lattice_local_minima
from vsdrake.search.analysis import (
    TABLE_4_2,
    TABLE_4_3,
    Trials,
    baseline_table,
    energy_threshold_table,
    regime,
    sensitivity_table,
)
from vsdrake.search.problem import make_field

SEEDS = range(20)


@pytest.fixture(scope="module")
def trials(space, calibrated_E):
    return Trials(space.nodes, calibrated_E, SEEDS, field="two_minima")


def _by(rows, key):
    return {r[key]: r for r in rows}


def test_seeded_fields_have_two_minima_one_global(space):
    for kind, seeds in (("dissertation", [0]), ("two_minima", SEEDS)):
        for s in seeds:
            env = FieldEnvironment(space.nodes, make_field(kind, space.nodes, s), 1.0)
            minima = lattice_local_minima(space.nodes, env.sigma, 0.025)
            assert len(minima) == 2, (kind, s)
            assert env.sigma[minima].min() < env.sigma[minima].max()  # one of them is the global minimum
    env = FieldEnvironment(space.nodes, make_field("dissertation", space.nodes), 1.0)
    minima = lattice_local_minima(space.nodes, env.sigma, 0.025)
    assert sorted(env.N[minima].tolist()) == [10, 44]  # global N = 10, local N = 44


def test_regime_classification():
    class R:  # the two numbers regime() reads
        def __init__(self, final, best):
            self.final_pictures, self.best_explored_pictures = final, best

    assert regime(R(10, 10), 10) == "global"
    assert regime(R(24, 10), 10) == "aggressive"  # found it, could not return
    assert regime(R(44, 44), 10) == "conservative"  # never explored it


def test_fig_4_16_energy_threshold_regimes(trials):
    rows = _by(energy_threshold_table(trials, (0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 12.0)), "E_T")
    print(
        "\nE_T  success aggressive conservative:",
        [(et, r["success_rate"], r["aggressive_rate"], r["conservative_rate"]) for et, r in rows.items()],
    )
    assert all(r["within_bound"] for r in rows.values())
    # E_T < 0.5 W s, "too aggressive": explored the global minimum but could not return (measured 90 % at E_T = 0)
    assert rows[0.0]["aggressive_rate"] >= 0.8 and rows[0.0]["success_rate"] <= 0.1
    # 0.5 <= E_T <= 3: the global minimum (measured 70 %, 80 %, 85 %, 90 % at 0.5, 1, 2, 3)
    assert all(rows[et]["success_rate"] >= 0.65 for et in (0.5, 1.0, 2.0, 3.0))
    success = [rows[et]["success_rate"] for et in sorted(rows)]
    assert all(a <= b + 1e-12 for a, b in zip(success, success[1:]))  # success never falls with E_T
    # Not reproduced: the conservative regime (3 < E_T <= 12). E_T = 12 = E_bound (every move guarded)
    # misses the global minimum exactly as often as E_T = 3 (10 %: two fields whose global well sits in
    # the expensive flipped-wrist corner, which every method except unbounded brute force misses).
    assert rows[12.0]["conservative_rate"] == rows[3.0]["conservative_rate"] == pytest.approx(0.1, abs=0.051)
    assert rows[12.0]["success_rate"] >= rows[3.0]["success_rate"]


@pytest.mark.slow
def test_tables_4_2_and_4_3_sensitivity(trials):
    kest = _by(sensitivity_table(trials, "K_est"), "K_est")
    ksd = _by(sensitivity_table(trials, "K_sd"), "K_sd")
    for name, rows, printed in (("K_est", kest, TABLE_4_2), ("K_sd", ksd, TABLE_4_3)):
        print(f"\n{name}: value (iterations, Avg_Dis_new, success) measured | printed")
        for v, r in rows.items():
            print(
                f"  {v:4g}: ({r['iterations']:.1f}, {r['avg_dis_new_m']:.3f}, {r['success_rate']:.2f}) | {printed[v]}"
            )
    # Reproduced (Table 4.2): too small a K_est explores the most, in the fewest iterations, and fails most.
    # measured K_est = 1: Avg_Dis_new 0.085 m (others 0.058-0.064), 38 iterations (61-65), success 25 % (80-90 %)
    others = [kest[v] for v in (90, 70, 50, 30, 10, 5)]
    assert kest[1]["avg_dis_new_m"] > max(r["avg_dis_new_m"] for r in others) + 0.015
    assert kest[1]["iterations"] < min(r["iterations"] for r in others) - 15
    assert kest[1]["success_rate"] <= 0.4 < min(r["success_rate"] for r in others)
    # Not reproduced (Table 4.2): large K_est (70, 90) is not conservative: success 90 %, and Avg_Dis_new does
    # not grow as K_est falls from 90 to 5 (0.064 -> 0.059 m; printed 0.059 -> 0.102 m)
    assert kest[90]["success_rate"] >= 0.85 and kest[70]["success_rate"] >= 0.85
    assert kest[90]["avg_dis_new_m"] > kest[5]["avg_dis_new_m"]
    # Reproduced (Table 4.3): too small a K_sd fails (measured 40 % at K_sd = 1, >= 75 % elsewhere)
    assert ksd[1]["success_rate"] <= 0.45 and min(ksd[v]["success_rate"] for v in (90, 70, 50, 30, 10, 5)) >= 0.7
    # Not reproduced with seeded tie-breaking (Table 4.3): iterations rise with K_sd (44 -> 61; printed 264 -> 36)
    # and Avg_Dis_new stays 0.058-0.066 m (printed 0.037 -> 0.086); K_sd = 90 succeeds (90 %, printed NO)
    assert ksd[90]["iterations"] > ksd[1]["iterations"]
    assert max(r["avg_dis_new_m"] for r in ksd.values()) - min(r["avg_dis_new_m"] for r in ksd.values()) < 0.01
    assert ksd[90]["success_rate"] >= 0.85


@pytest.mark.slow
def test_table_4_3_trend_with_matlab_tie_breaking(trials):
    """Eq. (4.16) is N_exp_min exactly wherever K_sd ED_min << N_tilde - N_exp_min, so eq. (4.17) has many
    minimisers; MATLAB's min takes the lowest index. With that rule Table 4.3's trend reproduces."""
    ksd = _by(sensitivity_table(trials, "K_sd", tie_break="first"), "K_sd")
    print(
        "\nK_sd (first-index ties): ",
        [(v, round(r["iterations"], 1), round(r["avg_dis_new_m"], 4), r["success_rate"]) for v, r in ksd.items()],
    )
    adn = [ksd[v]["avg_dis_new_m"] for v in (90, 70, 50, 30, 10)]
    its = [ksd[v]["iterations"] for v in (90, 70, 50, 30, 10)]
    # measured K_sd 90 -> 10: Avg_Dis_new 0.059, 0.055, 0.044, 0.039, 0.035 m (printed 0.086 ... 0.060);
    # iterations 64, 71, 96, 107, 114 (printed 36 ... 127)
    assert all(a > b for a, b in zip(adn, adn[1:]))
    assert all(a < b for a, b in zip(its, its[1:]))
    assert ksd[90]["avg_dis_new_m"] / ksd[10]["avg_dis_new_m"] == pytest.approx(1.7, abs=0.2)  # printed 1.43
    assert ksd[1]["success_rate"] <= 0.3  # K_sd = 1 fails (printed NO), measured 25 %


def test_baselines_side_by_side(trials):
    t = baseline_table(trials, E_bound=12.0, E_T=2.0)
    print("\nmethod: success, energy W s, nodes explored, final N / global N")
    for name, r in t.items():
        print(
            f"  {name:20s} {r['success_rate']:.2f} {r['energy_used_ws']:8.2f} {r['nodes_explored']:6.1f} "
            f"{r['final_over_global']:.3f}"
        )
    s = t["search"]
    assert s["within_bound"] and all(t[n]["within_bound"] for n in ("cheapest_first", "greedy_nearest_best", "gp_lcb"))
    # less energy than brute force: measured 11.99 vs 1096 W s (all 401 nodes), 1/91
    assert s["energy_used_ws"] < t["brute_force"]["energy_used_ws"] / 50 and t["brute_force"]["success_rate"] == 1.0
    # at least as often as greedy (80 %) and GP-LCB (75 %): measured 85 %
    assert s["success_rate"] >= t["greedy_nearest_best"]["success_rate"]
    assert s["success_rate"] >= t["gp_lcb"]["success_rate"]
    # but not as often as the bounded sweep: cheapest-first explores 364 of 401 nodes for 6.4 W s and succeeds in
    # 90 % (E ~ dq^2: many short moves cost less than a few long ones). Shortfall recorded (errata S-A8).
    assert t["cheapest_first"]["success_rate"] == pytest.approx(0.9, abs=0.051)
    assert t["cheapest_first"]["energy_used_ws"] < s["energy_used_ws"]
    assert t["cheapest_first"]["success_rate"] >= s["success_rate"]


def test_trials_bad_input(space, calibrated_E):
    with pytest.raises(ValueError, match="at least one seed"):
        Trials(space.nodes, calibrated_E, [])
    with pytest.raises(ValueError, match=r"field must be one of \['dissertation', 'random', 'two_minima'\]"):
        Trials(space.nodes, calibrated_E, [0], field="three_minima")
    tr = Trials(space.nodes[:60], calibrated_E[:60, :60], [0], field="random")
    with pytest.raises(ValueError, match="parameter must be 'K_est' or 'K_sd'"):
        sensitivity_table(tr, "E_T")
    with pytest.raises(ValueError, match="baseline must be one of"):
        tr.run_baseline("simulated_annealing", 12.0)


def test_tie_break_rules_hand_case():
    from vsdrake.search.algorithm import CameraSearch

    P = 0.025 * np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0]], float)
    E = 0.001 * np.abs(np.subtract.outer(np.arange(5), np.arange(5))).astype(float)
    # one explored node (N = 10): eq. (4.1) gives 10 everywhere; K_sd = 0 makes eq. (4.16) min(10, 10): a 4-way tie
    for tie_break, seed, expected in (("first", 0, 1), ("random", 7, 1 + int(np.random.default_rng(7).integers(4)))):
        search = CameraSearch(
            P, E, SearchConfig(E_bound=1.0, E_T=0.0, K_sd=0.0, tie_break=tie_break, seed=seed), start=0, initial=[]
        )
        state = search.begin(10)
        assert search.decide(state) == expected, tie_break
    with pytest.raises(ValueError, match="tie_break must be 'random' or 'first'"):
        SearchConfig(tie_break="last")


def test_tables_4_2_and_4_3_disagree_on_their_shared_cell(space, calibrated_E):
    """S-A11: both tables contain K_est = 5, K_sd = 50 (section 4.4: "K_est = 5, K_sd = 50"). Table 4.2 prints it
    as 47 iterations / 0.102 m, Table 4.3 as 67 / 0.073 m, which is Table 4.2's K_est = 50 row."""
    assert TABLE_4_2[5][:2] == (47, 0.102) and TABLE_4_3[50][:2] == (67, 0.073)
    assert TABLE_4_2[5] != TABLE_4_3[50]
    assert TABLE_4_3[50] == TABLE_4_2[50]
    # the same setting is one computation: vsdrake's two tables agree on the cell (3 fields)
    tr = Trials(space.nodes, calibrated_E, range(3), field="two_minima")
    a = sensitivity_table(tr, "K_est", [5])[0]
    b = sensitivity_table(tr, "K_sd", [50])[0]
    assert {k: v for k, v in a.items() if k != "K_est"} == {k: v for k, v in b.items() if k != "K_sd"}
