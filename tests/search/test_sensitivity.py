"""The chapter-4 sensitivity study (docs/search_sensitivity.md, errata S-A13 ... S-A15, E9): the statistics against
independent computations, the cost model and replay by hand, and the recorded study re-run on its first seeds."""

import json
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.diagrams.energy import calibrated_scale
from vsdrake.search.algorithm import SearchConfig, SearchResult, avg_dis_new
from vsdrake.search.analysis import Trials
from vsdrake.search.energy import EnergyModel, energy_matrix
from vsdrake.search.sensitivity import (
    Cell,
    CostModel,
    augmented_energy,
    cell_row,
    paired_difference,
    replay_with_true_energy,
    run_cell,
    tau_delay_rule,
    wilson_interval,
)

RECORD = Path(__file__).resolve().parents[2] / "docs" / "search_sensitivity.json"
CONFIG = SearchConfig(E_bound=12.0, E_T=2.0, K_est=5.0, K_sd=50.0)  # the study's (tools/search_sensitivity.py)


@pytest.fixture(scope="module")
def record():
    return json.loads(RECORD.read_text())


@pytest.fixture(scope="module")
def energy_by_tau(space, mass_diag, calibrated_E):
    out = {0.0: calibrated_E}
    for td in (0.2, 0.4, 1.0):
        m = EnergyModel(tau_delay=td)
        out[td] = energy_matrix(space.q, m, M_diag=mass_diag) * calibrated_scale(m)
    return out


def _cell(record, cell):
    rows = [r for r in record["cells"] if r["label"] == cell.label]
    assert len(rows) == 1, cell.label
    return rows[0]


def test_wilson_interval_and_mcnemar_against_scipy():
    from scipy.stats import binomtest

    for k, n in ((0, 20), (17, 20), (86, 100), (100, 100)):
        ci = binomtest(k, n).proportion_ci(0.95, method="wilson")
        assert_allclose(wilson_interval(k, n), (ci.low, ci.high), atol=1e-12)
    a = np.array([1, 1, 1, 0, 1, 0, 1, 1, 0, 1, 1, 1], bool)
    b = np.array([1, 0, 0, 0, 1, 1, 0, 0, 0, 1, 0, 1], bool)  # 5 pairs a only, 1 pair b only
    assert_allclose(paired_difference(a, b)["p_mcnemar"], binomtest(5, 6, 0.5).pvalue, rtol=1e-12)
    with pytest.raises(ValueError, match="need 0 <= k <= n"):
        wilson_interval(5, 4)


def test_paired_difference_hand_cases_and_coverage():
    same = np.array([True] * 12 + [False] * 8)
    d = paired_difference(same, same)
    assert d["difference"] == 0 and d["ci"][0] < 0 < d["ci"][1] and d["p_mcnemar"] == 1.0
    d = paired_difference(np.ones(20, bool), np.zeros(20, bool))
    assert d["difference"] == 1 and d["ci"][1] == 1.0 and d["ci"][0] > 0.7
    assert_allclose(d["p_mcnemar"], 2 * 0.5**20, rtol=1e-9)  # exact McNemar: 20 discordant pairs, all one way
    # coverage of the 95 % interval on correlated pairs (p11, p10, p01, p00) = (0.6, 0.15, 0.05, 0.2), n = 50:
    # nominal 0.95 (Newcombe 1998: close to nominal for this method); 1000 seeded replicates (MC s.e. 0.007)
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(1000):
        cat = rng.choice(4, size=50, p=[0.6, 0.15, 0.05, 0.2])
        lo, hi = paired_difference((cat == 0) | (cat == 1), (cat == 0) | (cat == 2))["ci"]
        hits += lo <= 0.1 <= hi
    assert 0.92 <= hits / 1000 <= 0.98
    with pytest.raises(ValueError, match="equal-length"):
        paired_difference([True], [True, False])


def test_augmented_energy_and_replay_hand_cases():
    E = np.array([[0.0, 1.0, 4.0], [1.0, 0.0, 2.0], [4.0, 2.0, 0.0]])
    w = np.array([0.5, 1.0, 1.5])
    c = CostModel(per_move=0.1, holding=2.0, picture=0.05, picture_time=0.5)
    A = augmented_energy(E, c, move_time=0.2, hold_profile=w)
    # E + 0.1 + 0.05 + 2 (0.2 (w_i + w_j)/2 + 0.5 w_j), zero diagonal
    assert_allclose(A[0, 2], 4.0 + 0.15 + 2 * (0.2 * 1.0 + 0.75), rtol=1e-12)
    assert_allclose(A[2, 0], 4.0 + 0.15 + 2 * (0.2 * 1.0 + 0.25), rtol=1e-12)
    assert_allclose(np.diag(A), 0.0)
    assert_allclose(augmented_energy(E, CostModel()), E)
    with pytest.raises(ValueError, match="per_move must be a finite number >= 0"):
        CostModel(per_move=-1.0)
    with pytest.raises(ValueError, match="Table 4.1 has no row for tau_delay = 0.3"):
        Cell(tau_delay=0.3)
    # replay of a planned path 0 -> 1 -> 2 -> 1 (N = 30, 20, 10, back to 20)
    res = SearchResult(
        path=[0, 1, 2, 1],
        pictures=[30, 20, 10, 20],
        energy_step=[0, 1, 2, 2],
        energy_remaining=[],
        return_energy=[],
        guarded=[],
        explored={0: 30, 1: 20, 2: 10},
        final_node=1,
        final_pictures=20,
        best_explored_node=2,
        best_explored_pictures=10,
        iterations=2,
        energy_used=5.0,
        energy_bound=5.0,
    )
    r = replay_with_true_energy(res, 2 * E, 5.0)  # 0 -> 1 costs 2, 1 -> 2 costs 4 > 3 left: stops at node 1
    assert r["path"] == [0, 1] and r["final_pictures"] == 20 and r["ended_at_best"] and not r["completed"]
    r = replay_with_true_energy(res, E, 5.0)  # as planned: ends at node 1 (N = 20) though node 2 (N = 10) was reached
    assert r["completed"] and r["final_pictures"] == 20 and r["best_reached_pictures"] == 10 and not r["ended_at_best"]


def test_recorded_table_matches_its_per_seed_outcomes(record):
    n = record["fields"]
    assert n >= 100 and len(record["cells"]) >= 15
    for r in record["cells"]:
        for name, bits in r["outcomes"].items():
            assert len(bits) == n
            assert r["methods"][name]["successes"] == bits.count("1")
        assert r["paired"]["cheapest_first"]["difference"] == pytest.approx(
            (r["outcomes"]["search"].count("1") - r["outcomes"]["cheapest_first"].count("1")) / n
        )
    text = (RECORD.with_suffix(".md")).read_text()
    for r in record["cells"]:
        assert f"| {r['label']} |" in text


@pytest.mark.parametrize(
    "cell, seeds",
    [
        (Cell(), 8),  # the reference cell (E7's calibration)
        (Cell(costs=CostModel(per_move=0.05)), 8),  # the per-move cost that flips the ranking
        (Cell(tau_delay=0.2), 4),  # the tau_d = 0.2 calibration row
    ],
    ids=["tau0", "tau0-move0.05", "tau0.2"],
)
def test_recorded_cells_reproduce_on_their_first_seeds(record, space, energy_by_tau, cell, seeds):
    rec = _cell(record, cell)
    trials = Trials(space.nodes, energy_by_tau[0.0], range(seeds), field=cell.field)
    E = augmented_energy(energy_by_tau[cell.tau_delay], cell.costs, move_time=cell.move_time)
    out = run_cell(trials, E, config=CONFIG, methods=("search", "cheapest_first"))
    for name, x in out.items():
        assert "".join("1" if v else "0" for v in x) == rec["outcomes"][name][:seeds], name
    assert cell_row(out)["n"] == seeds


def test_calibration_row_decides_the_comparison(record):
    """E9 / S-A13: the recorded 100-field cells. Calibrated to tau_d = 0 (E7), search and cheapest-first are not
    resolved apart; calibrated to tau_d = 0.2 the search fails where cheapest-first succeeds; a 0.05 W s per-move
    cost reverses the ranking."""
    base = _cell(record, Cell())["paired"]["cheapest_first"]
    assert base["ci"][0] < 0 < base["ci"][1]
    t02 = _cell(record, Cell(tau_delay=0.2))
    assert t02["methods"]["search"]["ci"][1] < 0.25 and t02["methods"]["cheapest_first"]["ci"][0] > 0.9
    assert t02["paired"]["cheapest_first"]["ci"][1] < 0
    move = _cell(record, Cell(costs=CostModel(per_move=0.05)))["paired"]["cheapest_first"]
    assert move["ci"][0] > 0


def test_tau_delay_rule_of_section_4_2_4(record, space, energy_by_tau):
    """Section 4.2.4: "small tau_delay for a conservative algorithm that searches a small area but ensures it ends up
    with the minimum that has been explored; large tau_delay for an aggressive algorithm that searches a large area
    but risks not ending up at the minimum". Measured with the true tau_d = 0.4 s: planned with tau_est = 0 the
    search explores ~45 nodes, completes its path and ends at the best node it reached; with tau_est = 1 s it
    plans ~350 nodes, runs out of (true) energy, and ends elsewhere (S-A15)."""
    rows = {r["tau_est"]: r for r in record["tau_delay_rule"]["rows"]}
    assert record["tau_delay_rule"]["tau_true"] == 0.4
    small, large = rows[0.0], rows[1.0]
    assert small["nodes_planned"] < 0.25 * large["nodes_planned"]
    assert small["completed"] == 1.0 and small["ended_at_best"] >= 0.9
    assert large["completed"] <= 0.05 and large["ended_at_best"] <= 0.2
    # but not monotone: tau_est = 0.2 overestimates too (it completes every path) and still ends at its best node
    # in only 21 % (the flipped-wrist corner, E9); tau_est = tau_true ends there in 100 %
    assert rows[0.2]["completed"] == 1.0 and rows[0.2]["ended_at_best"] < 0.5
    assert rows[0.4]["ended_at_best"] == 1.0
    assert all(rows[t]["completed"] == 0.0 for t in (0.6, 0.8, 1.0))
    # re-computed on 3 fields
    trials = Trials(space.nodes, energy_by_tau[0.0], range(3), field="two_minima")
    got = {r["tau_est"]: r for r in tau_delay_rule(trials, energy_by_tau, 0.4, (0.0, 1.0), CONFIG)}
    assert got[0.0]["nodes_planned"] < 0.25 * got[1.0]["nodes_planned"]
    assert got[0.0]["completed"] == 1.0 and got[1.0]["completed"] == 0.0
    assert got[0.0]["ended_at_best"] > got[1.0]["ended_at_best"]


def test_tables_4_2_4_3_sampled_cells_reproduce(record, space, calibrated_E):
    """Two recorded cells of section 3 of docs/search_sensitivity.md, on their first 2 fields, both evaluations."""
    trials = Trials(space.nodes, calibrated_E, range(2), field="two_minima")
    for evaluation in ("closed_form", "sampled"):
        rec = {r["K_sd"]: r for r in record["tables"][f"{evaluation}|K_sd"]}[50.0]
        cfg = SearchConfig(
            E_bound=20.0, E_T=2.0, K_est=5.0, K_sd=50.0, evaluation=evaluation, samples=record["samples"]
        )
        res = trials.run(cfg)
        assert [r.iterations for r in res] == rec["iterations"][:2], evaluation
        assert_allclose([avg_dis_new(space.nodes, r) for r in res], rec["avg_dis_new_m"][:2], rtol=1e-12)
