"""Inner joint loop blocks of Fig. 5.1: feedback linearisation and the DC-motor model.

The feedback linearisation takes M(q) and h(q, q_dot) from a MultibodyPlant
(``CalcMassMatrix``, ``CalcBiasTerm``, ``CalcGravityGeneralizedForces`` and the
plant's joint damping), never retyped. The plant it uses may be a *perturbed*
model of the true one (robustness tests).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from vsdrake.errors import InvalidArgumentError
from vsdrake.models.irb4600 import IRB4600_ACTUATOR, ActuatorParameters, motor_electrics
from vsdrake.models.limits import JointLimits, holding_current, saturate_motor

__all__ = [
    "FeedbackLinearization",
    "ActuatorModel",
    "ActuatorSaturation",
    "SaturatedJoint",
    "joint_damping_vector",
    "motor_electrics",
]


def joint_damping_vector(plant) -> np.ndarray:
    """Viscous damping per generalized velocity, read from the plant's joints (N m s/rad)."""
    d = np.zeros(plant.num_velocities())
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities() == 0:
            continue
        d[joint.velocity_start() : joint.velocity_start() + joint.num_velocities()] = joint.default_damping_vector()
    return d


class FeedbackLinearization(LeafSystem):
    """u = M(q) v + h(q, q_dot), eq. (5.5), so that q_ddot = v (eq. 5.6) on the nominal model.

    .. pydrake_system::

        name: FeedbackLinearization
        input_ports:
        - state
        - virtual_input
        output_ports:
        - actuation

    ``state`` is the plant state [q; v] (all generalized coordinates of
    ``model``), ``virtual_input`` the commanded joint accelerations v, and
    ``actuation`` the plant's actuation vector (ordered like the plant's
    actuation input port). M includes the actuators' reflected inertia
    (``JointActuator`` rotor inertia x gear ratio^2, eq. 3.112's J), and h the
    Coriolis/centrifugal term, gravity and the joint damping (B N^2, eq. 3.112's
    B/r; docs/errata.md D3).

    Parameters
    ----------
    model : MultibodyPlant
        Finalized plant used as the controller's model: the true plant or a
        perturbed copy with the same generalized coordinates and actuators.
    """

    def __init__(self, model):
        super().__init__()
        if not model.is_finalized():
            raise InvalidArgumentError("FeedbackLinearization needs a finalized MultibodyPlant as its model")
        self._model = model
        self._model_context = model.CreateDefaultContext()
        nq, nv, nu = model.num_positions(), model.num_velocities(), model.num_actuators()
        if nq != nv:
            raise InvalidArgumentError(f"the model must have nq == nv (revolute joints only); got nq={nq}, nv={nv}")
        B = model.MakeActuationMatrix()
        if B.shape != (nv, nu) or not np.allclose(np.abs(B).sum(axis=1), 1.0):
            raise InvalidArgumentError("every generalized velocity of the model needs exactly one actuator")
        self._B_pinv = np.linalg.pinv(B)
        self._damping = joint_damping_vector(model)
        self._nq = nq
        self._state_port = self.DeclareVectorInputPort("state", 2 * nq)
        self._v_port = self.DeclareVectorInputPort("virtual_input", nv)
        self.DeclareVectorOutputPort("actuation", BasicVector(nu), self._calc_actuation)

    def _calc_actuation(self, context, output):
        x = self._state_port.Eval(context)
        v_cmd = self._v_port.Eval(context)
        m, mc = self._model, self._model_context
        m.SetPositionsAndVelocities(mc, x)
        M = m.CalcMassMatrix(mc)
        Cv = m.CalcBiasTerm(mc)
        tau_g = m.CalcGravityGeneralizedForces(mc)
        # h = C(q, q_dot) q_dot + g(q) + D q_dot (eq. 5.4); Drake's tau_g is the *applied* gravity force.
        tau = M @ v_cmd + Cv - tau_g + self._damping * x[self._nq :]
        output.SetFromVector(self._B_pinv @ tau)


class ActuatorModel(LeafSystem):
    """DC motor voltage, current and electrical power of every joint (Table A.4).

    .. pydrake_system::

        name: ActuatorModel
        input_ports:
        - actuation
        - state
        output_ports:
        - voltage
        - current
        - electrical_power

    Integrate ``electrical_power`` for chapter 4's energy E = sum int V I dt (eq. 4.19).
    """

    def __init__(self, n: int, actuator: ActuatorParameters = IRB4600_ACTUATOR):
        super().__init__()
        self._n = n
        self._actuator = actuator
        self._u_port = self.DeclareVectorInputPort("actuation", n)
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        inputs = {self.input_port_ticket(p.get_index()) for p in (self._u_port, self._state_port)}
        for name, k in (("voltage", 0), ("current", 1), ("electrical_power", 2)):  # functions of the inputs alone
            self.DeclareVectorOutputPort(
                name, BasicVector(n), lambda c, o, k=k: self._calc(c, o, k), prerequisites_of_calc=inputs
            )

    def _calc(self, context, output, k):
        q_dot = self._state_port.Eval(context)[self._n :]
        output.SetFromVector(motor_electrics(self._u_port.Eval(context), q_dot, self._actuator)[k])


class _DriveAnchor:
    """The drives' electrical state, kept as discrete state [t_anchor, i_anchor (n), peak |V| (n)].

    The armature current cannot jump (eq. 3.100, L kept): at time t the drive reaches the command if
    :func:`~vsdrake.models.limits.drive_current` allows it from (t_anchor, i_anchor), else it slews at the full
    supply voltage. The anchor moves to the current time at the start of every simulator step (a per-step
    update: the rate law is then independent of the step except at the step in which a slew starts or ends)
    and starts, at initialization, at the current that held the initial state. The running peak of |V| is
    exact at every step (a 2 ms log would miss the sub-millisecond slews).
    """

    def __init__(self, system: LeafSystem, limits: JointLimits, hold_u):
        self._n = n = limits.speed.size
        self._limits = limits
        self._hold_u = hold_u  # context -> (u holding the initial state, q_dot)
        self.index = system.DeclareDiscreteState(np.r_[0.0, np.full(n, np.nan), np.zeros(n)])
        system.DeclareInitializationDiscreteUpdateEvent(self._initialize)

    def anchor(self, context):
        x = context.get_discrete_state(self.index).get_value()
        n = self._n
        return x[0], x[1 : 1 + n], x[1 + n :]

    def _initialize(self, context, discrete_state):
        u, q_dot = self._hold_u(context)
        i = holding_current(u, q_dot, self._limits)
        a = self._limits.actuator
        V = a.R * i + a.K_m * a.N * q_dot
        discrete_state.set_value(self.index, np.r_[context.get_time(), i, np.abs(V)])
        return EventStatus.Succeeded()

    def update(self, context, discrete_state, i, V):
        _, _, peak = self.anchor(context)
        discrete_state.set_value(self.index, np.r_[context.get_time(), i, np.maximum(peak, np.abs(V))])
        return EventStatus.Succeeded()

    def saturate(self, context, u_cmd, q_dot):
        """:func:`~vsdrake.models.limits.saturate_motor` from the anchor: (u, V, i, active)."""
        t0, i0, _ = self.anchor(context)
        if np.isnan(i0).any():  # a context the simulator did not initialize: eq. 3.108's static drive
            return saturate_motor(u_cmd, q_dot, self._limits)
        return saturate_motor(u_cmd, q_dot, self._limits, i_prev=i0, dt=context.get_time() - t0)


class ActuatorSaturation(LeafSystem):
    """The drives' limits between the feedback linearisation and the plant (``limits: irb4600``).

    .. pydrake_system::

        name: ActuatorSaturation
        input_ports:
        - actuation
        - state
        output_ports:
        - actuation
        - saturated
        - virtual_input_correction
        - voltage
        - peak_voltage

    ``actuation`` in: the commanded u; out: the applied u of
    :func:`vsdrake.models.limits.saturate_motor` (current, speed supervision, voltage R i + L di/dt + K_m N q_dot:
    the armature current is a state that cannot jump, eq. 3.100; :class:`_DriveAnchor`).
    ``saturated``: 1 per joint whose command a limit changed, else 0.
    ``virtual_input_correction``: v_applied - v = M(q)^-1 (u_applied - u_cmd) through the controller's
    model M (the acceleration the saturation took away), 0 where nothing saturates; the inner Youla
    controllers' conditioning input (:mod:`vsdrake.control.antiwindup`).
    ``voltage``: the armature voltage (V), L di/dt included; ``peak_voltage``: its largest |V| per joint so far.

    Parameters
    ----------
    limits : JointLimits
        Per-joint limits (6 per arm).
    model : MultibodyPlant
        The controller's model (for M(q), and the current that holds the initial state: u = h(q, q_dot) of
        eq. 5.5 with v = 0); same generalized coordinates as the plant.
    """

    def __init__(self, limits: JointLimits, model):
        super().__init__()
        n = model.num_positions()
        if limits.speed.size != n:
            raise InvalidArgumentError(f"limits cover {limits.speed.size} joints; the model has {n}")
        self._limits = limits
        self._model = model
        self._model_context = model.CreateDefaultContext()
        self._damping = joint_damping_vector(model)
        self._n = n
        self._u_port = self.DeclareVectorInputPort("actuation", n)
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._drive = _DriveAnchor(self, limits, self._holding_u)
        self.DeclarePerStepDiscreteUpdateEvent(self._update_drive)
        self.DeclareVectorOutputPort("actuation", BasicVector(n), self._calc_u)
        self.DeclareVectorOutputPort("saturated", BasicVector(n), self._calc_saturated)
        self.DeclareVectorOutputPort("virtual_input_correction", BasicVector(n), self._calc_dv)
        self.DeclareVectorOutputPort("voltage", BasicVector(n), self._calc_voltage)
        self.DeclareVectorOutputPort("peak_voltage", BasicVector(n), self._calc_peak_voltage)

    def _holding_u(self, context):
        x = self._state_port.Eval(context)
        m, mc = self._model, self._model_context
        m.SetPositionsAndVelocities(mc, x)
        q_dot = x[self._n :]
        return m.CalcBiasTerm(mc) - m.CalcGravityGeneralizedForces(mc) + self._damping * q_dot, q_dot

    def _saturate(self, context):
        x = self._state_port.Eval(context)
        u_cmd = self._u_port.Eval(context)
        u, V, i, active = self._drive.saturate(context, u_cmd, x[self._n :])
        return x, u_cmd, u, active, V, i

    def _update_drive(self, context, discrete_state):
        _, _, _, _, V, i = self._saturate(context)
        return self._drive.update(context, discrete_state, i, V)

    def _calc_u(self, context, output):
        output.SetFromVector(self._saturate(context)[2])

    def _calc_saturated(self, context, output):
        output.SetFromVector(self._saturate(context)[3].astype(float))

    def _calc_voltage(self, context, output):
        output.SetFromVector(self._saturate(context)[4])

    def _calc_peak_voltage(self, context, output):
        output.SetFromVector(np.maximum(self._drive.anchor(context)[2], np.abs(self._saturate(context)[4])))

    def _calc_dv(self, context, output):
        x, u_cmd, u, active, _, _ = self._saturate(context)
        if not active.any():
            output.SetFromVector(np.zeros(self._n))
            return
        self._model.SetPositionsAndVelocities(self._model_context, x)
        output.SetFromVector(np.linalg.solve(self._model.CalcMassMatrix(self._model_context), u - u_cmd))


class SaturatedJoint(LeafSystem):
    """One feedback-linearised joint with saturating actuators: the SISO loops' inner plant with limits.

    .. pydrake_system::

        name: SaturatedJoint
        input_ports:
        - virtual_input
        output_ports:
        - state
        - virtual_input_correction
        - actuation
        - peak_voltage

    The joint has inertia ``inertia`` (kg m^2, rotor included) and Table A.4's damping B N^2 (eq. 3.112), no
    gravity (a vertical axis, as the SISO models of section 3.7). The feedback linearisation is exact,
    u_cmd = J v + B N^2 q_dot (eq. 5.5), so without saturation q_ddot = v and the loop is T_inner (eq. 5.8);
    the drive applies :func:`~vsdrake.models.limits.saturate_motor` to u_cmd, its current a state that cannot
    jump (eq. 3.100; :class:`_DriveAnchor`). ``state`` is [q, q_dot];
    ``virtual_input_correction`` = (u - u_cmd) / J, the inner controller's conditioning input;
    ``peak_voltage`` the largest armature |V| so far (L di/dt included).
    """

    def __init__(self, limits: JointLimits, inertia: float, q_initial: float = 0.0):
        super().__init__()
        if limits.speed.size != 1:
            raise InvalidArgumentError(f"SaturatedJoint takes one joint's limits; got {limits.speed.size}")
        if not (np.isfinite(inertia) and inertia > 0):
            raise InvalidArgumentError(f"inertia must be > 0 kg m^2; got {inertia!r}")
        a = limits.actuator
        self._limits, self._J = limits, float(inertia)
        self._damping = a.B * a.N**2
        self._v_port = self.DeclareVectorInputPort("virtual_input", 1)
        state = self.DeclareContinuousState(BasicVector(np.array([float(q_initial), 0.0])))
        self._drive = _DriveAnchor(self, limits, self._holding_u)
        self.DeclarePerStepDiscreteUpdateEvent(self._update_drive)
        self.DeclareStateOutputPort("state", state)
        self.DeclareVectorOutputPort("virtual_input_correction", BasicVector(1), self._calc_dv)
        self.DeclareVectorOutputPort("actuation", BasicVector(1), self._calc_u)
        self.DeclareVectorOutputPort("peak_voltage", BasicVector(1), self._calc_peak_voltage)

    def _holding_u(self, context):
        q_dot = context.get_continuous_state_vector().CopyToVector()[1:2]
        return self._damping * q_dot, q_dot

    def _drive_output(self, context):
        x = context.get_continuous_state_vector().CopyToVector()
        u_cmd = self._J * self._v_port.Eval(context)[0] + self._damping * x[1]
        u, V, i, _ = self._drive.saturate(context, np.array([u_cmd]), x[1:2])
        return x, u_cmd, u[0], V, i

    def _u(self, context):
        return self._drive_output(context)[:3]

    def _update_drive(self, context, discrete_state):
        _, _, _, V, i = self._drive_output(context)
        return self._drive.update(context, discrete_state, i, V)

    def _calc_peak_voltage(self, context, output):
        output.SetFromVector(np.maximum(self._drive.anchor(context)[2], np.abs(self._drive_output(context)[3])))

    def DoCalcTimeDerivatives(self, context, derivatives):
        x, _, u = self._u(context)
        derivatives.get_mutable_vector().SetFromVector([x[1], (u - self._damping * x[1]) / self._J])

    def _calc_dv(self, context, output):
        _, u_cmd, u = self._u(context)
        output.SetFromVector([(u - u_cmd) / self._J])

    def _calc_u(self, context, output):
        output.SetFromVector([self._u(context)[2]])
