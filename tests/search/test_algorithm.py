"""Section 4.2: estimation, explorable set, modified evaluation, the search loop, section 4.4."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.search.algorithm import (
    FieldEnvironment,
    SearchConfig,
    avg_dis_new,
    clipped_normal_mean,
    dissertation_field,
    estimate_pictures,
    explorable_set,
    initial_nodes,
    modified_evaluation,
    random_field,
    run_search,
    two_minima_field,
)
from vsdrake.vision.noise import NoiseField


def test_estimation_function_hand_case():
    P = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0], [0.0, 2, 0]])
    # node 0 is 1 m from node 1 (N = 10) and 3 m from node 2 (N = 40)
    est = estimate_pictures(P, [1, 2], [10, 40], K_est=1.0)
    w1, w2 = 1 / 1.0, 1 / 3.0
    assert_allclose(est[0], (w1 * 10 + w2 * 40) / (w1 + w2))
    assert_allclose(est[[1, 2]], [10, 40])  # explored nodes keep their N
    d1, d2 = math.hypot(1, 2), math.hypot(3, 2)
    assert_allclose(est[3], (10 / d1 + 40 / d2) / (1 / d1 + 1 / d2))
    est2 = estimate_pictures(P, [1, 2], [10, 40], K_est=2.0)
    assert_allclose(est2[3], (d1**-2 * 10 + d2**-2 * 40) / (d1**-2 + d2**-2))
    # large K_est does not overflow and tends to the nearest explored node
    assert_allclose(estimate_pictures(P * 1e-3, [1, 2], [10, 40], K_est=200.0)[0], 10.0, atol=1e-6)


def test_clipped_normal_expectation_closed_form():
    # mu = m: E[min(Z, m)] = m - sigma / sqrt(2 pi)
    assert_allclose(clipped_normal_mean(5.0, 2.0, 5.0), 5 - 2 / math.sqrt(2 * math.pi), rtol=1e-12)
    # sigma = 0: min(mu, m)
    assert_allclose(clipped_normal_mean([3.0, 7.0], 0.0, 5.0), [3.0, 5.0])
    # far below the clip: mu; far above: m
    assert_allclose(clipped_normal_mean([-100.0, 100.0], 1.0, 0.0), [-100.0, 0.0], atol=1e-12)
    # against sampling
    rng = np.random.default_rng(1)
    z = rng.normal(4.0, 3.0, 2_000_000)
    assert_allclose(clipped_normal_mean(4.0, 3.0, 6.0), np.minimum(z, 6.0).mean(), atol=5e-3)


def test_explorable_set_hand_case():
    E1 = np.array([0.0, 1.0, 2.0, 5.0, 9.0])  # from the current node
    E2 = np.array([1.0, 2.0, 0.0, 4.0, 1.0])  # to the best explored node
    assert explorable_set(E1, E2, E_bound=6.0, E_T=3.0).tolist() == [True, True, True, True, False]  # eq. 4.6
    assert explorable_set(E1, E2, E_bound=3.0, E_T=3.0).tolist() == [True, True, True, False, False]  # eq. 4.9
    assert explorable_set(E1, E2, E_bound=2.5, E_T=3.0).tolist() == [True, False, True, False, False]


def test_modified_evaluation_prefers_far_nodes_with_equal_mean():
    P = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.5, 0, 0], [0.5, 2, 0], [-1.0, 0, 0]])
    # nodes 2 and 3 are equidistant from both explored nodes (same IDW mean 15) but 3 is farther
    N = modified_evaluation(P, [2, 3], [0, 1], [10, 20], N_exp_min=10, K_est=2.0, K_sd=5.0)
    mu = 15.0
    assert_allclose(N[0], clipped_normal_mean(mu, 5.0 * 0.5, 10))
    assert_allclose(N[1], clipped_normal_mean(mu, 5.0 * math.hypot(0.5, 2), 10))
    assert N[1] < N[0] < 10


def test_initial_nodes_farthest_then_perpendicular():
    g = np.stack(np.meshgrid(np.arange(5.0), np.arange(3.0), np.arange(2.0), indexing="ij"), -1).reshape(-1, 3)
    i, j, k, l = initial_nodes(g, 1.0)
    D = np.linalg.norm(g[:, None] - g[None], axis=-1)
    assert_allclose(D[i, j], D.max())
    u, w = g[j] - g[i], g[l] - g[k]
    assert abs(u @ w) / (np.linalg.norm(u) * np.linalg.norm(w)) <= 0.1
    assert len({i, j, k, l}) == 4


def _setup(space, E, ET, **kw):
    env = FieldEnvironment(space.nodes, dissertation_field(space.nodes), 1.0)
    start = int(np.argmin(np.linalg.norm(space.nodes - space.nodes.mean(0), axis=1)))
    cfg = SearchConfig(E_bound=12.0, E_T=ET, K_est=5.0, K_sd=50.0, **kw)
    return env, run_search(space.nodes, E, env, cfg, start=start)


def test_section_4_4_regimes(space, calibrated_E):
    """Fig. 4.16 with E_bound = 12 W s, K_est = 5, K_sd = 50 1/m (measured numbers in the report)."""
    rows = {}
    for ET in (0.0, 0.25, 1.0, 3.0, 12.0):
        env, r = _setup(space, calibrated_E, ET)
        g = int(env.N.min())
        rows[ET] = (r.iterations, r.final_pictures, r.best_explored_pictures, g)
        assert r.energy_used <= 12.0 + 1e-9
    # too aggressive (E_T < 0.5): explored the global minimum (N = 10) but cannot return to it
    assert rows[0.0][2] == rows[0.0][3] == 10 and rows[0.0][1] > 10
    assert rows[0.25][2] == 10 and rows[0.25][1] > 10
    # mid range: ends at the global minimum
    assert rows[1.0][1] == rows[1.0][3] == 10
    assert rows[3.0][1] == 10
    # the conservative regime of Fig. 4.16 does not appear in this field: E_T = 12 also finds it
    assert rows[12.0][1] == 10


def test_energy_return_guarantee_on_100_random_runs(coarse_space, coarse_E):
    P = coarse_space.nodes
    rng = np.random.default_rng(7)
    for run in range(100):
        field = random_field(P, seed=run) if run % 2 else two_minima_field(P, seed=run)
        env = FieldEnvironment(P, field, 1.0)
        E_bound = float(rng.uniform(0.5, 12.0))
        cfg = SearchConfig(
            E_bound=E_bound,
            E_T=float(rng.uniform(0.0, 1.5 * E_bound)),
            K_est=float(rng.uniform(1, 20)),
            K_sd=float(rng.uniform(1, 90)),
            seed=run,
            tie_break="first" if run % 3 == 0 else "random",
        )
        r = run_search(P, coarse_E, env, cfg, start=int(rng.integers(len(P))))
        rem = np.array(r.energy_remaining)
        assert (rem >= -1e-9).all()
        g = np.array(r.guarded)
        first = np.argmax(g) if g.any() else len(g)
        # once a move is chosen under E_bound <= E_T, the camera can always get back to the best
        # explored node within what is left
        assert (rem[first:] + 1e-9 >= np.array(r.return_energy)[first:]).all(), run
        if cfg.E_T >= cfg.E_bound:  # guarded from the start: it ends at the best node explored
            assert r.ended_at_best, run
        assert avg_dis_new(P, r) >= 0


def test_bad_input(space, calibrated_E):
    for kw, msg in (({"E_bound": -1.0}, "E_bound"), ({"K_est": 0.0}, "K_est"), ({"K_est": -2.0}, "K_est")):
        with pytest.raises(ValueError, match=msg):
            SearchConfig(**kw)
    with pytest.raises(ValueError, match="sigma_target"):
        FieldEnvironment(space.nodes, NoiseField.constant(5.0), 0.0)
    with pytest.raises(ValueError, match="sigma_target"):
        FieldEnvironment(space.nodes, NoiseField.constant(5.0), -1.0)
    with pytest.raises(ValueError, match="invalid sigma"):
        FieldEnvironment(space.nodes, lambda p: np.full(len(p), np.nan), 1.0)
    with pytest.raises(ValueError, match="invalid sigma -1.0"):
        FieldEnvironment(space.nodes, lambda p: -np.ones(len(p)), 1.0)
    with pytest.raises(ValueError, match="K_est"):
        estimate_pictures(space.nodes, [0], [3], 0.0)
    with pytest.raises(ValueError, match="E_bound"):
        explorable_set([0.0], [0.0], -1.0, 1.0)


def test_problem_bad_input():
    from vsdrake.diagrams.search import make_problem

    with pytest.raises(ValueError, match="E_bound must be a finite energy >= 0"):
        make_problem(resolution=0.05, energy_bound=-1.0)
    with pytest.raises(ValueError, match="K_est must be > 0"):
        make_problem(resolution=0.05, k_est=0.0)
    with pytest.raises(ValueError, match="sigma_target must be a finite number > 0"):
        make_problem(resolution=0.05, sigma_target=0.0)
    with pytest.raises(ValueError, match=r"field must be one of \['dissertation', 'random', 'two_minima'\]"):
        make_problem(resolution=0.05, field="flat")
    with pytest.raises(ValueError, match="start must index a node"):
        make_problem(resolution=0.05, start=51)


def test_sampled_evaluation_converges_to_the_closed_form():
    """Eq. (4.16) as a sum over draws: the law of large numbers takes it to the closed form.

    Tolerance: 5 standard errors, sd(min(Z, m)) <= sigma, so |error| <= 5 sigma / sqrt(S).
    """
    from vsdrake.search.algorithm import sampled_clipped_normal_mean

    mu = np.array([4.0, 10.0, 20.0, 6.0, 30.0])
    sigma = np.array([3.0, 5.0, 8.0, 0.5, 2.0])
    m = 9.0
    exact = clipped_normal_mean(mu, sigma, m)
    errors = []
    for S in (100, 10_000, 1_000_000):
        est = sampled_clipped_normal_mean(mu, sigma, m, S, np.random.default_rng(3))
        assert np.all(np.abs(est - exact) <= 5 * sigma / math.sqrt(S))
        errors.append(np.abs(est - exact).max())
    assert errors[2] < errors[1] < errors[0]
    # sigma = 0 is min(mu, m) exactly, as the closed form
    assert_allclose(sampled_clipped_normal_mean([3.0, 12.0], 0.0, 9.0, 10, np.random.default_rng(0)), [3.0, 9.0])
    # seeded: the same generator state gives the same estimate
    a = sampled_clipped_normal_mean(mu, sigma, m, 50, np.random.default_rng(7))
    assert_allclose(a, sampled_clipped_normal_mean(mu, sigma, m, 50, np.random.default_rng(7)), rtol=0, atol=0)


def test_sampling_does_not_remove_the_ties_of_eq_4_17():
    """Where P(Z < N_exp_min) is tiny every draw is clipped, so the sampled eq. (4.16) is N_exp_min exactly,
    like the closed form; and the sampled form ties *more* often: at a = (m - mu)/sigma = -4 the closed form
    still differs from m, by sigma (phi(a) + a Phi(a)) = 7e-6, while 1000 draws all exceed m with probability
    0.97."""
    from vsdrake.search.algorithm import sampled_clipped_normal_mean

    m, sigma = 10.0, 1.0
    mu = np.array([14.0, 15.0, 20.0, 30.0])  # a = -4, -5, -10, -20
    closed = clipped_normal_mean(mu, sigma, m)
    assert np.sum(closed == m) == 2 and np.all(closed[:2] < m)  # a = -10, -20: below one ulp of 10
    sampled = sampled_clipped_normal_mean(mu, sigma, m, 1000, np.random.default_rng(0))
    assert np.all(sampled == m)  # a four-way tie


def test_sampled_search_is_seeded_and_deterministic(coarse_space, coarse_E):
    env = FieldEnvironment(coarse_space.nodes, random_field(coarse_space.nodes, 2), 1.0)
    cfg = SearchConfig(E_bound=5.0, E_T=1.0, evaluation="sampled", samples=200, seed=4)
    a = run_search(coarse_space.nodes, coarse_E, env, cfg)
    b = run_search(coarse_space.nodes, coarse_E, env, cfg)
    assert a.path == b.path and a.ties == b.ties
    c = run_search(coarse_space.nodes, coarse_E, env, SearchConfig(E_bound=5.0, E_T=1.0))
    assert len(a.ties) == a.iterations and len(c.ties) == c.iterations
    assert a.energy_used <= 5.0 + 1e-9


def test_evaluation_option_bad_input():
    from vsdrake.config import ConfigError

    with pytest.raises(ConfigError, match=r"evaluation must be one of \['closed_form', 'sampled'\]; got 'monte_carlo'"):
        SearchConfig(evaluation="monte_carlo")
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="samples must be an integer >= 1"):
            SearchConfig(evaluation="sampled", samples=bad)
    with pytest.raises(ConfigError, match="evaluation must be one of"):
        modified_evaluation(np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]], [1], [0], [5.0], 5.0, 5.0, 1.0, evaluation="x")


def test_larger_k_est_gives_distance_a_larger_influence():
    """S-A12: section 4.4 says "Larger K_est in Equation (4.1) implies that Euclidean distance has smaller
    influence on the weight ... the estimation result of an unexplored node is more different than that of an
    explored node nearby". Eq. (4.1) weights ED^-K_est, so the ratio of a near to a far node's weight is
    (d_far / d_near)^K_est, which grows with K_est: the estimate moves *toward* the nearby explored node."""
    P = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [0.5, 0, 0]])  # node 3 is 0.5 m from node 0, 1.5 m from 2
    N = [10.0, 40.0, 100.0]
    est = {k: estimate_pictures(P, [0, 1, 2], N, k)[3] for k in (1.0, 5.0, 90.0)}
    for k, e in est.items():  # independent: the weights by hand
        w = np.array([0.5, 0.5, 1.5]) ** -k
        assert_allclose(e, w @ N / w.sum(), rtol=1e-12)
    # the two nearest explored nodes (0 and 1, both 0.5 m away) dominate more and more as K_est grows
    assert abs(est[90.0] - 25.0) < abs(est[5.0] - 25.0) < abs(est[1.0] - 25.0)
    assert_allclose(est[90.0], 25.0, atol=1e-30 + 1e-9)
    # the far node's share of the weight, 3^-K / (2 + 3^-K): distance decides more as K_est grows
    share = [3.0**-k / (2 + 3.0**-k) for k in (1.0, 5.0, 90.0)]
    assert share[0] > share[1] > share[2]
