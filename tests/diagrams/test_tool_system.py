"""The MIMO tool-manipulation diagram (Figs. 2.6, 6.3) and its AdaptiveYoulaController."""

import json
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.diagrams.tool_system import TargetError, ToolScenario, build_tool_system, simulate_tool
from vsdrake.kinematics import forward_kinematics, singularity_measure
from vsdrake.maps.mimo import ToolModel, h_jacobian, h_map, tool_points_in_camera
from vsdrake.models.scene import load_scene
from vsdrake.systems.adaptive import AdaptiveYoulaController


@pytest.fixture(scope="module")
def scene():
    return load_scene()


@pytest.fixture(scope="module")
def model(scene):
    """The reference scene's tool model: the constellation layout, three markers, rank 6."""
    return ToolModel.from_scene(scene)


@pytest.fixture(scope="module")
def dissertation_scene(scene):
    """The reference scene with section 6.1's two on-axis tool markers (rank 5, q6 unobservable)."""
    return replace(scene, tool=scene.tool.with_layout("dissertation"))


@pytest.fixture(scope="module")
def dissertation_model(dissertation_scene):
    return ToolModel.from_scene(dissertation_scene)


@pytest.fixture(scope="module", params=["constellation", "dissertation"])
def any_model(request, model, dissertation_model):
    """Either layout, for the tests that hold for both."""
    return model if request.param == "constellation" else dissertation_model


# ----------------------------------------------------------------------------- the LeafSystem


def _update(dut, context):
    state = dut.AllocateDiscreteVariables()
    dut.CalcForcedDiscreteVariableUpdate(context, state)
    context.SetDiscreteState(state)


@pytest.mark.parametrize("layout", ["dissertation", "constellation"])
def test_controller_update_matches_gain_times_filter(layout, scene, model, dissertation_model):
    model, rank = (dissertation_model, 5) if layout == "dissertation" else (model, 6)
    q_target = scene.q_T_target()
    q = q_target + np.deg2rad([1.0, -0.5, 0.5, 1.0, 0.5, 3.0])
    dut = AdaptiveYoulaController(model, q_initial=q_target, period=0.002)
    context = dut.CreateDefaultContext()
    f, f_des = h_map(q, model), h_map(q_target, model)
    dut.GetInputPort("image_features").FixValue(context, f)
    dut.GetInputPort("desired_features").FixValue(context, f_des)
    dut.GetInputPort("features_valid").FixValue(context, np.ones(model.n_points))
    _update(dut, context)
    q_est = dut.GetOutputPort("q_estimate").Eval(context)
    if rank == 5:
        # hbar recovers the five observable joints exactly; q6 comes from the prior (q_initial)
        assert_allclose(q_est[:5], q[:5], atol=1e-9)
        assert q_est[5] == pytest.approx(q_target[5])
    else:
        # three off-axis markers: all six joints, q6 included, from the image
        assert_allclose(q_est, q, atol=1e-9)
    # eq. (6.34)'s lambda follows the arm's singularity measure at the estimate (errata X4), 0.12 here
    measure = float(singularity_measure(q_est, model.params))
    assert measure > 0.1
    inv = dut.law.gain(h_jacobian(q_est, model), rank=rank, damping_sigma=measure)
    assert inv.lam == 0.0
    expected = dut.law.D @ (inv.J_pinv @ (f_des - f))  # zero filter state: y = D u
    assert_allclose(dut.GetOutputPort("q_feedback").Eval(context), expected, rtol=1e-10, atol=1e-15)
    assert dut.GetOutputPort("sigma_min").Eval(context)[0] == pytest.approx(inv.sigma_min)
    assert dut.GetOutputPort("singularity_measure").Eval(context)[0] == pytest.approx(measure)
    assert dut.GetOutputPort("damping").Eval(context)[0] == pytest.approx(inv.lam)
    assert dut.GetOutputPort("features_lost").Eval(context)[0] == 0.0
    # second update: y = C x1 + D u
    x1 = dut.law.B @ (inv.J_pinv @ (f_des - f))
    _update(dut, context)
    assert_allclose(dut.GetOutputPort("q_feedback").Eval(context), dut.law.C @ x1 + expected, rtol=1e-9, atol=1e-15)


def test_controller_holds_when_features_are_lost(scene, any_model):
    model = any_model
    q_target = scene.q_T_target()
    dut = AdaptiveYoulaController(model, q_initial=q_target)
    context = dut.CreateDefaultContext()
    dut.GetInputPort("image_features").FixValue(context, np.full(3 * model.n_points, np.nan))
    dut.GetInputPort("desired_features").FixValue(context, h_map(q_target, model))
    dut.GetInputPort("features_valid").FixValue(context, np.zeros(model.n_points))
    _update(dut, context)
    assert dut.GetOutputPort("features_lost").Eval(context)[0] == 1.0
    assert_allclose(dut.GetOutputPort("q_feedback").Eval(context), 0.0)
    assert_allclose(dut.GetOutputPort("q_estimate").Eval(context), q_target)


def test_controller_encoder_option(scene, any_model):
    model = any_model
    q_target = scene.q_T_target()
    q = q_target + np.deg2rad([0.5, 0.5, 0.5, 0.5, 0.5, 0.5])
    dut = AdaptiveYoulaController(model, q_initial=q_target, estimate="encoders")
    context = dut.CreateDefaultContext()
    dut.GetInputPort("image_features").FixValue(context, h_map(q, model))
    dut.GetInputPort("desired_features").FixValue(context, h_map(q_target, model))
    dut.GetInputPort("features_valid").FixValue(context, np.ones(model.n_points))
    dut.GetInputPort("q").FixValue(context, q)
    _update(dut, context)
    assert_allclose(dut.GetOutputPort("q_estimate").Eval(context), q)


def test_controller_bad_options(model):
    with pytest.raises(ValueError, match="estimate must be"):
        AdaptiveYoulaController(model, np.zeros(6), estimate="magic")
    with pytest.raises(TypeError, match="ToolModel or a VisualModel"):
        AdaptiveYoulaController(object(), np.zeros(6))
    with pytest.raises(ValueError, match="q_initial"):
        AdaptiveYoulaController(model, np.zeros(5))


# ----------------------------------------------------------------------------- the diagram (fast checks)


def _scenario(scene, **kw):
    q_start = np.rad2deg(scene.q_T_target()) + [20, -10, 10, 20, 10, 20]
    return ToolScenario(q_start_deg=list(q_start), scene=scene, **kw)


def test_build_reports_unobservable_joint(dissertation_scene):
    dut = build_tool_system(_scenario(dissertation_scene))
    assert dut.unobservable_joints == [5]
    assert dut.tool_model.observable_rank == 5
    for name in ("tool_robot.state", "q_feedback", "image_features", "active_source", "sigma_min"):
        dut.diagram.GetOutputPort(name)


def test_build_with_the_constellation_reports_no_unobservable_joint(scene):
    dut = build_tool_system(_scenario(scene))
    assert dut.unobservable_joints == []
    assert dut.tool_model.observable_rank == 6
    assert dut.diagram.GetOutputPort("image_features").size() == 9


def test_target_outside_workspace_is_a_clear_error(scene):
    X = np.eye(4)
    X[:3, 3] = [5.0, 0.0, 1.0]  # 5 m from the base: beyond the 2.5 m reach
    with pytest.raises(TargetError, match="outside the tool robot's workspace"):
        build_tool_system(_scenario(scene, X_TTe_target=X))


def test_target_the_camera_cannot_see_is_a_clear_error(scene):
    X = scene.X_TTe_target.copy()
    X[:3, 3] += [0.0, 0.0, 1.2]  # reachable, but 1.2 m up: the markers leave the image
    with pytest.raises(TargetError, match="cannot see the tool markers"):
        build_tool_system(_scenario(scene, X_TTe_target=X))


def test_rendered_features_options(scene):
    from vsdrake.camera import ZED2

    with pytest.raises(ValueError, match="'model' or 'rendered'"):
        build_tool_system(_scenario(scene), features="bogus")
    with pytest.raises(ValueError, match="features='rendered' only"):
        build_tool_system(_scenario(scene), camera=ZED2.scaled(960, 540))
    with pytest.raises(ValueError, match="model camera at another resolution"):
        build_tool_system(
            _scenario(scene),
            features="rendered",
            camera=ZED2.scaled(960, 540).__class__(**{**ZED2.scaled(960, 540).__dict__, "f_u": 500.0}),
        )
    with pytest.raises(TypeError, match="StereoCamera"):
        build_tool_system(_scenario(scene), features="rendered", camera="zed2")
    dut = build_tool_system(_scenario(scene), features="rendered")
    # the rendered defaults: the ZED 2's HD1080 mode, integrated windows, the sphere fit (docs/errata.md V11)
    assert dut.rig_camera == ZED2 and dut.camera_fps == 30.0 and dut.supersample == 5
    assert dut.detector.params.refine == "sphere"
    for name in (
        "camera_left",
        "camera_right",
        "tool_feature_detector",
        "plant",
        "supersampled_windows",
        "frame_prediction",
    ):
        dut.diagram.GetSubsystemByName(name)
    point_sampled = build_tool_system(_scenario(scene), features="rendered", supersample=1)
    assert point_sampled.detector.params.refine == "circle"
    with pytest.raises(ValueError, match="supersample must be None or an integer >= 1"):
        build_tool_system(_scenario(scene), features="rendered", supersample=0)
    outputs = [dut.diagram.get_output_port(i).get_name() for i in range(dut.diagram.num_output_ports())]
    assert outputs == [
        build_tool_system(_scenario(scene)).diagram.get_output_port(i).get_name() for i in range(len(outputs))
    ]


def test_view_margin_sign_and_continuity(scene, model):
    q = scene.q_T_target()
    p = tool_points_in_camera(q, model)
    m = model.camera.view_margin(p)
    assert m > 0
    assert model.camera.view_margin(p * [1, 1, -1]) < 0  # behind the camera


def test_scenario_bad_names_and_options():
    from vsdrake.scenarios.mimo import run, tool_scenario

    with pytest.raises(ValueError, match="unknown scenario 'tool-scenario-9'; available: .*'tool-scenario-1'"):
        tool_scenario("tool-scenario-9")
    with pytest.raises(ValueError, match="unknown option\\(s\\) \\['zetta'\\]"):
        run("tool-scenario-1", zetta=2.0)
    with pytest.raises(ValueError, match="give one of \\['start_offset_deg', 'start_pose', 'start_deg'\\]"):
        tool_scenario("tool-scenario-1", start_deg=[0.0] * 6, start_pose=np.eye(4).tolist())
    with pytest.raises(ValueError, match="bolt moves the scene's bolt .* fixed X_TTe_target"):
        tool_scenario("tool-scenario-1-printed", bolt=[1.0, 0.0, 0.3])


# ----------------------------------------------------------------------------- closed-loop run (slow)


@pytest.fixture(scope="module")
def scenario_1(tmp_path_factory, dissertation_scene):
    """tool-scenario-1 with the dissertation's two on-axis markers (q6 unobservable)."""
    from vsdrake.scenarios.mimo import run

    out = tmp_path_factory.mktemp("tool-scenario-1")
    metrics = run("tool-scenario-1", out=out, duration=2.0, scene=dissertation_scene)
    return out, metrics


@pytest.mark.slow
def test_tool_scenario_1_converges(scenario_1):
    out, m = scenario_1
    print(
        f"\ntool-scenario-1 (model features): settling {m['settling_time_s']:.3f} s (dissertation: < 0.3 s), "
        f"overshoot {m['overshoot_pct']:.2f} %, final position error {m['final_position_error_mm']:.4f} mm, "
        f"tool-axis error {m['final_orientation_error_deg']:.4f} deg (full {m['final_orientation_error_full_deg']:.3f}"
        f" deg incl. unobservable q6), feature error {m['final_feature_error_px']:.4f} px, "
        f"sim/wall {m['real_time_factor']:.2f}"
    )
    assert m["stable"]
    assert m["final_position_error_mm"] <= 1.0
    assert m["final_orientation_error_deg"] <= 0.1
    assert m["settling_time_s"] < 0.3
    assert m["features_out_of_view_s"] == 0.0 and m["switches"] == 0
    assert m["estimation_failures"] == 0
    # joint 6 is unobservable: feedforward only, so it keeps the disturbance d_q6 = 0.3 deg
    assert m["unobservable_joints"] == ["q6"]
    assert m["final_joint_error_deg"][5] == pytest.approx(-0.3, abs=1e-6)
    assert_allclose(m["final_joint_error_deg"][:5], 0.0, atol=0.01)
    on_disk = json.loads((out / "metrics.json").read_text())
    for key in (
        "settling_time_s",
        "overshoot_pct",
        "final_position_error_mm",
        "final_orientation_error_deg",
        "final_feature_error_px",
        "features_out_of_view_s",
        "stable",
        "wall_time_s",
        "sim_time_s",
    ):
        assert key in on_disk
    assert (out / "timeseries.csv").exists() and (out / "tool_pose.png").exists()


@pytest.mark.slow
def test_tool_scenario_1_with_the_constellation_corrects_joint_6(scene):
    """The reference scene's three off-axis markers: q6 is measured, so its 0.3 deg disturbance is rejected."""
    from vsdrake.scenarios.mimo import run

    m = run("tool-scenario-1", duration=2.0, scene=scene)
    print(
        f"\ntool-scenario-1, constellation: settling {m['settling_time_s']:.3f} s, overshoot {m['overshoot_pct']:.2f} %, "
        f"final position error {m['final_position_error_mm']:.4f} mm, full orientation error "
        f"{m['final_orientation_error_full_deg']:.4f} deg, joint errors {np.round(m['final_joint_error_deg'], 4)} deg"
    )
    assert m["stable"] and m["estimation_failures"] == 0
    assert m["unobservable_joints"] == []
    assert m["final_position_error_mm"] <= 1.0
    assert m["final_orientation_error_full_deg"] <= 0.1  # about the tool axis too
    assert m["settling_time_s"] < 0.3
    assert_allclose(m["final_joint_error_deg"], 0.0, atol=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tool-scenario-2", "tool-scenario-3"])
def test_start_out_of_view_near_wrist_singularity(name):
    """Table 7.1's scenario 2/3 start (IK: q5 ~ 0.01 deg), markers out of view, bumpless hand-over."""
    from vsdrake.scenarios.mimo import run

    m = run(name, duration=1.5)
    sw = m["switch_log"]
    print(
        f"\n{name}: settling {m['settling_time_s']:.3f} s (dissertation: < 1 s), overshoot {m['overshoot_pct']:.2f} %, "
        f"out of view {m['features_out_of_view_s']:.3f} s, switches {sw}, final position error "
        f"{m['final_position_error_mm']:.4f} mm, tool-axis error {m['final_orientation_error_deg']:.4f} deg, "
        f"sigma_min/sigma_1 min {m['sigma_min_normalised']['min']:.2e}, max DLS lambda {m['dls_damping']['max']}, "
        f"max q_feedback step {m['max_q_feedback_step_deg_per_log_sample']:.4f} deg/2 ms"
    )
    assert m["stable"]
    assert m["features_out_of_view_s"] > 0
    assert len(sw) == 1 and sw[0]["from"] == "estimated" and sw[0]["to"] == "measured"
    assert sw[0]["output_jump_px"] < 1e-9  # no step at the switch
    assert m["dls_damping"]["max"] == 0.01  # the start is inside sigma_th: fully damped
    assert m["max_q_feedback_step_deg_per_log_sample"] < 1.0
    assert m["settling_time_s"] < 1.0
    assert m["final_position_error_mm"] <= 1.0
    assert m["final_orientation_error_deg"] <= 0.1


@pytest.mark.slow
def test_sampled_switch_and_default_accuracy_match_the_continuous_reference():
    """The default (sampled switch, RK3 accuracy 1e-3) against the continuous witness-located switch
    at accuracy 1e-6, on tool-scenario-2 (out of view, one hand-over): the switch moves to the
    next controller sample (<= 2 ms later) and the tool trajectory agrees to 0.05 mm."""
    from vsdrake.diagrams.tool_system import simulate_tool
    from vsdrake.scenarios.mimo import tool_scenario

    duration = 0.6
    runs = {}
    for switch, accuracy in (("sampled", None), ("continuous", 1e-6)):
        sc = tool_scenario("tool-scenario-2", duration=duration, switch=switch)
        dut, series, _ = simulate_tool(sc, accuracy=accuracy)
        runs[switch] = (dut, series)
    d_s, d_c = runs["sampled"][0], runs["continuous"][0]
    t_s, t_c = d_s.switch.switch_log[0][0], d_c.switch.switch_log[0][0]
    print(f"\nswitch at {t_c:.5f} s (witness) vs {t_s:.3f} s (sampled)")
    assert len(d_s.switch.switch_log) == len(d_c.switch.switch_log) == 1
    assert 0.0 <= t_s - t_c <= 0.002 + 1e-9
    p = {
        k: (d.tool_model.X_VT @ forward_kinematics(s["tool_robot.state"][:, :6]))[:, :3, 3]
        for k, (d, s) in runs.items()
    }
    n = min(len(p["sampled"]), len(p["continuous"]))
    dev_mm = np.abs(p["sampled"][:n] - p["continuous"][:n]).max() * 1e3
    print(f"max tool-position deviation {dev_mm:.4f} mm over {duration} s")
    assert dev_mm < 0.05


@pytest.mark.slow
def test_model_mismatch_l2_90_percent():
    """Section 7.1.2: true L2 = 90 % of nominal, controller nominal: X steady-state error < 1 %."""
    from vsdrake.scenarios.mimo import run

    m = run("tool-scenario-1", duration=2.0, plant_tool_robot_scale={"L2": 0.9})
    print(
        f"\nL2 = 90 %: X error {m['steady_state_error_x_pct']:.4f} % (dissertation: < 1 % over 50-110 %), "
        f"position error {m['final_position_error_mm']:.3f} mm at 2 s"
    )
    assert m["stable"]
    assert m["steady_state_error_x_pct"] < 1.0


@pytest.mark.slow
def test_a_link_length_error_is_slow_to_remove_only_when_eq_6_34_damps_the_working_pose():
    """Errata X4. Read on the feature Jacobian (``dls_measure="features"``), eq. (6.34) damps the reference
    target, where the arm is far from any singularity: J_H's sigma_min / sigma_1 = 0.0057 lies inside the
    band (sigma_th + delta = 0.011), lambda = 0.0053, and the weakest channel runs at rho = 0.54 of its
    design gain. With the true L2 at 95 % (model features: a perfect camera) that loop is still removing
    the feedforward's error at 2 s (0.90 mm; 0.78-1.20 mm over the robustness table's link cases). Read on
    the arm's singularity measure (the default; 0.12 at the target), the target is undamped and the same
    error is gone (0.19 mm), as it is with the damping off altogether."""
    from vsdrake.scenarios.mimo import run

    error = {"plant_tool_robot_scale": {"L2": 0.95}}
    features = run("tool-scenario-1", dls_measure="features", **error)
    kinematic = run("tool-scenario-1", **error)
    off = run("tool-scenario-1", dls_lambda_max=0.0, **error)
    held = {
        k: m["max_position_error_last_0_5_s_mm"]
        for k, m in (("features", features), ("kinematic", kinematic), ("off", off))
    }
    print(
        f"\nL2 x 0.95, held over the last 0.5 s of 2 s: {held} mm; lambda at the end (features reading) "
        f"{features['dls_damping']['final']:.4f}, arm's measure {kinematic['dls_measure']['final']:.3f}"
    )
    assert features["dls_damping"]["final"] == pytest.approx(0.0053, abs=3e-4)  # eq. 6.34 at 0.0057
    assert kinematic["dls_measure"]["final"] == pytest.approx(0.1236, abs=1e-3)
    assert kinematic["dls_damping"]["max"] == 0.0 and off["dls_damping"]["max"] == 0.0
    assert held["features"] > 0.7
    assert held["kinematic"] < 0.3 and held["off"] < 0.3
    assert kinematic["stable"]


def test_dls_options_are_validated():
    for bad in (
        {"dls_lambda_max": -0.01},
        {"dls_delta": 0.0},
        {"dls_sigma_th": float("nan")},
        {"dls_lambda_max": "0.01"},
    ):
        with pytest.raises(ValueError, match=f"{next(iter(bad))} must be a finite number >= 0"):
            ToolScenario(q_start_deg=[0.0] * 6, **bad)


def test_unknown_length_is_rejected():
    from vsdrake.scenarios.mimo import tool_scenario

    with pytest.raises(ValueError, match="L9"):
        tool_scenario("tool-scenario-1", plant_tool_robot_scale={"L9": 0.9}).plant_tool_params


@pytest.mark.slow
def test_tool_scenario_1_rendered_features_converge_like_model_features(scene):
    """features="rendered": the loop closes through VTK renders of the inner loop's SceneGraph.

    The default camera path (1920 x 1080 at 30 fps, pixel-area integrated marker windows, the sphere fit,
    FramePrediction) against the analytic map with the same 30 fps frames and frame prediction, over 0.3 s.
    The logged features are the controller's: the latest frame carried to the sample by the encoders, so
    they are compared with the analytic map at the same sample.
    """
    from vsdrake.diagrams.tool_system import simulate_tool
    from vsdrake.scenarios.mimo import tool_metrics, tool_scenario

    duration = 0.3
    runs = {}
    for features in ("model", "rendered"):
        scenario = tool_scenario(
            "tool-scenario-1", duration=duration, scene=scene, camera_fps=30.0, frame_prediction=True
        )
        dut, series, wall = simulate_tool(scenario, features=features)
        runs[features] = (dut, series, tool_metrics(dut, series, scenario, wall))
    dut, series, m = runs["rendered"]
    _, series_model, m_model = runs["model"]
    rendered, model = series["image_features"], series_model["image_features"]
    feature_gap = np.abs(rendered - model)
    position_gap_mm = 1e3 * np.abs(series["tool_robot.state"][:, :6] - series_model["tool_robot.state"][:, :6]).max()
    print(
        f"\ntool-scenario-1, {duration} s, rendered features ({dut.rig_camera.width}x{dut.rig_camera.height}, "
        f"{dut.camera_fps:g} fps): final position error {m['final_position_error_mm']:.3f} mm (model features "
        f"{m_model['final_position_error_mm']:.3f} mm), settling {m['settling_time_s']:.3f} s (model "
        f"{m_model['settling_time_s']:.3f} s), rendered - model features max {feature_gap.max():.3f} px, "
        f"rms {np.sqrt(np.mean(feature_gap**2)):.3f} px, max joint gap to model run {position_gap_mm:.4f} mrad, "
        f"sim/wall {m['real_time_factor']:.3f} (model {m_model['real_time_factor']:.2f})"
    )
    assert m["stable"] and m["estimation_failures"] == 0
    assert m["switches"] == 0 and m["features_out_of_view_s"] == 0.0
    assert np.all(np.isfinite(rendered))
    # The two loops see the same features up to the detector's error (0.01-0.04 px per coordinate on the
    # benchmark poses) and the small trajectory difference it causes.
    assert np.sqrt(np.mean(feature_gap**2)) < 0.1
    assert feature_gap.max() < 0.5
    # and the closed loop follows the model-features run: same settling, same error after 0.3 s
    assert m["settling_time_s"] == pytest.approx(m_model["settling_time_s"], abs=0.01)
    assert m["final_position_error_mm"] == pytest.approx(m_model["final_position_error_mm"], abs=0.5)


@pytest.mark.slow
def test_passing_through_the_wrist_singularity(scene):
    """Start at q_target + [0, 0, 0, 0, -40, 0] deg (q5 = -2.6 deg): the wrist passes q5 = 0 on the way to
    q5 = 37.4 deg. No NaN, hbar keeps the branch (estimate = the true joints of the previous sample,
    joints 1-5, to 1e-9 deg: no flip), the feedback moves < 1 deg per update and every command stays
    finite. The wrist crosses q5 = 0 between two 2 ms updates (the feedforward turns it by 24 deg in the
    first one), so the nearest update sees the arm's singularity measure at the start, 0.013: just outside
    eq. (6.34)'s band (0.011), undamped, and still bounded. (J_H's own sigma_min / sigma_1 is < 0.011 all
    along; read on it, errata X4's first reading, the damping acts everywhere.)"""
    from vsdrake.diagrams.tool_system import simulate_tool
    from vsdrake.scenarios.mimo import tool_metrics

    q_t = np.rad2deg(scene.q_T_target())
    sc = ToolScenario(q_start_deg=list(q_t + [0, 0, 0, 0, -40, 0]), duration=0.5, scene=scene)
    dut, s, wall = simulate_tool(sc)
    m = tool_metrics(dut, s, sc, wall)
    q, q_est = s["tool_robot.state"][:, :6], s["q_estimate"]
    q5 = np.rad2deg(q[:, 4])
    assert q5.min() < 0 < q5.max()  # it does cross the singularity
    # a log sample shows the estimate made at the previous update, from the features of that instant
    assert np.rad2deg(np.abs(q_est[1:, :5] - q[:-1, :5])).max() < 1e-9
    assert m["max_q_feedback_step_deg_per_log_sample"] < 1.0
    assert m["sigma_min_normalised"]["min"] < 0.011
    assert m["dls_measure"]["min"] == pytest.approx(float(singularity_measure(np.deg2rad(sc.q_start_deg))), abs=1e-3)
    assert m["dls_measure"]["min"] < 0.02
    assert m["stable"] and m["estimation_failures"] == 0
    for key in ("tool_robot.q_ref", "q_feedback", "image_features"):
        assert np.all(np.isfinite(s[key])), key


@pytest.mark.slow
def test_rendered_hand_over_from_out_of_view(scene):
    """tool-scenario-2 through rendered images (30 fps): the markers enter the view at 1.4 ms, but the first
    frame that shows them is the one at 33.3 ms; the switch waits for a complete measurement and then hands
    over without a step. No NaN ever reaches the controller (review finding: a NaN offset never decayed)."""
    from vsdrake.diagrams.tool_system import simulate_tool
    from vsdrake.scenarios.mimo import tool_metrics, tool_scenario

    sc = tool_scenario("tool-scenario-2", duration=0.3, scene=scene)
    dut, s, wall = simulate_tool(sc, features="rendered")
    m = tool_metrics(dut, s, sc, wall)
    assert len(m["switch_log"]) == 1
    sw = m["switch_log"][0]
    frame = 1.0 / dut.camera_fps  # the default rendered camera: 30 fps, so the first frame with the markers is at 33 ms
    assert sw["to"] == "measured" and frame <= sw["t_s"] <= frame + 0.004 and sw["output_jump_px"] < 1e-9
    assert np.all(np.isfinite(s["image_features"])) and m["longest_markers_lost_s"] == 0.0
    assert m["stable"] and m["final_position_error_mm"] < 20.0  # measured 8.3 mm at 0.3 s (model: 4.4)


def _tip_heights_mm(dut, series, scene):
    """Height of the true tool tip above the bolt (the workpiece surface), mm, over the run."""
    X = scene.X_VT @ forward_kinematics(series["tool_robot.state"][:, :6], dut.plant_tool_params)
    tip = X[:, :3, 3] + scene.tool.length * X[:, :3, 2]
    X_target = scene.X_VT @ dut.X_TTe_target
    tip_target = X_target[:3, 3] + scene.tool.length * X_target[:3, 2]
    return (tip[:, 2] - tip_target[2]) * 1e3


@pytest.mark.slow
def test_an_approach_pose_keeps_the_tool_above_the_workpiece_with_a_long_link(scene):
    """With the true L4 5 % long, the feedforward (IK of the nominal model) drives the tip ~25 mm below the
    bolt's surface (the plant has no contact: in a cell, a crash, and through the camera I2 is hidden under
    the surface, errata V11 part 8). With ``approach_m = 0.05`` the feedforward aims 50 mm back along the
    tool axis and the visual feedback closes the rest: the tip stays within a few millimetres of the surface
    (measured 2.3 mm below it at worst: the feedback overshoots the 50 mm it closes by a few per cent, as
    tool-scenario-2's 6.6 % overshoot; a shaped final approach would remove that, not built) and still
    ends on the bolt."""
    from vsdrake.scenarios.mimo import tool_metrics, tool_scenario

    rows = {}
    for approach in (0.0, 0.05):
        sc = tool_scenario("tool-scenario-2", plant_tool_robot_scale={"L4": 1.05}, approach_m=approach)
        dut, s, wall = simulate_tool(sc)
        m = tool_metrics(dut, s, sc, wall)
        rows[approach] = (_tip_heights_mm(dut, s, sc.resolved_scene()).min(), m["max_position_error_last_0_5_s_mm"])
    print(f"\nlowest tip height above the surface (mm), held error (mm): {rows}")
    assert rows[0.0][0] < -20.0  # the dissertation's feedforward: below the surface
    assert rows[0.05][0] > -5.0
    assert rows[0.05][1] < 1.0


def test_approach_is_validated():
    with pytest.raises(ValueError, match=r"approach_m must be a distance in \[0, 0.5\] m"):
        ToolScenario(q_start_deg=[0.0] * 6, approach_m=-0.01)
