"""Why tool-scenario-2/-3 ("out of view") settle sooner than tool-scenario-1 (docs/errata.md X21).

Section 7.1.1 implies the out-of-view runs are the slower ones (< 1 s against < 0.3 s). In vsdrake they settle
in 6-8 ms against 150 ms (errata X9). Not a bug: (1) the feedforward T_forward moves the tool to the target in
~6-10 ms whatever the distance (errata X7, Y7: 1/(tau_f s + 1)^2 with tau_f = 1 ms); (2) the markers are out of
view for 2 ms only (the feedforward brings them in, errata X8); (3) the settling band is 2 % of the initial
distance, 12.5 mm for tool-scenario-1 (0.62 m) and 29.5 mm for -2/-3 (1.48 m), and what is left after the move,
the joint disturbance d_q's offset that the (slow, omega_n = 10 rad/s) feedback removes, is ~16-19 mm: outside
the first band, inside the second. Without d_q tool-scenario-1 settles in 6 ms too. The numbers of the other
cases (absolute bands, a slow feedforward) come from ``tools/out_of_view_settling.py``.
"""

import numpy as np
import pytest

from vsdrake.control.metrics import settling_time
from vsdrake.diagrams.tool_system import simulate_tool
from vsdrake.kinematics import JOINT_LIMITS
from vsdrake.scenarios.mimo import tool_scenario
from vsdrake.scenarios.mimo_metrics import tool_pose_errors

DURATION = 0.3  # past every settling time here; the error decays after 50 ms (2 s runs: errata X9, X21)


def _run(name, duration=DURATION, **options):
    dut, series, _ = simulate_tool(tool_scenario(name, duration=duration, **options), features="model")
    t = series["t"]
    e = tool_pose_errors(dut, series)["position_m"]
    dt = np.diff(t, append=t[-1])
    return {
        "t": t,
        "e": e,
        "settling": settling_time(t, e, 0.0, e[0]),
        "out_of_view": float(np.sum(dt[series["view_margin"][:, 0] < 0])),
        "q": series["tool_robot.state"][:, :6],
        "q_ref": series["tool_robot.q_ref"],
    }


@pytest.fixture(scope="module")
def runs():
    return {
        "in_view": _run("tool-scenario-1"),
        "out_of_view": _run("tool-scenario-3"),
        "in_view_no_d_q": _run("tool-scenario-1", duration=0.1, d_q_deg=[0.0] * 6),
    }


def test_the_out_of_view_run_settles_sooner_because_its_band_is_wider(runs):
    a, b = runs["in_view"], runs["out_of_view"]
    assert a["e"][0] == pytest.approx(0.6234, abs=1e-3) and b["e"][0] == pytest.approx(1.4768, abs=1e-3)
    assert a["settling"] == pytest.approx(0.150, abs=0.002)  # errata X9
    assert b["settling"] == pytest.approx(0.008, abs=0.002)
    # markers out of view for 2 ms only: the feedforward brings them into view
    assert a["out_of_view"] == 0.0 and b["out_of_view"] == pytest.approx(0.002, abs=0.001)
    # both runs are within ~20 mm after 20 ms (the feedforward's move); what is left is d_q's offset
    left_a = float(np.interp(0.02, a["t"], a["e"]))
    left_b = float(np.interp(0.02, b["t"], b["e"]))
    assert 0.015 < left_b < 0.02 * b["e"][0]  # inside the out-of-view run's 29.5 mm band ...
    assert 0.02 * a["e"][0] < left_a < 0.025  # ... while the in-view run's is outside its own 12.5 mm band
    assert left_b > 0.02 * a["e"][0]  # and the out-of-view run's residual would be outside it too
    # in the same absolute band (12.47 mm) the out-of-view run takes 52 ms, not 8 ms
    assert settling_time(b["t"], b["e"], 0.0, 0.02 * a["e"][0], band=1.0) == pytest.approx(0.052, abs=0.004)


def test_without_the_disturbance_the_in_view_run_settles_in_6_ms(runs):
    """T_forward T_inner = 1/(tau_f s + 1)^2: 2 % settling 5.8 tau_f = 5.8 ms (errata Y7)."""
    c = runs["in_view_no_d_q"]
    assert c["settling"] == pytest.approx(0.006, abs=0.002)
    assert float(np.interp(0.01, c["t"], c["e"])) < 0.002


def test_the_joints_stay_in_table_a_2_while_q_ref_leaves_it(runs):
    """errata K12, X7: the joints stay inside Table A.2's ranges; T_forward's reference leaves them for ms."""
    lo, hi = JOINT_LIMITS.T
    for r in (runs["in_view"], runs["out_of_view"]):
        assert np.all(r["q"] >= lo) and np.all(r["q"] <= hi)
        assert np.any(r["q_ref"] < lo) or np.any(r["q_ref"] > hi)
