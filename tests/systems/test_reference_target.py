"""TrackedPrediction (the windows follow the last detection) and ReferenceTiedTarget (seed, average, stop)."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vsdrake.camera import ZED2
from vsdrake.maps.mimo import ToolModel, VisualModel, h_map, psi
from vsdrake.maps.references import mount_error_transform, target_markers_in_base
from vsdrake.models.scene import load_scene
from vsdrake.systems.maps import ReferenceTiedTarget
from vsdrake.systems.vision import TrackedPrediction


def test_tracked_prediction_falls_back_per_marker():
    system = TrackedPrediction(3)
    context = system.CreateDefaultContext()
    tracked = np.arange(9.0)
    tracked[3] = np.nan  # marker 2 tracked but NaN
    system.GetInputPort("tracked_features").FixValue(context, tracked)
    system.GetInputPort("tracked_valid").FixValue(context, [1.0, 1.0, 0.0])  # marker 3 lost
    system.GetInputPort("estimated_features").FixValue(context, 100 + np.arange(9.0))
    out = system.GetOutputPort("predicted_features").Eval(context)
    assert np.array_equal(out, [0, 1, 2, 103, 104, 105, 106, 107, 108])
    with pytest.raises(ValueError, match="n_points must be an integer >= 1"):
        TrackedPrediction(0)


def _target_diagram(num_frames, period=0.1):
    scene = load_scene()
    q_V, q_T = scene.q_V_nominal(), scene.q_T_target()
    visual = VisualModel.from_scene(scene)
    tool = ToolModel.from_scene(scene, q_V=q_V)
    E = mount_error_transform([2, 0, 0, 0, 0.2, 0])
    f_true = psi(q_V, replace(visual, X_EC=visual.X_EC @ E))
    target = ReferenceTiedTarget(
        scene.p_VR,
        target_markers_in_base(scene.X_VT @ scene.X_TTe_target, tool.markers),
        ZED2,
        h_map(q_T, tool),
        period,
        num_frames=num_frames,
    )
    builder = DiagramBuilder()
    builder.AddSystem(target)
    feats = builder.AddSystem(ConstantVectorSource(f_true))
    valid = builder.AddSystem(ConstantVectorSource(np.ones(3)))
    builder.Connect(feats.get_output_port(), target.GetInputPort("reference_features"))
    builder.Connect(valid.get_output_port(), target.GetInputPort("reference_valid"))
    diagram = builder.Build()
    return diagram, target, feats, f_true, h_map(q_T, replace(tool, X_VC=tool.X_VC @ E)), h_map(q_T, tool)


def test_reference_tied_target_seeds_then_averages_then_stops():
    diagram, target, feats, f_true, exact, model = _target_diagram(num_frames=3)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    tctx = target.GetMyContextFromRoot(ctx)
    # before Initialize: the model's target
    assert np.array_equal(target.GetOutputPort("desired_features").Eval(tctx), model)
    sim.Initialize()  # the seed frame: tracked, not averaged
    assert target.GetOutputPort("reference_frames").Eval(tctx)[0] == 0
    assert np.abs(target.GetOutputPort("desired_features").Eval(tctx) - exact).max() < 1e-8
    assert np.array_equal(target.GetOutputPort("tracked_valid").Eval(tctx), np.ones(3))
    # a biased reading after num_frames frames is never read
    sim.AdvanceTo(0.35)  # frames at 0.1, 0.2, 0.3 are averaged
    assert target.GetOutputPort("reference_frames").Eval(tctx)[0] == 3
    feats.get_mutable_source_value(feats.GetMyMutableContextFromRoot(ctx)).set_value(f_true + 5.0)
    sim.AdvanceTo(1.0)
    assert target.GetOutputPort("reference_frames").Eval(tctx)[0] == 3
    assert np.abs(target.GetOutputPort("desired_features").Eval(tctx) - exact).max() < 1e-8


def test_reference_tied_target_checks_its_arguments():
    scene = load_scene()
    with pytest.raises(ValueError, match="num_frames must be an integer >= 1"):
        ReferenceTiedTarget(scene.p_VR, np.zeros((3, 3)), ZED2, np.zeros(9), 0.1, num_frames=0)
    with pytest.raises(ValueError, match="fallback must hold 9 features"):
        ReferenceTiedTarget(scene.p_VR, np.zeros((3, 3)), ZED2, np.zeros(6), 0.1)


def test_each_reference_marker_is_tracked_from_the_frames_that_see_it():
    """The tool robot may hide R2 at the start and R3 at the target: each marker is averaged on its own."""
    diagram, target, feats, f_true, exact, model = _target_diagram(num_frames=2)
    valid_src = [s for s in diagram.GetSystems() if s is not feats and isinstance(s, ConstantVectorSource)][0]
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    tctx = target.GetMyContextFromRoot(ctx)
    set_valid = lambda v: valid_src.get_mutable_source_value(valid_src.GetMyMutableContextFromRoot(ctx)).set_value(  # noqa: E731
        np.asarray(v, float)
    )
    set_valid([1, 0, 1])  # R2 hidden at the start
    sim.Initialize()
    assert np.array_equal(target.GetOutputPort("desired_features").Eval(tctx), model)  # R2 never seen yet
    assert np.isnan(target.GetOutputPort("reference_rms_px").Eval(tctx)[0])
    set_valid([1, 1, 0])  # ... and R3 at the target
    sim.AdvanceTo(0.05)
    sim.AdvanceTo(0.15)  # the frame at 0.1 s seeds R2
    assert np.abs(target.GetOutputPort("desired_features").Eval(tctx) - exact).max() < 1e-8
    assert target.GetOutputPort("reference_rms_px").Eval(tctx)[0] < 1e-9
    assert target.GetOutputPort("reference_frames").Eval(tctx)[0] == 0  # R3 has only its seed
