"""Completeness of the closed-form IK branch set against Drake's numerical IK.

The numerical reference is Drake's ``InverseKinematics`` on an independent
MultibodyPlant built from the D-H table (``benchmarks/_dh_plant.py``), solved
from many random in-limit seeds. Every numerical solution must be one of
``all_ik_solutions(X)``; a numerical solution that is not would be a branch our
closed form misses.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
if str(_BENCH) not in sys.path:
    sys.path.insert(0, str(_BENCH))

from _dh_plant import DrakeIK, build_dh_plant  # noqa: E402

from vsdrake.kinematics import (  # noqa: E402
    JOINT_LIMITS,
    all_ik_solutions,
    forward_kinematics,
    wrap_to_pi,
)

N_POSES = 15
N_SEEDS = 80
FK_TOL = 1e-8  # numerical solutions kept if max |FK(q) - X| <= FK_TOL
MATCH_TOL = 1e-6  # rad, numerical vs closed-form solution


@pytest.fixture(scope="module")
def dh():
    return build_dh_plant()


def _random_q(rng, n):
    return rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(n, 6))


def _joint_distance(a, b):
    """Max joint difference (rad) with joints 4 and 6 compared mod 2*pi.

    ``a`` (..., 6) and ``b`` (..., 6) broadcast. Joints 1, 2, 3, 5 have ranges
    of at most 2*pi and are compared as they are.
    """
    d = np.abs(np.asarray(a) - np.asarray(b))
    d[..., [3, 5]] = np.abs(wrap_to_pi(d[..., [3, 5]]))
    return d.max(axis=-1)


def test_dh_plant_matches_forward_kinematics(dh):
    """Sanity: Drake's multibody FK of the D-H plant equals our closed form to 1e-9."""
    rng = np.random.default_rng(7)
    q = np.vstack(
        [
            np.zeros((1, 6)),
            _random_q(rng, 200),
            rng.uniform(-2 * np.pi, 2 * np.pi, size=(50, 6)),  # beyond the limits too
        ]
    )
    desired = forward_kinematics(q)
    actual = np.array([dh.forward_kinematics(x) for x in q])
    assert_allclose(actual, desired, rtol=0.0, atol=1e-9)


@pytest.mark.slow
def test_numerical_ik_solutions_are_in_our_branch_set(dh):
    rng = np.random.default_rng(2024)
    dut = all_ik_solutions
    ik = DrakeIK(dh, mode="points")
    q_true = _random_q(rng, N_POSES)
    n_found_total = n_ours_total = n_converged = 0
    report = []
    for k, X in enumerate(forward_kinematics(q_true)):
        ours = dut(X)
        # Our own solutions reproduce the pose (cheap self-consistency).
        assert_allclose(forward_kinematics(ours), np.broadcast_to(X, ours.shape[:1] + (4, 4)), rtol=0, atol=1e-9)
        hit = np.zeros(len(ours), dtype=bool)
        for seed in _random_q(rng, N_SEEDS):
            q, _ = ik.solve(X, seed)
            if not np.all(np.isfinite(q)):
                continue
            if np.abs(forward_kinematics(q) - X).max() > FK_TOL:
                continue  # local minimum of the least-squares cost, not a solution
            n_converged += 1
            q = q.copy()
            q[[3, 5]] = wrap_to_pi(q[[3, 5]])
            d = _joint_distance(ours, q)
            j = int(np.argmin(d))
            assert d[j] <= MATCH_TOL, (
                f"pose {k}: numerical IK solution {q.tolist()} (FK residual "
                f"{np.abs(forward_kinematics(q) - X).max():.2e}) is not in our branch set; "
                f"nearest of {len(ours)} closed-form solutions is {d[j]:.3e} rad away: {ours[j].tolist()}"
            )
            hit[j] = True
        n_found_total += int(hit.sum())
        n_ours_total += len(ours)
        report.append(f"pose {k:2d}: numerical found {hit.sum()}/{len(ours)} branches")
    summary = (
        f"{n_converged}/{N_POSES * N_SEEDS} Drake IK runs converged; the numerical search found "
        f"{n_found_total} distinct branches, the closed form has {n_ours_total}"
    )
    print("\n" + "\n".join(report) + "\n" + summary)
    # Non-vacuity: the search must actually have exercised most branches.
    assert n_converged >= 0.3 * N_POSES * N_SEEDS, summary
    assert n_found_total >= 0.8 * n_ours_total, summary
