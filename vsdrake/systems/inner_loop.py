"""Inner joint loop blocks of Fig. 5.1: feedback linearisation and the DC-motor model.

The feedback linearisation takes M(q) and h(q, q_dot) from a MultibodyPlant
(``CalcMassMatrix``, ``CalcBiasTerm``, ``CalcGravityGeneralizedForces`` and the
plant's joint damping), never retyped. The plant it uses may be a *perturbed*
model of the true one (robustness tests).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vsdrake.errors import InvalidArgumentError
from vsdrake.models.irb4600 import IRB4600_ACTUATOR, ActuatorParameters, motor_electrics
from vsdrake.models.limits import JointLimits, saturate_motor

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
        for name, k in (("voltage", 0), ("current", 1), ("electrical_power", 2)):
            self.DeclareVectorOutputPort(name, BasicVector(n), lambda c, o, k=k: self._calc(c, o, k))

    def _calc(self, context, output, k):
        q_dot = self._state_port.Eval(context)[self._n :]
        output.SetFromVector(motor_electrics(self._u_port.Eval(context), q_dot, self._actuator)[k])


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

    ``actuation`` in: the commanded u; out: the applied u of
    :func:`vsdrake.models.limits.saturate_motor` (current, speed supervision, voltage).
    ``saturated``: 1 per joint whose command a limit changed, else 0.
    ``virtual_input_correction``: v_applied - v = M(q)^-1 (u_applied - u_cmd) through the controller's
    model M (the acceleration the saturation took away), 0 where nothing saturates; the inner Youla
    controllers' conditioning input (:mod:`vsdrake.control.antiwindup`).

    Parameters
    ----------
    limits : JointLimits
        Per-joint limits (6 per arm).
    model : MultibodyPlant
        The controller's model (for M(q)); same generalized coordinates as the plant.
    """

    def __init__(self, limits: JointLimits, model):
        super().__init__()
        n = model.num_positions()
        if limits.speed.size != n:
            raise InvalidArgumentError(f"limits cover {limits.speed.size} joints; the model has {n}")
        self._limits = limits
        self._model = model
        self._model_context = model.CreateDefaultContext()
        self._n = n
        self._u_port = self.DeclareVectorInputPort("actuation", n)
        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("actuation", BasicVector(n), self._calc_u)
        self.DeclareVectorOutputPort("saturated", BasicVector(n), self._calc_saturated)
        self.DeclareVectorOutputPort("virtual_input_correction", BasicVector(n), self._calc_dv)

    def _saturate(self, context):
        x = self._state_port.Eval(context)
        u_cmd = self._u_port.Eval(context)
        u, _, _, active = saturate_motor(u_cmd, x[self._n :], self._limits)
        return x, u_cmd, u, active

    def _calc_u(self, context, output):
        output.SetFromVector(self._saturate(context)[2])

    def _calc_saturated(self, context, output):
        output.SetFromVector(self._saturate(context)[3].astype(float))

    def _calc_dv(self, context, output):
        x, u_cmd, u, active = self._saturate(context)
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

    The joint has inertia ``inertia`` (kg m^2, rotor included) and Table A.4's damping B N^2 (eq. 3.112), no
    gravity (a vertical axis, as the SISO models of section 3.7). The feedback linearisation is exact,
    u_cmd = J v + B N^2 q_dot (eq. 5.5), so without saturation q_ddot = v and the loop is T_inner (eq. 5.8);
    the drive applies :func:`~vsdrake.models.limits.saturate_motor` to u_cmd. ``state`` is [q, q_dot];
    ``virtual_input_correction`` = (u - u_cmd) / J, the inner controller's conditioning input.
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
        self.DeclareStateOutputPort("state", state)
        self.DeclareVectorOutputPort("virtual_input_correction", BasicVector(1), self._calc_dv)
        self.DeclareVectorOutputPort("actuation", BasicVector(1), self._calc_u)

    def _u(self, context):
        x = context.get_continuous_state_vector().CopyToVector()
        u_cmd = self._J * self._v_port.Eval(context)[0] + self._damping * x[1]
        u = saturate_motor(np.array([u_cmd]), x[1:2], self._limits)[0][0]
        return x, u_cmd, u

    def DoCalcTimeDerivatives(self, context, derivatives):
        x, _, u = self._u(context)
        derivatives.get_mutable_vector().SetFromVector([x[1], (u - self._damping * x[1]) / self._J])

    def _calc_dv(self, context, output):
        _, u_cmd, u = self._u(context)
        output.SetFromVector([(u - u_cmd) / self._J])

    def _calc_u(self, context, output):
        output.SetFromVector([self._u(context)[2]])
