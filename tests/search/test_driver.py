"""The search inside a Drake diagram: the LeafSystems, the driver on an ideal robot, and the driver
moving the simulated camera robot through the inner loop (fast and rendered N)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain
from pydrake.systems.sensors import ImageRgba8U

from vsdrake.camera import ZED2
from vsdrake.diagrams.search import build_camera_search, make_problem, simulate_camera_search
from vsdrake.kinematics import forward_kinematics
from vsdrake.search.algorithm import CameraSearch, FieldEnvironment, SearchConfig, dissertation_field, run_search
from vsdrake.search.energy import unit_response
from vsdrake.systems.search import CameraSearchDriver, FieldNoiseLevel, NoiseLevelEstimator, PicturesNeeded
from vsdrake.vision import add_image_noise


# -- the thin systems ------------------------------------------------------------------
def test_pictures_needed_system():
    dut = PicturesNeeded(sigma_target=1.0)
    ctx = dut.CreateDefaultContext()
    dut.GetInputPort("noise_sigma").FixValue(ctx, [3.05])
    assert dut.GetOutputPort("pictures_needed").Eval(ctx)[0] == 10  # ceil(3.05^2 = 9.3025)
    dut.GetInputPort("noise_sigma").FixValue(ctx, [0.0])
    assert dut.GetOutputPort("pictures_needed").Eval(ctx)[0] == 1  # at least one picture
    with pytest.raises(ValueError, match="sigma_target must be a finite number > 0"):
        PicturesNeeded(0.0)


def test_field_noise_level_system(coarse_space):
    field = dissertation_field(coarse_space.nodes)
    dut = FieldNoiseLevel(field)
    ctx = dut.CreateDefaultContext()
    p = coarse_space.nodes[7]
    dut.GetInputPort("camera_position").FixValue(ctx, p)
    assert_allclose(dut.GetOutputPort("noise_sigma").Eval(ctx)[0], field.sigma(p), rtol=1e-15)
    bad = FieldNoiseLevel(lambda P: -np.ones(len(P)))
    ctx = bad.CreateDefaultContext()
    bad.GetInputPort("camera_position").FixValue(ctx, p)
    with pytest.raises(ValueError, match="invalid sigma -1.0"):
        bad.GetOutputPort("noise_sigma").Eval(ctx)
    with pytest.raises(TypeError, match="NoiseField or a callable"):
        FieldNoiseLevel("dissertation")


def test_noise_level_estimator_system():
    camera = ZED2.scaled(320, 180)
    dut = NoiseLevelEstimator(camera, {"weak_texture": False})
    ctx = dut.CreateDefaultContext()
    flat = np.full((180, 320, 3), 120, np.uint8)
    for k, name in enumerate(("left_rgb_image", "right_rgb_image")):
        img = ImageRgba8U(320, 180)
        img.mutable_data[:, :, :3] = add_image_noise(flat, 6.0, np.random.default_rng(k))
        img.mutable_data[:, :, 3] = 255
        dut.GetInputPort(name).FixValue(ctx, AbstractValue.Make(img))
    # eq. (1.1) noise of sigma = 6, rounded to 8 bits: sqrt(36 + 1/12) (errata V6)
    assert_allclose(dut.GetOutputPort("noise_sigma").Eval(ctx)[0], np.hypot(6.0, 12**-0.5), rtol=0.015)


# -- the driver on an ideal robot (q = q_ref at once) -----------------------------------
class _NodeLookup(LeafSystem):
    """Test double of the measurement chain: N of the node whose q equals the robot's q."""

    def __init__(self, q_nodes, N):
        super().__init__()
        self._q, self._N = np.asarray(q_nodes), np.asarray(N)
        self._state = self.DeclareVectorInputPort("state", 12)
        self.DeclareVectorOutputPort("pictures_needed", 1, self._calc)

    def _calc(self, context, output):
        q = self._state.Eval(context)[:6]
        output.SetFromVector([float(self._N[np.argmin(np.abs(self._q - q).max(axis=1))])])


def _ideal_robot_diagram(search, q_nodes, N, **driver_options):
    builder = DiagramBuilder()
    driver = builder.AddNamedSystem("driver", CameraSearchDriver(search, q_nodes, **driver_options))
    robot = builder.AddNamedSystem("ideal_robot", MatrixGain(np.vstack([np.eye(6), np.zeros((6, 6))])))
    lookup = builder.AddNamedSystem("lookup", _NodeLookup(q_nodes, N))
    builder.Connect(driver.GetOutputPort("q_ref"), robot.get_input_port())
    builder.Connect(robot.get_output_port(), driver.GetInputPort("state"))
    builder.Connect(robot.get_output_port(), lookup.GetInputPort("state"))
    builder.Connect(lookup.GetOutputPort("pictures_needed"), driver.GetInputPort("pictures_needed"))
    builder.ExportOutput(driver.GetOutputPort("search_done"), "search_done")
    return builder.Build(), driver


def _simulate_until_done(diagram, t_max):
    sim = Simulator(diagram)
    done = diagram.GetOutputPort("search_done")
    sim.set_monitor(
        lambda c: EventStatus.ReachedTermination(diagram, "done") if done.Eval(c)[0] else EventStatus.DidNothing()
    )
    sim.AdvanceTo(t_max)
    return sim.get_context()


@pytest.mark.parametrize("tie_break", ["random", "first"])
def test_driver_on_an_ideal_robot_replays_the_library_search(space, calibrated_E, tie_break):
    env = FieldEnvironment(space.nodes, dissertation_field(space.nodes), 1.0)
    start = int(np.argmin(np.linalg.norm(space.nodes - space.nodes.mean(0), axis=1)))
    cfg = SearchConfig(E_bound=12.0, E_T=1.0, seed=4, tie_break=tie_break)
    lib = run_search(space.nodes, calibrated_E, env, cfg, start=start)
    search = CameraSearch(space.nodes, calibrated_E, cfg, start=start)
    diagram, driver = _ideal_robot_diagram(search, space.q, env.N, period=0.01)
    ctx = _simulate_until_done(diagram, 2.0)
    dut = driver.result(ctx)
    assert dut.path == lib.path and len(lib.path) >= 35  # 25 mm grid: 34-38 moves
    assert dut.pictures == lib.pictures and dut.skipped_initial == lib.skipped_initial
    assert_allclose(dut.energy_remaining, lib.energy_remaining, rtol=0, atol=1e-12)
    arrivals = np.array(driver.log(ctx).arrivals)
    assert_allclose(np.diff(arrivals[:, 0]), 0.01, atol=1e-9)  # one move per update: the ideal robot is there at once


def test_driver_bad_input(coarse_space, coarse_E):
    cfg = SearchConfig()
    search = CameraSearch(coarse_space.nodes, coarse_E, cfg)
    with pytest.raises(TypeError, match="CameraSearch"):
        CameraSearchDriver("search", coarse_space.q)
    with pytest.raises(ValueError, match=r"q_nodes must be a finite \(82, 6\) array"):
        CameraSearchDriver(search, coarse_space.q[:5])
    with pytest.raises(ValueError, match="period must be a finite number > 0"):
        CameraSearchDriver(search, coarse_space.q, period=0.0)
    with pytest.raises(ValueError, match="q_tolerance must be a finite number > 0"):
        CameraSearchDriver(search, coarse_space.q, q_tolerance=-1e-6)
    # a measurement chain that reports 0 pictures
    diagram, _ = _ideal_robot_diagram(search, coarse_space.q, np.zeros(len(coarse_space.q)))
    with pytest.raises(ValueError, match="pictures_needed must be an integer >= 1; got 0.0"):
        Simulator(diagram).AdvanceTo(0.01)
    # a robot that never gets there
    builder = DiagramBuilder()
    driver = builder.AddSystem(CameraSearchDriver(search, coarse_space.q, max_move_time=0.05))
    stuck = builder.AddSystem(ConstantVectorSource(np.r_[coarse_space.q[search.start] + 0.1, np.zeros(6)]))
    ones = builder.AddSystem(ConstantVectorSource([5.0]))
    builder.Connect(stuck.get_output_port(), driver.GetInputPort("state"))
    builder.Connect(ones.get_output_port(), driver.GetInputPort("pictures_needed"))
    with pytest.raises(RuntimeError, match="did not settle at node 0 within 0.05 s"):
        Simulator(builder.Build()).AdvanceTo(0.2)


def test_search_protocol_errors(coarse_space, coarse_E):
    search = CameraSearch(coarse_space.nodes, coarse_E, SearchConfig())
    state = search.begin(5)
    with pytest.raises(RuntimeError, match="no move is pending"):
        search.arrive(state, 3)
    node = search.decide(state)
    with pytest.raises(RuntimeError, match=f"move to node {node} has not been completed"):
        search.decide(state)
    with pytest.raises(ValueError, match=f"pictures at node {node} must be an integer >= 1; got 2.5"):
        search.arrive(state, 2.5)
    with pytest.raises(ValueError, match="start must index a node"):
        CameraSearch(coarse_space.nodes, coarse_E, SearchConfig(), start=82)
    with pytest.raises(TypeError, match="SearchConfig"):
        CameraSearch(coarse_space.nodes, coarse_E, {"E_bound": 12})


# -- the driver on the simulated cell -----------------------------------------------------
@pytest.fixture(scope="module")
def coarse_problem():
    # 50 mm grid (51 nodes), the two-minima field; 10 moves after the four initial nodes
    return make_problem(resolution=0.05, max_iterations=10)


def _predicted_arrival(q_a, q_b, q_tol, v_tol, tau, period):
    """First driver update after which every joint of T(s) = (3 tau s + 1)/(tau s + 1)^3 stays in the band."""
    t = np.arange(0.0, 1.0, 1e-5)
    q, qd, _ = unit_response(t, tau)
    d = np.abs(np.asarray(q_b) - np.asarray(q_a))
    out = (np.abs(q - 1)[:, None] * d > q_tol) | (np.abs(qd)[:, None] * d > v_tol)
    t_in = t[np.nonzero(out.any(axis=1))[0][-1] + 1]
    return np.ceil(t_in / period - 1e-9) * period


def test_diagram_search_agrees_with_the_library_search(coarse_problem):
    p = coarse_problem
    lib = run_search(p.nodes, p.energy, FieldEnvironment(p.nodes, p.field, p.sigma_target), p.config, start=p.start)
    run = simulate_camera_search(build_camera_search(p), max_time=10.0)
    dut = run.result
    print(f"\n{len(dut.path) - 1} moves in {run.sim_time:.3f} s simulated ({run.wall_time:.1f} s wall)")
    assert dut.path == lib.path and dut.pictures == lib.pictures  # same seed -> same nodes, same N
    # start, the initial nodes (node 0, the far flipped-wrist corner, is out of the energy budget), 10
    # iterations and the return to the best explored node
    assert lib.skipped_initial == [0] and len(lib.path) == 1 + 3 + 10 + 1 and lib.path[-1] in lib.path[:-1]
    assert_allclose(dut.energy_remaining, lib.energy_remaining, atol=1e-12)
    a = run.arrivals
    assert (a[:, 2] <= 1e-6).all() and (a[:, 3] <= 1e-4).all()  # settled in the band at every measurement
    assert a[:, 4].max() <= 5e-6  # camera within 5 um of the node when N was taken (measured <= 1.9 um)
    # each move takes what the inner loop's T(s) predicts, to the driver's 5 ms period
    q = p.q[np.array(dut.path)]
    predicted = [_predicted_arrival(q[k], q[k + 1], 1e-6, 1e-4, 0.01, 0.005) for k in range(len(q) - 1)]
    assert_allclose(np.diff(a[:, 0]), predicted, atol=0.0051)


def test_rendered_diagram_measures_n_like_the_field(coarse_problem):
    p = coarse_problem.with_config(max_iterations=2)
    fast = FieldEnvironment(p.nodes, p.field, p.sigma_target)
    run = simulate_camera_search(build_camera_search(p, mode="rendered", camera=ZED2.scaled(320, 180)), max_time=5.0)
    nodes = sorted(run.result.explored)
    N_r = np.array([run.result.explored[k] for k in nodes])
    N_f = fast.N[nodes]
    print("\nrendered", N_r.tolist(), "field", N_f.tolist())
    assert len(nodes) == 6  # start, 3 initial (one skipped), 2 iterations
    assert np.all(np.abs(N_r - N_f) <= 1 + 0.04 * N_f)  # the tolerance of test_environment.py


def test_camera_position_is_forward_kinematics(coarse_problem):
    h = build_camera_search(coarse_problem)
    diagram = h.diagram
    ctx = diagram.CreateDefaultContext()
    for k in (0, 20, 50):
        h.plant.SetPositions(h.plant.GetMyMutableContextFromRoot(ctx), np.r_[coarse_problem.q[k], h.q_tool])
        X_VE = forward_kinematics(coarse_problem.q[k])
        p_VC = X_VE[:3, 3] + 0.017 * X_VE[:3, 2]  # X_EC = translation(0, 0, L_CE), eq. (3.120)
        assert_allclose(diagram.GetOutputPort("camera_position").Eval(ctx), p_VC, atol=1e-9)
        assert_allclose(p_VC, coarse_problem.nodes[k], atol=1e-9)


def test_build_bad_input(coarse_problem):
    with pytest.raises(ValueError, match=r"mode must be one of \['fast', 'rendered'\]"):
        build_camera_search(coarse_problem, mode="magic")
    with pytest.raises(TypeError, match="SearchProblem"):
        build_camera_search({"nodes": []})
    from dataclasses import replace

    with pytest.raises(TypeError, match="rendered mode needs a NoiseField"):
        build_camera_search(replace(coarse_problem, field=lambda P: np.ones(len(P))), mode="rendered")
