"""The reference governor (``limits: irb4600``) as a discrete LeafSystem; the math is :mod:`vsdrake.control.governor`."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from vsdrake.control.governor import OnlineTrajectory
from vsdrake.errors import InvalidArgumentError
from vsdrake.models.limits import JERK_RISE_S, PLANNING_MARGIN, JointLimits

__all__ = ["ReferenceGovernor", "DEFAULT_GOVERNOR_PERIOD"]

#: Governor step (s): a tenth of tau_in, so the held reference's 1 ms steps are far inside the inner loop's band.
DEFAULT_GOVERNOR_PERIOD = 0.001


class ReferenceGovernor(LeafSystem):
    """q_reference: the latest ``q_command`` reached within the speed, acceleration and jerk limits.

    .. pydrake_system::

        name: ReferenceGovernor
        input_ports:
        - q_command
        - q_measured
        output_ports:
        - q_reference
        - deviation

    Between its updates the reference follows the step's polynomial (position, velocity and
    acceleration at the update, and the step's mean jerk), so the inner loop's high-frequency gain
    (D = 3 / tau_in^2) never sees a staircase.

    ``deviation`` = q_reference - q_command (at the last update): how far the reference still is from
    the command. It is a diagnostic, not a conditioning input: the governor is a dynamic element, and
    conditioning a controller on a dynamic element's lag is outside the Hanus rule (a conditioned rate
    limiter limit-cycled; docs/limits.md). At
    initialisation (``Simulator.Initialize``) the reference is put at rest at ``q_measured``, the joints
    as the encoders read them, so a run starts with no reference jump.
    The bounds are ``margin`` times the limits' speed and acceleration, and the acceleration over
    :data:`~vsdrake.models.limits.JERK_RISE_S` as the jerk (docs/limits.md).

    Parameters
    ----------
    limits : JointLimits
        Needs ``acceleration``.
    n : int
        Number of joints (6 per arm).
    period : float
    margin : float
        In (0, 1].
    """

    def __init__(
        self,
        limits: JointLimits,
        n: int,
        *,
        period: float = DEFAULT_GOVERNOR_PERIOD,
        margin: float = PLANNING_MARGIN,
    ):
        super().__init__()
        if limits.acceleration is None:
            raise InvalidArgumentError("the reference governor needs acceleration limits (limits.acceleration)")
        if not (np.isfinite(margin) and 0 < margin <= 1):
            raise InvalidArgumentError(f"margin must be in (0, 1]; got {margin!r}")
        if limits.speed.size != n:
            raise InvalidArgumentError(f"the limits cover {limits.speed.size} joints, the governor {n}")
        a_max = margin * limits.acceleration
        self.otg = OnlineTrajectory(margin * limits.speed, a_max, a_max / JERK_RISE_S, period)
        self._n = n
        self._command = self.DeclareVectorInputPort("q_command", n)
        self._measured = self.DeclareVectorInputPort("q_measured", n)
        # [p, v, a (at the update), jerk over the step, deviation, t of the update]
        self._state = self.DeclareDiscreteState(np.zeros(5 * n + 1))
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "q_reference",
            BasicVector(n),
            self._calc_reference,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
        )
        self.DeclareVectorOutputPort(
            "deviation", BasicVector(n), self._calc_deviation, prerequisites_of_calc={self.xd_ticket()}
        )

    def _initialize(self, context, discrete_state):
        n = self._n
        q = self._measured.Eval(context)
        deviation = q - self._command.Eval(context)
        discrete_state.set_value(self._state, np.r_[q, np.zeros(3 * n), deviation, context.get_time()])

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._state).get_value()
        p0, v0, a0 = self._at(x, context.get_time())
        target = self._command.Eval(context)
        p, v, a = self.otg.step(p0, v0, a0, target)
        jerk = (a - a0) / self.otg.period
        discrete_state.set_value(self._state, np.r_[p0, v0, a0, jerk, p0 - target, context.get_time()])

    def _at(self, x, t):
        """(p, v, a) of the stored step's polynomial at time ``t``."""
        n = self._n
        p, v, a, j = x[:n], x[n : 2 * n], x[2 * n : 3 * n], x[3 * n : 4 * n]
        tau = t - x[-1]
        return (
            p + tau * (v + tau * (a / 2 + tau * j / 6)),
            v + tau * (a + tau * j / 2),
            a + tau * j,
        )

    def _calc_reference(self, context, output):
        output.SetFromVector(self._at(context.get_discrete_state(self._state).get_value(), context.get_time())[0])

    def _calc_deviation(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[4 * self._n : 5 * self._n])
