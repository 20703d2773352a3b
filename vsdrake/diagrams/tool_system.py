"""The MIMO tool-manipulation system of Figs. 2.5-2.6 / 6.3 as one Drake diagram.

camera robot: q_ref = q-bar_V (held)
tool robot:   q_ref = q_T0 + T_forward(s)[q_ff - q_T0] + q_feedback          (section 6.1.2, Fig. 6.4)
              q_ff  = IK(target)                                          (eq. 6.21)
              q_feedback = AdaptiveYoulaController(p_fed_back, p_desired)  (section 6.1.1, Fig. 6.3)
              p_fed_back = BumplessSwitch(measured H(q), estimated H(q_encoder + d_q), view margin)  (eq. 6.24)
both robots:  the inner loops of build_inner_loop (MultibodyPlant + feedback linearisation + Youla),
              with the joint disturbance d_q on the tool robot.

Features: ``"model"`` uses the analytic map H (CameraAndToolMap). ``"rendered"``
(FeaturesFromImages of the Vision issue) is not wired yet.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

from vsdrake.control.youla import feedforward_filter, to_linear_system
from vsdrake.diagrams.inner_loop import build_inner_loop
from vsdrake.kinematics import IRB4600, UnreachablePoseError, inverse_kinematics
from vsdrake.maps.mimo import ToolModel, h_map, tool_points_in_camera
from vsdrake.scenarios.scene import Scene, load_scene
from vsdrake.systems.adaptive import AdaptiveYoulaController
from vsdrake.systems.maps import CameraAndToolMap
from vsdrake.systems.switch import BumplessSwitch

__all__ = ["ToolScenario", "TargetError", "build_tool_system", "set_initial_conditions", "view_margin_px"]


class TargetError(ValueError):
    """The tool target cannot be reached or observed."""


@dataclass
class ToolScenario:
    """Parameters of a tool-manipulation run (Table 7.1, section 7.1.1).

    ``X_TTe_target`` is the tool-robot ee target in its base frame T-bar (default:
    the reference scene's target, tool vertical on the bolt).
    """

    q_start_deg: list[float]
    X_TTe_target: np.ndarray | None = None
    d_q_deg: list[float] = field(default_factory=lambda: [0.1, 0.5, 0.2, 0.3, -0.1, 0.3])
    zeta: float = 1.5
    omega_n: float = 10.0
    tau_in: float = 0.01
    tau_forward: float | None = None  # eq. (6.23): 0.1 tau_in
    controller_period: float = 0.002
    switch_time_constant: float = 0.05
    estimate: str = "features"
    duration: float = 2.0
    scene: Scene | None = None
    #: Robustness (section 7.1.2): the *true* tool robot's D-H lengths relative to nominal, e.g.
    #: {"L2": 0.9}. The plant and the measured features use them; the controller, IK,
    #: feature estimator and hbar keep the nominal model.
    plant_tool_robot_scale: dict | None = None

    @property
    def plant_tool_params(self):
        return IRB4600.scaled(**(self.plant_tool_robot_scale or {}))

    def __post_init__(self):
        q = np.asarray(self.q_start_deg, float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_start_deg must be 6 finite angles; got {self.q_start_deg!r}")
        d = np.asarray(self.d_q_deg, float)
        if d.shape != (6,) or not np.all(np.isfinite(d)):
            raise ValueError(f"d_q_deg must be 6 finite angles; got {self.d_q_deg!r}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"duration must be > 0 s; got {self.duration!r}")


def view_margin_px(p_C, camera) -> float:
    """Smallest signed distance (px) of any marker image to the image border; < 0 when out of view.

    Markers behind the camera or outside [min_depth, max_depth] give a negative margin
    (depth excess scaled by f_u, so the margin stays continuous at the depth limits).
    """
    p = np.atleast_2d(p_C)
    Z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        f = camera.project(p, allow_behind=True)
    lo = -0.5
    m_u = np.minimum(f[:, :2] - lo, camera.width - 0.5 - f[:, :2]).min(axis=1)
    m_v = np.minimum(f[:, 2] - lo, camera.height - 0.5 - f[:, 2])
    m_z = camera.f_u * np.minimum(Z - camera.min_depth, camera.max_depth - Z)
    m = np.minimum(np.minimum(m_u, m_v), m_z)
    m = np.where(Z > 0, m, -1e6)
    return float(np.nan_to_num(m, nan=-1e6).min())


class _ViewMargin(LeafSystem):
    """view_margin = :func:`view_margin_px` of the tool markers at q (>= 0 in view)."""

    def __init__(self, model: ToolModel):
        super().__init__()
        self._model = model
        self._q = self.DeclareVectorInputPort(name="q", size=6)
        self.DeclareVectorOutputPort("view_margin", BasicVector(1), self._calc_view_margin)

    def _calc_view_margin(self, context, output):
        p = tool_points_in_camera(self._q.Eval(context), self._model)
        output.SetAtIndex(0, view_margin_px(p, self._model.camera))


def _target_joints(X_TTe, q_start, params):
    try:
        return inverse_kinematics(X_TTe, q_prev=q_start, params=params)
    except UnreachablePoseError as exc:
        p = np.asarray(X_TTe)[:3, 3]
        raise TargetError(f"tool target at {np.round(p, 4).tolist()} m (tool-robot base frame) is outside the "
                          f"tool robot's workspace: {exc}") from exc


def build_tool_system(scenario: ToolScenario, meshcat=None, *, features: str = "model", inner_loop: str = "plant"):
    """Build the closed tool-manipulation system.

    .. pydrake_system::

        name: tool_system
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - tool_robot.q_ref
        - q_feedback
        - q_estimate
        - image_features
        - measured_features
        - desired_features
        - active_source
        - view_margin
        - sigma_min
        - damping

    Parameters
    ----------
    scenario : ToolScenario
    meshcat : Meshcat, optional
    features : {"model", "rendered"}
    inner_loop : {"plant"}
        The MultibodyPlant inner loops of :func:`build_inner_loop` (the only option so far).

    Returns
    -------
    Diagram named ``tool_system``, with attributes ``q_T_start``, ``q_T_target``,
    ``q_V``, ``tool_model``, ``controller`` and ``unobservable_joints`` (``[5]``: joint 6,
    driven by feedforward only when the tool markers are on its axis). Call
    :func:`set_initial_conditions` on a new context.

    Raises
    ------
    TargetError
        The target is outside the workspace, or no target marker is in view.
    NotImplementedError
        ``features="rendered"``.
    """
    if features == "rendered":
        raise NotImplementedError(
            "features='rendered' is not wired yet: it needs vsdrake.systems.vision.FeaturesFromImages "
            "(Vision issue) behind the same image_features/features_valid ports, and RgbdSensors on the inner "
            "loop's SceneGraph (build_inner_loop does not export its query port yet); use features='model'")
    if features != "model":
        raise ValueError(f"features must be 'model' or 'rendered'; got {features!r}")
    if inner_loop != "plant":
        raise ValueError(f"inner_loop must be 'plant'; got {inner_loop!r}")
    scene = scenario.scene or load_scene()
    q_V = scene.q_V_nominal()
    model = ToolModel.from_scene(scene, q_V=q_V)
    q0 = np.deg2rad(np.asarray(scenario.q_start_deg, float))
    X_target = scene.X_TTe_target if scenario.X_TTe_target is None else np.asarray(scenario.X_TTe_target, float)
    q_target = _target_joints(X_target, q0, IRB4600)
    p_target = tool_points_in_camera(q_target, model)
    if not np.all(model.camera.visible(p_target)):
        raise TargetError("the camera cannot see the tool markers at the target pose "
                          f"(visible: {model.camera.visible(p_target).tolist()}); no feature target is defined")
    p_desired = h_map(q_target, model)
    d_q = np.deg2rad(np.asarray(scenario.d_q_deg, float))

    true_params = scenario.plant_tool_params
    true_model = ToolModel.from_scene(scene, q_V=q_V, params=true_params)

    builder = DiagramBuilder()
    inner = builder.AddNamedSystem(
        "inner_loop", build_inner_loop(scene, meshcat, tau=scenario.tau_in, plant_tool_robot_params=true_params))
    src = lambda name, v: builder.AddNamedSystem(name, ConstantVectorSource(np.asarray(v, float)))  # noqa: E731
    builder.Connect(src("camera_q_ref", q_V).get_output_port(), inner.GetInputPort("camera_robot.q_ref"))
    builder.Connect(src("camera_d_q", np.zeros(6)).get_output_port(), inner.GetInputPort("camera_robot.d_q"))
    builder.Connect(src("tool_d_q", d_q).get_output_port(), inner.GetInputPort("tool_robot.d_q"))

    select_q = np.hstack([np.eye(6), np.zeros((6, 6))])
    q_true = builder.AddNamedSystem("tool_q", MatrixGain(select_q))
    builder.Connect(inner.GetOutputPort("tool_robot.state"), q_true.get_input_port())
    q_enc = builder.AddNamedSystem("tool_q_encoder", MatrixGain(np.hstack([np.zeros((6, 6)), np.eye(6)])))
    builder.Connect(inner.GetOutputPort("q_measured"), q_enc.get_input_port())

    measured = builder.AddNamedSystem("camera_and_tool_map", CameraAndToolMap(true_model))
    builder.Connect(q_true.get_output_port(), measured.GetInputPort("q"))
    estimated = builder.AddNamedSystem("feature_estimator", CameraAndToolMap(model))  # eq. (6.24)
    builder.Connect(q_enc.get_output_port(), estimated.GetInputPort("q"))
    margin = builder.AddNamedSystem("view_margin", _ViewMargin(true_model))
    builder.Connect(q_true.get_output_port(), margin.GetInputPort("q"))
    switch = builder.AddNamedSystem("bumpless_switch",
                                    BumplessSwitch(3 * model.n_points, scenario.switch_time_constant))
    builder.Connect(measured.GetOutputPort("image_features"), switch.GetInputPort("measured_features"))
    builder.Connect(estimated.GetOutputPort("image_features"), switch.GetInputPort("estimated_features"))
    builder.Connect(margin.GetOutputPort("view_margin"), switch.GetInputPort("view_margin"))

    controller = builder.AddNamedSystem("adaptive_youla_controller", AdaptiveYoulaController(
        model, q0, period=scenario.controller_period, zeta=scenario.zeta, omega_n=scenario.omega_n,
        tau_in=scenario.tau_in, estimate=scenario.estimate))
    desired = src("desired_features", p_desired)
    builder.Connect(switch.GetOutputPort("image_features"), controller.GetInputPort("image_features"))
    builder.Connect(desired.get_output_port(), controller.GetInputPort("desired_features"))
    # The switch always delivers a measurement or an estimate, so every fed-back feature is valid.
    builder.Connect(src("features_valid", np.ones(model.n_points)).get_output_port(),
                    controller.GetInputPort("features_valid"))
    builder.Connect(q_enc.get_output_port(), controller.GetInputPort("q"))

    # Feedforward (section 6.1.2): the step q_ff - q_T0 through T_forward, from rest at q_T0.
    t_fwd = builder.AddNamedSystem("t_forward", to_linear_system(
        feedforward_filter(scenario.tau_in, scenario.tau_forward), n_channels=6))
    builder.Connect(src("q_ff_step", q_target - q0).get_output_port(), t_fwd.get_input_port())
    q_ref = builder.AddNamedSystem("tool_q_ref", Adder(3, 6))
    builder.Connect(src("q_T_start", q0).get_output_port(), q_ref.get_input_port(0))
    builder.Connect(t_fwd.get_output_port(), q_ref.get_input_port(1))
    builder.Connect(controller.GetOutputPort("q_feedback"), q_ref.get_input_port(2))
    builder.Connect(q_ref.get_output_port(), inner.GetInputPort("tool_robot.q_ref"))

    for name in ("camera_robot.state", "tool_robot.state"):
        builder.ExportOutput(inner.GetOutputPort(name), name)
    builder.ExportOutput(q_ref.get_output_port(), "tool_robot.q_ref")
    for name in ("q_feedback", "q_estimate", "sigma_min", "damping"):
        builder.ExportOutput(controller.GetOutputPort(name), name)
    builder.ExportOutput(switch.GetOutputPort("image_features"), "image_features")
    builder.ExportOutput(switch.GetOutputPort("active_source"), "active_source")
    builder.ExportOutput(measured.GetOutputPort("image_features"), "measured_features")
    builder.ExportOutput(desired.get_output_port(), "desired_features")
    builder.ExportOutput(margin.GetOutputPort("view_margin"), "view_margin")
    diagram = builder.Build()
    diagram.set_name("tool_system")
    diagram.q_T_start, diagram.q_T_target, diagram.q_V = q0, q_target, q_V
    diagram.X_TTe_target = X_target
    diagram.tool_model = model
    diagram.plant_tool_params = true_params
    diagram.controller = controller
    diagram.switch = switch
    diagram.unobservable_joints = [5] if model.observable_rank == 5 else []
    return diagram


def set_initial_conditions(diagram, context) -> None:
    """Both robots at rest: camera robot at q-bar_V, tool robot at the scenario's start."""
    plant = diagram.GetSubsystemByName("inner_loop").GetSubsystemByName("plant")
    pc = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(pc, np.r_[diagram.q_V, diagram.q_T_start])
    plant.SetVelocities(pc, np.zeros(12))
