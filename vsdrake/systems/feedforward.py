"""Feedforward inverses of Figs. 2.4-2.5: IK of the target pose (section 6.1.2)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import IRB4600, RobotParameters, inverse_kinematics, validate_q

__all__ = ["IkFeedforward"]


class IkFeedforward(LeafSystem):
    """q_ff = IK(X_target) with the Table 3.2 selection and continuity (eqs. 3.79-3.82).

    .. pydrake_system::

        name: IkFeedforward
        input_ports:
        - target_pose
        output_ports:
        - q_ff

    ``target_pose`` is the ``ee`` pose in the robot's base frame (a
    ``RigidTransform``). The last solution is kept in discrete state and used as
    ``q_prev`` at the next periodic update, so a moving target stays on one IK
    branch. An unreachable target raises ``UnreachablePoseError`` (with the
    reason) during the update: a simulation never silently holds a stale command.

    Parameters
    ----------
    q_initial : array_like (6,)
        Initial output and first ``q_prev``.
    period : float
        Update period (s).
    params : RobotParameters
        The controller's (nominal) robot model.
    """

    def __init__(self, q_initial, *, period: float = 0.01, params: RobotParameters = IRB4600):
        super().__init__()
        q_initial = validate_q(q_initial, "q_initial")
        if q_initial.shape != (6,):
            raise InvalidArgumentError(f"q_initial must have shape (6,); got {q_initial.shape}")
        if not (np.isfinite(period) and period > 0):
            raise InvalidArgumentError(f"period must be > 0 s; got {period}")
        self._params = params
        self._pose_port = self.DeclareAbstractInputPort("target_pose", AbstractValue.Make(RigidTransform()))
        self._state = self.DeclareDiscreteState(q_initial)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update_q_ff)
        self.DeclareStateOutputPort("q_ff", self._state)

    def _update_q_ff(self, context, discrete_state):
        X = self._pose_port.Eval(context).GetAsMatrix4()
        q_prev = context.get_discrete_state(self._state).get_value()
        discrete_state.set_value(self._state, inverse_kinematics(X, q_prev=q_prev, params=self._params))
