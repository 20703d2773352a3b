"""Chapter-5 SISO cascades as Drake diagrams: exactness checks and the dissertation's findings.

The slow tests simulate the section 5.4/5.5 families (zeta in {0.5, 0.7, 1.0}, 4 s
each) and assert what was *measured*; where it disagrees with the text the test
says so and docs/errata.md section 9 has the numbers.
"""

import math

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.camera.stereo import ZED2
from vsdrake.control.lyapunov import reduced_loop_rhs
from vsdrake.control.youla import ParameterRangeError, feedback_linearization_T
from vsdrake.diagrams.siso import ALPHA_ZED2_DEG, build_siso_tool, build_siso_visual
from vsdrake.scenarios.siso import scenario_config, siso_configs
from vsdrake.scenarios.siso_response import response_metrics, simulate_response

VISUAL = [n for n in siso_configs() if "visual" in n]
TOOL = [n for n in siso_configs() if "tool" in n]
ZETAS = (0.5, 0.7, 1.0)


def test_scenario_registry():
    assert set(siso_configs()) == {f"siso-visual-case{i}" for i in range(1, 5)} | {"siso-tool-case1", "siso-tool-case2"}
    c = [siso_configs()[n] for n in VISUAL]
    assert [(x.phi_deg, x.d_deg) for x in c] == [(20, 0), (60, 0), (20, 5), (20, -30)]  # Figs. 5.16-5.19
    t1, t2 = siso_configs()["siso-tool-case1"], siso_configs()["siso-tool-case2"]
    assert (t1.q_V_bar_deg, t1.d_deg, t1.L_VT) == (-5, -10, 4.2)
    assert (t2.q_V_bar_deg, t2.d_deg, t2.L_VT) == (-65, 15, 1.0)
    assert t1.view_interval_deg() == [(-180.0, 180.0)]  # always in view
    ((lo, hi),) = t2.view_interval_deg()
    assert lo == pytest.approx(35.21, abs=0.02) and hi == pytest.approx(134.79, abs=0.02)  # section 5.5's interval


@pytest.mark.parametrize("method", ["ml", "ml_ff", "fl", "fl_ff"])
def test_builders_export_the_documented_ports(method):
    v = build_siso_visual(siso_configs()["siso-visual-case1"], method=method, zeta=0.7)
    t = build_siso_tool(siso_configs()["siso-tool-case2"], method=method, zeta=0.7)
    for d, plant in ((v, "camera"), (t, "camera_and_tool")):
        names = {d.get_output_port(i).get_name() for i in range(d.num_output_ports())}
        assert {
            f"{plant}.bearing",
            f"{plant}.image_features",
            "inner_loop.q",
            "disturbed_joint.q",
            "outer_controller.q_feedback",
            "feedback.image_features",
        } <= names
        assert ("feedforward.q_ff" in names) == method.endswith("_ff")
        assert ("nonlinear_interface.disturbance_estimate" in names) == method.startswith("fl")
        assert d.num_input_ports() == 0
    names = {t.get_output_port(i).get_name() for i in range(t.num_output_ports())}
    assert {"switch.active_source", "estimator.estimated_features", "camera_and_tool.p_VI"} <= names


def test_bad_method_and_config_rejected():
    with pytest.raises(ValueError, match="unknown SISO method 'pid'; valid methods: ml, ml_ff, fl, fl_ff"):
        build_siso_visual(siso_configs()["siso-visual-case1"], method="pid")
    with pytest.raises(ParameterRangeError, match=r"\|phi\| <= alpha/2 = 60 deg .* phi_deg in \[-60, 60\]"):
        scenario_config("siso-visual-case1", phi_deg=61.0)
    with pytest.raises(ParameterRangeError, match="every zeta must be > 0"):
        scenario_config("siso-visual-case1", zetas=(0.5, 0.0))
    with pytest.raises(ParameterRangeError, match="target tool angle .* is out of view"):
        scenario_config("siso-tool-case2", q_T_target_deg=20.0)
    with pytest.raises(ParameterRangeError, match="off the monotonic branch"):
        scenario_config("siso-tool-case1", q_T_target_deg=89.0)
    with pytest.raises(ValueError, match="unknown scenario 'siso-visual-case9'; available: .*'siso-visual-case1'"):
        scenario_config("siso-visual-case9")
    with pytest.raises(ValueError, match=r"unknown option\(s\) \[.zeta.\]; valid options are .*.zetas.\]"):
        scenario_config("siso-visual-case1", zeta=1.0)


def test_section_3_7_view_bounds_are_for_the_zed2_but_chapter_5_uses_120_deg():
    """docs/errata.md S13: eqs. 3.175-3.179 bound the view with the ZED 2's alpha = 86.09 deg; chapter 5 uses
    alpha = 120 deg, and its case 2 (phi = alpha/2 = 60 deg) violates the printed eq. 3.178."""
    # eq. 3.175: alpha = 2 atan(m / 2F), m = 5.23 mm, F = 2.8 mm (Table A.3); eqs. 3.176/3.178: alpha/2 = 43.045 deg
    assert ALPHA_ZED2_DEG == pytest.approx(86.09, abs=0.01)
    assert ALPHA_ZED2_DEG == pytest.approx(math.degrees(ZED2.fov_x), abs=1e-3)
    assert ALPHA_ZED2_DEG / 2 == pytest.approx(43.045, abs=0.002)
    # eq. 3.179: |v| <= m/2 = 2.615 mm is the same bound as eq. 3.176 (F tan(alpha/2)), i.e. the sensor's *width*;
    # v is the image's vertical coordinate (eqs. 3.13-3.14: 1080 px over the 2.94 mm height), whose bound would be
    # 1.47 mm, a half-angle of 27.7 deg (Table A.3's beta/2 = 27.68 deg)
    assert 2.8 * math.tan(math.radians(ALPHA_ZED2_DEG / 2)) == pytest.approx(5.23 / 2, abs=1e-9)
    assert math.degrees(math.atan(2.94 / 2 / 2.8)) == pytest.approx(55.35 / 2, abs=0.05)
    # chapter 5: every case uses 120 deg; case 2 starts at phi = 60 deg > 43.045 deg (outside eq. 3.178 as printed)
    assert {c.alpha_deg for c in siso_configs().values()} == {120.0}
    case2 = siso_configs()["siso-visual-case2"]
    assert case2.phi_deg == 60.0 > ALPHA_ZED2_DEG / 2
    # with section 3.7's camera (--set alpha_deg=86.09) case 2 is refused, the others run
    with pytest.raises(ParameterRangeError, match=r"phi_deg = 60.0 is out of range.*alpha/2 = 43.04"):
        scenario_config("siso-visual-case2", alpha_deg=ALPHA_ZED2_DEG)
    for name in ("siso-visual-case1", "siso-visual-case3", "siso-visual-case4", "siso-tool-case1"):
        assert scenario_config(name, alpha_deg=ALPHA_ZED2_DEG).alpha_deg == ALPHA_ZED2_DEG
    # tool case 2's view interval (section 5.5: 35.21-134.79 deg) needs alpha = 120 deg (errata S4); with 86.09 deg
    # the target 50 deg (bearing -58.5 deg) is out of view
    with pytest.raises(ParameterRangeError, match="out of view"):
        scenario_config("siso-tool-case2", alpha_deg=ALPHA_ZED2_DEG)


def test_feedback_linearisation_is_exact_in_image_space():
    # with R and G evaluated at the measured feature, v'' = U exactly: v follows T_FL's step (eq. 5.40)
    r = simulate_response(siso_configs()["siso-visual-case4"], "fl", 0.7, duration=1.5)
    v = r.signals["camera.image_features"]
    _, s = control.step_response(feedback_linearization_T(0.7), r.t)
    assert_allclose(v, v[0] * (1 - s), atol=1e-6)  # mm; v(0) = F tan(-10 deg), target 0
    assert_allclose(np.rad2deg(r.signals["nonlinear_interface.disturbance_estimate"]), -30.0, atol=1e-6)


def test_model_linearisation_loop_reduces_to_the_lyapunov_ode():
    # Gc (eq. 5.55) cancels T_inner exactly, leaving eqs. 5.69-5.70 (d = 0)
    cfg = siso_configs()["siso-visual-case2"]
    r = simulate_response(cfg, "ml", 0.5, duration=2.0)
    phi, dt = math.radians(cfg.phi_deg), 1e-4
    x1, x2, ref = phi, 0.0, [phi]
    for k in range(1, len(r.t)):
        for _ in range(10):
            a1, a2 = reduced_loop_rhs(x1, x2, 0.5, phi)
            b1, b2 = reduced_loop_rhs(x1 + dt / 2 * a1, x2 + dt / 2 * a2, 0.5, phi)
            c1, c2 = reduced_loop_rhs(x1 + dt / 2 * b1, x2 + dt / 2 * b2, 0.5, phi)
            d1, d2 = reduced_loop_rhs(x1 + dt * c1, x2 + dt * c2, 0.5, phi)
            x1, x2 = x1 + dt / 6 * (a1 + 2 * b1 + 2 * c1 + d1), x2 + dt / 6 * (a2 + 2 * b2 + 2 * c2 + d2)
        ref.append(x1)
    assert_allclose(r.y, np.rad2deg(ref), atol=2e-4)  # deg


def test_fl_with_feedforward_has_no_equilibrium():
    # Section 5.4: "feedback linearisation with feedforward is unstable". Mechanism: the FL interface
    # treats its output as the whole inner-loop reference, so the feedforward q_ff -> q-bar enters
    # v'' = U + G q_ff. An equilibrium needs Gc(0) F tan(theta) = (3F/tau^2) sec^2(theta) q-bar, which has a
    # real solution only if |q-bar| <= tau^2 Gc(0) / 6 (0.080 deg for zeta = 1).
    zeta, tau = 1.0, 0.01
    Gc0 = 100.0 / (1 + 2 * zeta * 10 * 0.01)
    bound = math.degrees(tau**2 * Gc0 / 6)
    assert bound == pytest.approx(0.0796, abs=1e-4)
    r = simulate_response(scenario_config("siso-visual-case1", phi_deg=0.05), "fl_ff", zeta, duration=3.0)
    c = 3 * math.radians(-0.05) / (tau**2 * Gc0)
    theta_eq = math.degrees(math.atan((1 - math.sqrt(1 - 4 * c * c)) / (2 * c)))
    assert r.terminated is None and theta_eq == pytest.approx(-19.46, abs=0.01)
    assert r.y[-1] == pytest.approx(theta_eq, abs=0.05)  # converges, but to the wrong bearing
    for name in VISUAL:  # phi = 20 or 60 deg >> 0.08 deg: diverges within 30 ms
        r = simulate_response(siso_configs()[name], "fl_ff", zeta, duration=0.2)
        assert r.terminated is not None and r.sim_time_s < 0.03, name


def test_tool_case_2_switch_hands_over_without_a_step():
    r = simulate_response(siso_configs()["siso-tool-case2"], "ml", 1.0, duration=0.6)
    m = response_metrics(r)
    assert not m["started_in_view"]
    (ev,) = m["switch_events"]
    assert (ev["from"], ev["to"]) == ("estimated", "measured")
    # the switch happens where q~_T enters the view (35.21 deg)
    k = int(np.searchsorted(r.t, ev["t_s"]))
    assert np.rad2deg(r.signals["disturbed_joint.q"][k]) == pytest.approx(35.21, abs=0.1)
    assert ev["output_jump"] < 1e-12
    assert ev["source_gap"] == pytest.approx(0.404, abs=0.01)  # mm: what a hard switch would inject
    fb = r.signals["feedback.image_features"]
    steps = np.abs(np.diff(fb))
    near = steps[k - 3 : k + 3]
    assert near.max() < 0.05 * ev["source_gap"]  # no step in the logged 1 ms samples either
    # after the hand-over the loop runs on the measurement: the offset decays with the stated 0.05 s
    off = r.signals["switch.transfer_offset"]
    j = int(np.searchsorted(r.t, ev["t_s"] + 0.1))
    assert abs(off[j]) == pytest.approx(abs(off[k + 1]) * math.exp(-(r.t[j] - r.t[k + 1]) / 0.05), rel=1e-3)


# ----------------------------------------------------------------------------- the families (slow)


@pytest.fixture(scope="module")
def family():
    out = {}
    for name in siso_configs():
        cfg = siso_configs()[name]
        for method in ("ml", "ml_ff", "fl"):
            for z in ZETAS:
                out[name, method, z] = response_metrics(simulate_response(cfg, method, z, duration=4.0))
        out[name, "fl_ff", 1.0] = response_metrics(simulate_response(cfg, "fl_ff", 1.0, duration=0.5))
    return out


def _table(family, name):
    rows = [f"{name}:"]
    for method in ("ml", "ml_ff", "fl"):
        rows.append(
            "  "
            + method.ljust(6)
            + "  ".join(
                f"z={z}: Ts={family[name, method, z]['settling_time_s']:.3f}s OS={family[name, method, z]['overshoot_pct']:.1f}%"
                for z in ZETAS
            )
        )
    return "\n".join(rows)


@pytest.mark.slow
def test_all_variants_stable_under_the_stated_disturbances(family):
    for name in siso_configs():
        print("\n" + _table(family, name))
    for name in siso_configs():
        for method in ("ml", "ml_ff"):
            for z in ZETAS:
                m = family[name, method, z]
                assert m["stable"] and m["converged"], (name, method, z)  # within the 2 % band at 4 s
    for name in VISUAL:
        assert all(family[name, "fl", z]["stable"] and family[name, "fl", z]["converged"] for z in ZETAS), name
    # Measured deviation: in both tool cases feedback linearisation is stable only for zeta >= 1; for
    # zeta = 0.5, 0.7 its image-space overshoot asks for a coordinate beyond the fold of eq. 3.187
    # (dv/dq_T = 0, G = 0 in eq. 5.68) and the run fails. The text says so for case 2 only.
    for name in TOOL:
        assert family[name, "fl", 1.0]["stable"] and family[name, "fl", 1.0]["converged"], name
        for z in (0.5, 0.7):
            assert not family[name, "fl", z]["stable"], (name, z)
            assert family[name, "fl", z]["y_max_deg"] > 80, (name, z)


@pytest.mark.slow
def test_model_linearisation_with_feedforward_is_fastest(family):
    def best(name, method):
        return min(family[name, method, z]["settling_time_s"] for z in ZETAS)

    # cases 1-3 and tool case 1: ML + feedforward settles fastest (best zeta of each method)
    for name in ("siso-visual-case1", "siso-visual-case2", "siso-visual-case3", "siso-tool-case1"):
        assert best(name, "ml_ff") < best(name, "ml") and best(name, "ml_ff") < best(name, "fl"), name
    for name in ("siso-visual-case1", "siso-visual-case2"):
        assert best(name, "ml_ff") < 0.01 < 0.4 < best(name, "ml")  # 6 ms: 1/(tau_f s + 1)^2 with tau_f = 1 ms
    # case 4 (d = -30 deg): slower than feedback only, as the text itself notes ("reduced response speed")
    assert best("siso-visual-case4", "ml_ff") > best("siso-visual-case4", "ml")
    # tool case 2: measured deviation - the feedforward drives q_T to q_T-bar, so q~_T overshoots to
    # q_T-bar + d = 65 deg (44 % of the step) and ML+FF is not the fastest (text: "still converges fastest")
    assert best("siso-tool-case2", "ml_ff") > min(best("siso-tool-case2", "ml"), best("siso-tool-case2", "fl"))
    assert all(family["siso-tool-case2", "ml_ff", z]["overshoot_pct"] > 40 for z in ZETAS)


@pytest.mark.slow
def test_feedback_linearisation_overshoots_more(family):
    for name in siso_configs():
        for z in ZETAS:
            fl = family[name, "fl", z]
            if not fl["stable"]:
                continue
            assert fl["overshoot_pct"] > family[name, "ml", z]["overshoot_pct"] + 5, (name, z)
    # at zeta = 1: ML has none, FL 16-30 % (T_FL's zero at -wn^2/(wn^2 tau_ext + 2 zeta wn))
    for name in VISUAL:
        assert family[name, "ml", 1.0]["overshoot_pct"] == 0.0
        assert 15 < family[name, "fl", 1.0]["overshoot_pct"] < 30


@pytest.mark.slow
def test_zeta_opt_of_the_model_linearisation_loop(family):
    # text: zeta_opt ~ 1 (case 1) and ~ 0.5 (case 2), the smallest of its six zetas without overshoot
    assert (
        family["siso-visual-case1", "ml", 0.7]["overshoot_pct"] > 1
        and family["siso-visual-case1", "ml", 1.0]["overshoot_pct"] == 0
    )
    assert family["siso-visual-case2", "ml", 0.5]["overshoot_pct"] == 0


@pytest.mark.slow
def test_tool_case_1_feedforward_overshoots_less_at_zeta_0_7(family):
    """docs/errata.md S14, section 5.5 case 1: "When the damping ratio is small (zeta = 0.7), the
    feedforward-feedback system results in a less overshoot when compared to the response of the feedback-only
    system for model linearization" - reproduced (1.24 % vs 0.05 % of the q~_T step; X~: 2.9 % vs 0.11 %).
    "zeta_opt = 1 results in the fastest response and no (or little) overshoots, both for the
    feedforward-feedback and the feedback-only" - no overshoot reproduced, fastest not: zeta = 0.7 (ML) and
    0.5 (ML+FF) settle faster."""
    ml, ff = family["siso-tool-case1", "ml", 0.7], family["siso-tool-case1", "ml_ff", 0.7]
    assert ml["overshoot_pct"] == pytest.approx(1.237, abs=0.01)
    assert ff["overshoot_pct"] == pytest.approx(0.049, abs=0.005)
    assert ff["overshoot_pct"] < ml["overshoot_pct"] / 10
    for method in ("ml", "ml_ff"):
        assert family["siso-tool-case1", method, 1.0]["overshoot_pct"] == 0.0
    t = {(m, z): family["siso-tool-case1", m, z]["settling_time_s"] for m in ("ml", "ml_ff") for z in ZETAS}
    assert t["ml", 0.7] < t["ml", 1.0]  # 0.414 vs 0.922 s
    assert t["ml_ff", 0.5] < t["ml_ff", 0.7] < t["ml_ff", 1.0]  # 0.271, 0.368, 0.582 s


@pytest.mark.slow
def test_fl_with_feedforward_unstable_in_every_case(family):
    for name in siso_configs():
        m = family[name, "fl_ff", 1.0]
        assert not m["stable"] and m["terminated"], name


def test_run_writes_metrics_timeseries_and_plots(tmp_path):
    import json

    from vsdrake.scenarios.siso import run

    m = run("siso-tool-case2", out=tmp_path, zetas=[1.0], method="ml", duration=0.5)
    for key in ("settling_time_s", "overshoot_pct", "steady_state_error", "stable", "wall_time_s", "sim_time_s"):
        assert key in m
    assert m["sim_time_s"] == pytest.approx(0.5)
    assert set(m["runs"]) == {"ml"} and set(m["runs"]["ml"]) == {"1"}
    assert (
        json.loads((tmp_path / "metrics.json").read_text())["runs"]["ml"]["1"]["switch_events"][0]["to"] == "measured"
    )
    header = (tmp_path / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "ml/zeta=1/y_deg"]
    for png in ("responses.png", "responses_X.png", "switch_ml.png"):
        assert (tmp_path / png).stat().st_size > 1000
    with pytest.raises(ValueError, match=r"unknown methods \['mpc'\]; valid methods: ml, ml_ff, fl, fl_ff"):
        run("siso-visual-case1", out=tmp_path, method="mpc")
    with pytest.raises(ParameterRangeError, match="every zeta must be > 0"):
        run("siso-visual-case1", out=tmp_path, zetas=[-1.0])
