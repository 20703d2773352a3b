"""The inner joint loop of Fig. 5.1 around the two-robot MultibodyPlant.

q_ref --(+)--> e --[Youla Gc (x) I]--> v --[FeedbackLinearization]--> u --> plant --> [q; q_dot]
         ^-(-)-- q + d_q <----------------------------------------------------'

Both robots are controlled by one 12-channel loop (camera robot joints first).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlant
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    Gain,
    MatrixGain,
    Multiplexer,
    SharedPointerSystem,
)

from vsdrake.control.youla import inner_loop_design
from vsdrake.diagrams.scene import CAMERA_ROBOT, TOOL_ROBOT, add_cell, add_robots_and_payloads
from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import IRB4600, RobotParameters
from vsdrake.models.irb4600 import IRB4600_ACTUATOR, IRB4600_INERTIA, ActuatorParameters, InertialParameters
from vsdrake.models.limits import JointLimits, resolve_limits
from vsdrake.models.scene import Scene, load_scene
from vsdrake.systems.governor import ReferenceGovernor
from vsdrake.systems.inner_loop import (
    ActuatorModel,
    ActuatorSaturation,
    FeedbackLinearization,
    joint_damping_vector,
)
from vsdrake.systems.linear import add_conditioned_controller, to_linear_system

#: The discrete-plant solvers of ``contact_approximation`` (Drake's names).
CONTACT_APPROXIMATIONS = ("tamsi", "sap", "similar", "lagged")
_APPROXIMATIONS = {
    "tamsi": DiscreteContactApproximation.kTamsi,
    "sap": DiscreteContactApproximation.kSap,
    "similar": DiscreteContactApproximation.kSimilar,
    "lagged": DiscreteContactApproximation.kLagged,
}
#: The discrete solvers that step the joint damping implicitly (SAP's; TAMSI's is explicit).
IMPLICIT_DAMPING = ("sap", "similar", "lagged")
#: How ``youla_period`` discretises the inner controller (python-control's ``c2d`` method).
YOULA_DISCRETIZATION = "tustin"

__all__ = [
    "scaled_inertia",
    "true_plant_options",
    "controller_model",
    "inner_controller",
    "InnerLoop",
    "add_inner_loop",
    "build_inner_loop",
]


def scaled_inertia(mass_scale: float, inertia: InertialParameters = IRB4600_INERTIA) -> InertialParameters:
    """Table A.1 inertial data with every link mass (and so every rotational inertia) scaled."""
    if not (np.isfinite(mass_scale) and mass_scale > 0):
        raise InvalidArgumentError(f"mass_scale must be a positive number; got {mass_scale}")
    return dataclasses.replace(
        inertia,
        masses=tuple(m * mass_scale for m in inertia.masses),
        moments=tuple(tuple(v * mass_scale for v in I) for I in inertia.moments),
    )


def true_plant_options(mass_scale: float = 1.0, rotor_inertia_scale: float = 1.0) -> dict:
    """The true plant's ``inertia`` and ``actuator`` options of :func:`~vsdrake.diagrams.loading.add_irb4600` (both
    robots): Table A.1's masses and Table A.4's rotor inertia J_a + J_g, scaled for robustness studies. The
    controller model keeps Table A.1 / A.4; ``add_inner_loop``'s ``actuator`` only feeds the ActuatorModel's
    electrical outputs."""
    if not (np.isfinite(rotor_inertia_scale) and rotor_inertia_scale > 0):
        raise InvalidArgumentError(f"plant_rotor_inertia_scale must be a positive number; got {rotor_inertia_scale}")
    actuator = dataclasses.replace(
        IRB4600_ACTUATOR, J_a=IRB4600_ACTUATOR.J_a * rotor_inertia_scale, J_g=IRB4600_ACTUATOR.J_g * rotor_inertia_scale
    )
    return {"inertia": scaled_inertia(mass_scale), "actuator": actuator}


def controller_model(
    scene: Scene,
    *,
    camera_robot_params: RobotParameters = IRB4600,
    tool_robot_params: RobotParameters = IRB4600,
    mass_scale: float = 1.0,
    third_marker: bool | None = None,
) -> MultibodyPlant:
    """The controller's own model of both robots and their payloads (finalized, continuous).

    With the defaults it equals the true plant's dynamics; ``mass_scale`` and the
    D-H parameters give a *perturbed* model for robustness tests.
    """
    plant = MultibodyPlant(0.0)
    add_robots_and_payloads(
        plant,
        Parser(plant),
        scene,
        camera_robot_params=camera_robot_params,
        tool_robot_params=tool_robot_params,
        third_marker=third_marker,
        inertia=scaled_inertia(mass_scale),
    )
    plant.Finalize()
    return plant


def inner_controller(tau: float, n_channels: int, *, time_period: float | None = None):
    """The corrected inner Youla controller Gc = (3 tau s + 1)/(tau^3 s + 3 tau^2) (x) I_n.

    See docs/errata.md: the printed eq. (5.17) is unstable. ``time_period``: discretised (Tustin) at
    this period (docs/performance.md), else continuous.
    """
    if time_period is None:
        return to_linear_system(inner_loop_design(tau).Gc, n_channels=n_channels)
    return to_linear_system(
        inner_loop_design(tau).Gc, n_channels=n_channels, time_period=time_period, discretization=YOULA_DISCRETIZATION
    )


def inner_feedthrough(tau: float) -> float:
    """D of the inner Gc, 3 / tau^2: v_applied - v over it is the realisable reference's correction."""
    return float(inner_controller(tau, 1).D()[0, 0])


@dataclasses.dataclass
class InnerLoop:
    """Handles of the inner loops added by :func:`add_inner_loop`.

    ``inputs`` and ``outputs`` map the port names of :func:`build_inner_loop`'s
    diagram (``camera_robot.q_ref``, ..., ``q_measured``) to the ports in the
    caller's builder. ``controller_model`` is the controller's own plant: the
    feedback linearisation holds a pointer to it, so :func:`add_inner_loop` adds a
    ``SharedPointerSystem`` holding it to the builder (the built diagram keeps it alive).
    """

    plant: MultibodyPlant
    scene_graph: object
    handles: object
    controller_model: MultibodyPlant
    inputs: dict
    outputs: dict


def add_inner_loop(
    builder,
    scene: Scene | None = None,
    meshcat=None,
    *,
    tau: float = 0.01,
    time_step: float = 0.0,
    plant_camera_robot_params: RobotParameters = IRB4600,
    plant_tool_robot_params: RobotParameters = IRB4600,
    controller_mass_scale: float = 1.0,
    plant_mass_scale: float = 1.0,
    plant_rotor_inertia_scale: float = 1.0,
    actuator: ActuatorParameters = IRB4600_ACTUATOR,
    feedback_linearization: str = "drake",
    limits: JointLimits | str | None = None,
    governed: tuple[str, ...] = (CAMERA_ROBOT, TOOL_ROBOT),
    contact_approximation: str = "sap",
    youla_period: float | None = None,
) -> InnerLoop:
    """Add the cell and both inner loops of :func:`build_inner_loop` to ``builder`` (nothing exported).

    Same parameters as :func:`build_inner_loop`. Use it to put more systems on the
    same SceneGraph (e.g. the stereo rig's RgbdSensors). Returns :class:`InnerLoop`.
    """
    if not (np.isfinite(tau) and tau > 0):
        raise InvalidArgumentError(f"tau must be > 0 s; got {tau}")
    scene = load_scene() if scene is None else scene
    if contact_approximation not in CONTACT_APPROXIMATIONS:
        raise InvalidArgumentError(
            f"contact_approximation must be one of {list(CONTACT_APPROXIMATIONS)}; got {contact_approximation!r}"
        )
    if youla_period is not None and not (np.isfinite(youla_period) and youla_period > 0):
        raise InvalidArgumentError(f"youla_period must be None (continuous) or > 0 s; got {youla_period!r}")
    plant, scene_graph, handles = add_cell(
        builder,
        scene,
        time_step=time_step,
        camera_robot_params=plant_camera_robot_params,
        tool_robot_params=plant_tool_robot_params,
        **true_plant_options(
            plant_mass_scale, plant_rotor_inertia_scale
        ),  # the true plant; the controller keeps its own
        finalize=False,
    )
    if time_step > 0:  # the discrete solver (the cell has no contact: it steps the damping and rotor inertia)
        plant.set_discrete_contact_approximation(_APPROXIMATIONS[contact_approximation])
        # Live output ports: the step is then a discrete update (with sampled ports it is an unrestricted one,
        # which Drake runs *before* the discrete updates of the same instant, so a discrete inner controller
        # would read q_{n+1} where its design reads q_n; tests/diagrams/test_integration.py).
        plant.SetUseSampledOutputPorts(False)
    plant.Finalize()
    n = plant.num_positions()
    model = controller_model(scene, mass_scale=controller_mass_scale)
    SharedPointerSystem.AddToBuilder(builder, model)  # the inverse dynamics points to it: the diagram owns it
    if model.num_positions() != n:
        raise InvalidArgumentError("controller model and plant disagree on the number of joints")

    if feedback_linearization not in ("drake", "python"):
        raise InvalidArgumentError(
            f"feedback_linearization must be 'drake' or 'python'; got {feedback_linearization!r}"
        )
    # e = q_ref - (q + d_q), all in C++ primitives (no Python callback in the loop).
    select_q = np.hstack([np.eye(n), np.zeros((n, n))])
    neg_q = builder.AddNamedSystem("negative_q", MatrixGain(-select_q))
    neg_dq = builder.AddNamedSystem("negative_d_q", Gain(-1.0, n))
    error = builder.AddNamedSystem("joint_error", Adder(3, n))
    measured = builder.AddNamedSystem("q_measured", Adder(2, n))
    pos_q = builder.AddNamedSystem("q", MatrixGain(select_q))
    arm_limits = resolve_limits(limits)
    if arm_limits is not None and arm_limits.speed.size != 6:
        raise InvalidArgumentError(f"limits must cover one arm's 6 joints; got {arm_limits.speed.size}")
    limits = None if arm_limits is None else arm_limits.tiled(2)  # both robots, camera robot first
    if youla_period is not None and limits is not None:
        raise InvalidArgumentError("youla_period (a discrete inner controller) needs limits=None (ideal actuators)")
    if limits is None:
        gc = builder.AddNamedSystem("youla_controller", inner_controller(tau, n, time_period=youla_period))
    else:  # conditioned against windup: its correction is the acceleration the saturation took away
        gc = add_conditioned_controller(builder, "youla_controller", inner_controller(tau, n))
    if feedback_linearization == "drake":
        fl = builder.AddNamedSystem(
            "feedback_linearization", InverseDynamics(model, InverseDynamics.InverseDynamicsMode.kInverseDynamics)
        )
        fl_state, fl_v, fl_u = fl.get_input_port(0), fl.get_input_port(1), fl.get_output_port(0)
    else:
        fl = builder.AddNamedSystem("feedback_linearization", FeedbackLinearization(model))
        fl_state, fl_v, fl_u = fl.GetInputPort("state"), fl.GetInputPort("virtual_input"), fl.GetOutputPort("actuation")
    motors = builder.AddNamedSystem("actuator_model", ActuatorModel(n, actuator))
    q_ref = builder.AddNamedSystem("q_ref_mux", Multiplexer([6, 6]))
    d_q = builder.AddNamedSystem("d_q_mux", Multiplexer([6, 6]))
    split = builder.AddNamedSystem("actuation_split", Demultiplexer([6, 6]))
    state = plant.get_state_output_port()

    if limits is None:
        builder.Connect(q_ref.get_output_port(0), error.get_input_port(0))
    else:  # each robot's joint references within its speed / acceleration / jerk limits (docs/limits.md)
        reference = builder.AddNamedSystem("q_reference_mux", Multiplexer([6, 6]))
        deviation = builder.AddNamedSystem("governor_deviation_mux", Multiplexer([6, 6]))
        measured_split = builder.AddNamedSystem("q_measured_split", Demultiplexer([6, 6]))
        command_split = builder.AddNamedSystem("q_ref_split", Demultiplexer([6, 6]))
        builder.Connect(measured.get_output_port(), measured_split.get_input_port(0))
        builder.Connect(q_ref.get_output_port(0), command_split.get_input_port(0))
        builder.Connect(reference.get_output_port(0), error.get_input_port(0))
        unknown = set(governed) - {CAMERA_ROBOT, TOOL_ROBOT}
        if unknown:
            raise InvalidArgumentError(
                f"governed names unknown robots {sorted(unknown)}; valid: {CAMERA_ROBOT}, {TOOL_ROBOT}"
            )
        for k, name in enumerate((CAMERA_ROBOT, TOOL_ROBOT)):
            if name not in governed:  # a reference the caller already keeps within the limits
                builder.Connect(command_split.get_output_port(k), reference.get_input_port(k))
                zero = builder.AddNamedSystem(f"{name}_no_deviation", ConstantVectorSource(np.zeros(6)))
                builder.Connect(zero.get_output_port(), deviation.get_input_port(k))
                continue
            governor = builder.AddNamedSystem(f"{name}_reference_governor", ReferenceGovernor(arm_limits, 6))
            builder.Connect(command_split.get_output_port(k), governor.GetInputPort("q_command"))
            builder.Connect(governor.GetOutputPort("q_reference"), reference.get_input_port(k))
            builder.Connect(measured_split.get_output_port(k), governor.GetInputPort("q_measured"))
            builder.Connect(governor.GetOutputPort("deviation"), deviation.get_input_port(k))
    builder.Connect(state, neg_q.get_input_port())
    builder.Connect(neg_q.get_output_port(), error.get_input_port(1))
    builder.Connect(d_q.get_output_port(0), neg_dq.get_input_port())
    builder.Connect(neg_dq.get_output_port(), error.get_input_port(2))
    builder.Connect(state, pos_q.get_input_port())
    builder.Connect(pos_q.get_output_port(), measured.get_input_port(0))
    builder.Connect(d_q.get_output_port(0), measured.get_input_port(1))
    builder.Connect(error.get_output_port(), gc.get_input_port() if limits is None else gc.error)
    v_port = gc.get_output_port() if limits is None else gc.output
    builder.Connect(v_port, fl_v)
    builder.Connect(state, fl_state)
    if time_step > 0 and contact_approximation in IMPLICIT_DAMPING:
        # The SAP-based discrete plants step the joint damping D implicitly, M (v_next - v) / dt = u - C v + g -
        # D v_next, so eq. (5.5)'s u = M v_cmd + C v - g + D v gives q_ddot = (M + dt D)^-1 M v_cmd over the step.
        # Adding dt D v_cmd gives q_ddot = v_cmd (eq. 5.6) again: the feedback linearisation of the stepped
        # plant. TAMSI steps the damping explicitly (measured: tests/diagrams/test_integration.py), so eq. (5.5)
        # is already exact for it.
        implicit = builder.AddNamedSystem(
            "discrete_damping_correction", MatrixGain(np.diag(time_step * joint_damping_vector(model)))
        )
        corrected = builder.AddNamedSystem("discrete_feedback_linearization", Adder(2, n))
        builder.Connect(v_port, implicit.get_input_port())
        builder.Connect(fl_u, corrected.get_input_port(0))
        builder.Connect(implicit.get_output_port(), corrected.get_input_port(1))
        fl_u = corrected.get_output_port()
    # Generalized forces (velocity order) go straight to the actuation inputs: valid because
    # the actuation matrix is the identity (one actuator per joint, camera robot first).
    if not np.array_equal(plant.MakeActuationMatrix(), np.eye(n)):
        raise InvalidArgumentError("the inner loop needs the plant's actuation matrix to be the identity")
    saturation = None
    if limits is not None:  # the drives saturate the command on its way to the plant
        saturation = builder.AddNamedSystem("actuator_saturation", ActuatorSaturation(limits, model))
        builder.Connect(fl_u, saturation.GetInputPort("actuation"))
        builder.Connect(state, saturation.GetInputPort("state"))
        builder.Connect(saturation.GetOutputPort("virtual_input_correction"), gc.correction)
        fl_u = saturation.GetOutputPort("actuation")
    builder.Connect(fl_u, split.get_input_port(0))
    for k, instance in enumerate((handles.camera_robot, handles.tool_robot)):
        builder.Connect(split.get_output_port(k), plant.get_actuation_input_port(instance))
    builder.Connect(fl_u, motors.GetInputPort("actuation"))
    builder.Connect(state, motors.GetInputPort("state"))

    inputs, outputs = {}, {}
    for k, name in enumerate((CAMERA_ROBOT, TOOL_ROBOT)):
        inputs[f"{name}.q_ref"] = q_ref.get_input_port(k)
        inputs[f"{name}.d_q"] = d_q.get_input_port(k)
    outputs[f"{CAMERA_ROBOT}.state"] = plant.get_state_output_port(handles.camera_robot)
    outputs[f"{TOOL_ROBOT}.state"] = plant.get_state_output_port(handles.tool_robot)
    outputs["actuation"] = fl_u
    for name in ("voltage", "current", "electrical_power"):
        outputs[name] = motors.GetOutputPort(name)
    outputs["q_measured"] = measured.get_output_port()
    if saturation is not None:
        # the realisable reference minus the tracked one, (v_applied - v) / D_in: the outer loops' conditioning input
        correction = builder.AddNamedSystem("reference_correction", Gain(1.0 / inner_feedthrough(tau), n))
        builder.Connect(saturation.GetOutputPort("virtual_input_correction"), correction.get_input_port())
        outputs["reference_correction"] = correction.get_output_port()
        outputs["q_reference"] = reference.get_output_port(0)
        outputs["governor_deviation"] = deviation.get_output_port(0)
        outputs["saturated"] = saturation.GetOutputPort("saturated")
        outputs["peak_voltage"] = saturation.GetOutputPort("peak_voltage")  # L di/dt included (eq. 3.100)
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        ).set_name("meshcat_visualizer")
    return InnerLoop(plant, scene_graph, handles, model, inputs, outputs)


def build_inner_loop(
    scene: Scene | None = None,
    meshcat=None,
    *,
    tau: float = 0.01,
    time_step: float = 0.0,
    plant_camera_robot_params: RobotParameters = IRB4600,
    plant_tool_robot_params: RobotParameters = IRB4600,
    controller_mass_scale: float = 1.0,
    plant_mass_scale: float = 1.0,
    plant_rotor_inertia_scale: float = 1.0,
    actuator: ActuatorParameters = IRB4600_ACTUATOR,
    feedback_linearization: str = "drake",
    limits: JointLimits | str | None = None,
    governed: tuple[str, ...] = (CAMERA_ROBOT, TOOL_ROBOT),
    contact_approximation: str = "sap",
    youla_period: float | None = None,
):
    """Both IRB 4600s, each joint under the feedback-linearised Youla loop of Fig. 5.1.

    .. pydrake_system::

        name: inner_loop
        input_ports:
        - camera_robot.q_ref
        - tool_robot.q_ref
        - camera_robot.d_q
        - tool_robot.d_q
        output_ports:
        - camera_robot.state
        - tool_robot.state
        - actuation
        - voltage
        - current
        - electrical_power
        - q_measured

    Parameters
    ----------
    scene : Scene, optional
        Default ``models/scene.yaml``.
    meshcat : Meshcat, optional
        Adds a ``MeshcatVisualizer``.
    tau : float
        Inner-loop time constant tau_in (s); section 5.1 uses 0.01.
    time_step : float
        0 for a continuous plant (error-controlled integration, most accurate),
        or a discrete plant period.
    plant_camera_robot_params, plant_tool_robot_params : RobotParameters
        The *true* robots' D-H lengths; the controller always uses the nominal lengths.
    plant_mass_scale, plant_rotor_inertia_scale : float
        The *true* plant's link masses (and inertias) and rotor inertias J_a + J_g relative to
        Table A.1 / A.4; the controller's model stays nominal (robustness studies).
    controller_mass_scale : float
        The controller model's link masses relative to the true ones (robustness).
    actuator : ActuatorParameters
        Motor data for the :class:`ActuatorModel` outputs.
    feedback_linearization : {"drake", "python"}
        ``"drake"`` uses Drake's C++ ``InverseDynamics`` (M(q) v + C q_dot - tau_g +
        joint damping, equal to :class:`FeedbackLinearization` to 1e-12; tested),
        ``"python"`` the reference :class:`FeedbackLinearization` LeafSystem (about
        10x slower to simulate: a Python callback per derivative evaluation).
    limits : {None, "ideal", "irb4600"} or JointLimits
        None / ``"ideal"``: the dissertation's unlimited actuators (the diagram is unchanged).
        Otherwise an :class:`~vsdrake.systems.inner_loop.ActuatorSaturation` between the feedback
        linearisation and the plant, the Youla controller conditioned against windup, and five more
        outputs: ``peak_voltage`` (the drives' largest armature |V| per joint so far, L di/dt included),
        ``saturated`` (1 per saturating joint), ``reference_correction`` ((v_applied - v) / D_in:
        the realisable minus the tracked reference, the outer loops' conditioning input; docs/limits.md),
        ``q_reference`` (what the inner loops track) and ``governor_deviation`` (q_reference - q_ref of the
        governed robots, 0 for the others).
    governed : tuple of robot names
        With limits: the robots whose ``q_ref`` passes through a
        :class:`~vsdrake.systems.governor.ReferenceGovernor` (the others' references must already be
        within the limits, e.g. a planned feedforward plus a ramped feedback, as the MIMO systems give).
    contact_approximation : {"sap", "tamsi", "similar", "lagged"}
        With ``time_step`` > 0: the discrete plant's solver. With the SAP-based ones the feedback
        linearisation adds ``time_step`` D v (D the joint damping, which they step implicitly; TAMSI
        explicitly), so the stepped plant's q_ddot is v (eq. 5.6) exactly.
    youla_period : float, optional
        The inner Youla controllers discretised (Tustin) at this period (s); None: continuous. Needs
        ``limits`` None.

    Returns
    -------
    Diagram
        Named ``"inner_loop"``. Every input must be connected or fixed; fix the
        ``*.d_q`` inputs to zeros when there is no disturbance.
    """
    builder = DiagramBuilder()
    loop = add_inner_loop(
        builder,
        scene,
        meshcat,
        tau=tau,
        time_step=time_step,
        plant_camera_robot_params=plant_camera_robot_params,
        plant_tool_robot_params=plant_tool_robot_params,
        controller_mass_scale=controller_mass_scale,
        plant_mass_scale=plant_mass_scale,
        plant_rotor_inertia_scale=plant_rotor_inertia_scale,
        actuator=actuator,
        feedback_linearization=feedback_linearization,
        limits=limits,
        governed=governed,
        contact_approximation=contact_approximation,
        youla_period=youla_period,
    )
    for name, port in loop.inputs.items():
        builder.ExportInput(port, name)
    for name, port in loop.outputs.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("inner_loop")
    return diagram
