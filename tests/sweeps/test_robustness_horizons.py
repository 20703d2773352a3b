"""X13 / X16's robustness ranges against the horizon and the convergence rule (docs/errata.md X22).

``tools/robustness_horizons.py`` runs the sweep files' L2 / L4 grid (50-130 %) once at the longest horizon and
reads the shorter ones from the same run, under three rules (final value < 1 %, the largest value over the last
10 % of the horizon < 1 %, and "converging": final < 1 % and no larger than at half the horizon). This test
re-runs one boundary point, the visual system with the true camera robot's L2 at 80 %: inside the 1 % range at
the sweep's 3 s horizon under every rule, outside at 1.5 s under every rule. The recorded values come from the
script's 6 s run; a 3 s run gives the same first 3 s (the simulation is causal).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import robustness_horizons as rh  # noqa: E402

#: docs/sweeps.md's table, visual L2 @ 80 %: horizon -> (final, held, half) in % of the target v
RECORDED_VISUAL_L2_80 = {3.0: (0.68594, 0.78712, 1.77266), 1.5: (1.77266, 2.04451, 4.19783)}


def test_a_visual_boundary_point_depends_on_the_horizon_not_on_the_rule():
    t, e = rh.visual_error_pct("L2", 0.8, 3.0)
    for horizon, (final, held, half) in RECORDED_VISUAL_L2_80.items():
        values = rh.rule_values(t, e, horizon)
        assert (values["final"], values["held"], values["half"]) == pytest.approx((final, held, half), rel=2e-3)
        inside = [rh.passes(values, rule) for rule in rh.RULES]
        assert inside == [horizon == 3.0] * len(rh.RULES), (horizon, values)


def test_rules_on_a_hand_case():
    """The three rules and the range read from them, on made-up numbers."""
    t = np.linspace(0.0, 6.0, 601)
    e = np.where(t < 5.5, 0.5, 1.2)  # fine until the last 10 %: final and held fail, and it grew since T/2
    values = rh.rule_values(t, e, 6.0)
    assert values == {"final": 1.2, "held": 1.2, "half": 0.5}
    assert [rh.passes(values, r) for r in rh.RULES] == [False, False, False]
    values = rh.rule_values(t, e, 5.0)  # read at 5 s: 0.5 everywhere
    assert [rh.passes(values, r) for r in rh.RULES] == [True, True, True]
    e = np.where(t < 5.9, 0.9, 0.5)  # falling: final passes, held passes (0.9 < 1), converging passes
    assert [rh.passes(rh.rule_values(t, e, 6.0), r) for r in rh.RULES] == [True, True, True]
    e = 0.5 + 0.3 * (t > 4.0)  # 0.5 at T/2, 0.8 at T: inside, but not converging
    assert [rh.passes(rh.rule_values(t, e, 6.0), r) for r in rh.RULES] == [True, True, False]
    pts = {s: {6.0: {"final": v, "held": v, "half": v}} for s, v in {0.5: 3.0, 0.6: 0.5, 1.1: 0.2, 1.2: 2.0}.items()}
    assert rh.one_range(pts, 6.0, "final") == "60-110 %"
