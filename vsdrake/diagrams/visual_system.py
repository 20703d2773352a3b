"""The MIMO visual (camera-adjustment) system of Figs. 2.4 / 6.7 as one Drake diagram.

camera robot: q_ref = q_V0 + [T_forward(s)(q-bar_V - q_V0)] + q_feedback    (section 6.2.3; feedforward optional)
              q_feedback = AdaptiveYoulaController(Psi(q_V), Psi(q-bar_V))  (9x6, sections 6.2.1-6.2.2)
tool robot:   held at its start pose.
both robots:  the inner loops of build_inner_loop, with the joint disturbance d_q on the camera robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

from vsdrake.control.youla import feedforward_filter, to_linear_system
from vsdrake.diagrams.inner_loop import build_inner_loop
from vsdrake.maps.mimo import VisualModel, points_in_camera_visual, psi
from vsdrake.scenarios.scene import Scene, load_scene
from vsdrake.systems.adaptive import AdaptiveYoulaController
from vsdrake.systems.maps import CameraOnRobotMap

__all__ = ["VisualScenario", "build_visual_system", "set_initial_conditions", "simulate_visual"]


@dataclass
class VisualScenario:
    """Start offset of the camera robot from q-bar_V (deg), disturbance, design (section 7.2)."""

    q_start_offset_deg: list[float]
    d_q_deg: list[float] = field(default_factory=lambda: [0.0] * 6)
    feedforward: bool = True
    zeta: float = 1.5
    omega_n: float = 10.0
    tau_in: float = 0.01
    tau_forward: float | None = None
    controller_period: float = 0.002
    q_T_deg: list[float] | None = None  # tool robot pose (default: the scene's tool target)
    duration: float = 3.0
    scene: Scene | None = None

    def __post_init__(self):
        for name in ("q_start_offset_deg", "d_q_deg"):
            v = np.asarray(getattr(self, name), float)
            if v.shape != (6,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{name} must be 6 finite angles; got {getattr(self, name)!r}")


def build_visual_system(scenario: VisualScenario, meshcat=None, *, features: str = "model"):
    """Build the closed visual system.

    .. pydrake_system::

        name: visual_system
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - camera_robot.q_ref
        - q_feedback
        - image_features
        - desired_features
        - features_valid
        - sigma_min
        - damping

    Raises
    ------
    ValueError
        A reference marker is not in view at the start or at q-bar_V (no estimate possible).
    NotImplementedError
        ``features="rendered"``.
    """
    if features == "rendered":
        raise NotImplementedError("features='rendered' needs vsdrake.systems.vision.FeaturesFromImages "
                                  "(Vision issue); use features='model'")
    if features != "model":
        raise ValueError(f"features must be 'model' or 'rendered'; got {features!r}")
    scene = scenario.scene or load_scene()
    model = VisualModel.from_scene(scene)
    q_bar = scene.q_V_nominal()
    q0 = q_bar + np.deg2rad(np.asarray(scenario.q_start_offset_deg, float))
    for label, q in (("start", q0), ("target q-bar_V", q_bar)):
        vis = model.camera.visible(points_in_camera_visual(q, model))
        if not np.all(vis):
            raise ValueError(f"reference markers R1..R3 not all in view at the {label} pose (visible: {vis.tolist()})"
                             "; phi cannot estimate the camera pose")
    q_T = scene.q_T_target() if scenario.q_T_deg is None else np.deg2rad(np.asarray(scenario.q_T_deg, float))

    builder = DiagramBuilder()
    inner = builder.AddNamedSystem("inner_loop", build_inner_loop(scene, meshcat, tau=scenario.tau_in))
    src = lambda name, v: builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(v, float)))  # noqa: E731
    builder.Connect(src("tool_q_ref", q_T).get_output_port(), inner.GetInputPort("tool_robot.q_ref"))
    builder.Connect(src("tool_d_q", np.zeros(6)).get_output_port(), inner.GetInputPort("tool_robot.d_q"))
    builder.Connect(src("camera_d_q", np.deg2rad(scenario.d_q_deg)).get_output_port(),
                    inner.GetInputPort("camera_robot.d_q"))
    q_sel = builder.AddNamedSystem("camera_q", MatrixGain(np.hstack([np.eye(6), np.zeros((6, 6))])))
    builder.Connect(inner.GetOutputPort("camera_robot.state"), q_sel.get_input_port())
    fmap = builder.AddNamedSystem("camera_on_robot_map", CameraOnRobotMap(model))
    builder.Connect(q_sel.get_output_port(), fmap.GetInputPort("q"))
    controller = builder.AddNamedSystem("adaptive_youla_controller", AdaptiveYoulaController(
        model, q0, period=scenario.controller_period, zeta=scenario.zeta, omega_n=scenario.omega_n,
        tau_in=scenario.tau_in))
    desired = src("desired_features", psi(q_bar, model))
    builder.Connect(fmap.GetOutputPort("image_features"), controller.GetInputPort("image_features"))
    builder.Connect(fmap.GetOutputPort("features_valid"), controller.GetInputPort("features_valid"))
    builder.Connect(desired.get_output_port(), controller.GetInputPort("desired_features"))
    builder.Connect(q_sel.get_output_port(), controller.GetInputPort("q"))
    q_ref = builder.AddNamedSystem("camera_q_ref", Adder(3, 6))
    builder.Connect(src("q_V_start", q0).get_output_port(), q_ref.get_input_port(0))
    step = (q_bar - q0) if scenario.feedforward else np.zeros(6)
    t_fwd = builder.AddNamedSystem("t_forward", to_linear_system(
        feedforward_filter(scenario.tau_in, scenario.tau_forward), n_channels=6))
    builder.Connect(src("q_ff_step", step).get_output_port(), t_fwd.get_input_port())
    builder.Connect(t_fwd.get_output_port(), q_ref.get_input_port(1))
    builder.Connect(controller.GetOutputPort("q_feedback"), q_ref.get_input_port(2))
    builder.Connect(q_ref.get_output_port(), inner.GetInputPort("camera_robot.q_ref"))
    for name in ("camera_robot.state", "tool_robot.state"):
        builder.ExportOutput(inner.GetOutputPort(name), name)
    builder.ExportOutput(q_ref.get_output_port(), "camera_robot.q_ref")
    for name in ("q_feedback", "sigma_min", "damping"):
        builder.ExportOutput(controller.GetOutputPort(name), name)
    builder.ExportOutput(fmap.GetOutputPort("image_features"), "image_features")
    builder.ExportOutput(fmap.GetOutputPort("features_valid"), "features_valid")
    builder.ExportOutput(desired.get_output_port(), "desired_features")
    diagram = builder.Build()
    diagram.set_name("visual_system")
    diagram.q_V_start, diagram.q_V_target, diagram.q_T = q0, q_bar, q_T
    diagram.visual_model, diagram.controller = model, controller
    return diagram


def set_initial_conditions(diagram, context) -> None:
    plant = diagram.GetSubsystemByName("inner_loop").GetSubsystemByName("plant")
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(pc, np.r_[diagram.q_V_start, diagram.q_T])
    plant.SetVelocities(pc, np.zeros(12))


def simulate_visual(scenario: VisualScenario, *, log_period: float = 0.002, accuracy: float = 1e-4):
    """Simulate; return (diagram, series, wall time)."""
    import time

    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import LogVectorOutput

    dut = build_visual_system(scenario)
    builder = DiagramBuilder()
    sys = builder.AddNamedSystem("visual_system", dut)
    names = ("camera_robot.state", "q_feedback", "image_features", "desired_features", "features_valid",
             "sigma_min", "damping")
    logs = {n: LogVectorOutput(sys.GetOutputPort(n), builder, log_period) for n in names}
    root = builder.Build()
    context = root.CreateDefaultContext()
    set_initial_conditions(dut, context)
    simulator = Simulator(root, context)
    simulator.get_mutable_integrator().set_target_accuracy(accuracy)
    simulator.Initialize()
    wall0 = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    wall = time.perf_counter() - wall0
    series = {"t": logs["camera_robot.state"].FindLog(context).sample_times().copy()}
    for n, log in logs.items():
        series[n] = log.FindLog(context).data().T.copy()
    return dut, series, wall
