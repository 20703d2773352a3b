"""Feedforward inverses of Figs. 2.4-2.5: IK of the target pose (section 6.1.2), and its limit-aware timing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import IRB4600, RobotParameters, inverse_kinematics, validate_q
from vsdrake.models.limits import JERK_RISE_S, PLANNING_MARGIN

__all__ = [
    "IkFeedforward",
    "FEEDFORWARD_PLANNERS",
    "PlannedMove",
    "PlannedFeedforward",
    "plan_feedforward",
    "plan_ruckig",
    "plan_toppra",
]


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


# -- the limit-aware feedforward (``limits: irb4600``, docs/limits.md) ---------------------------------------------

#: Feedforward planners: "toppra" (Drake's time-optimal path parameterisation, torque-limited with the model's
#: dynamics) and "ruckig" (jerk-limited, phase-synchronised per-joint bounds); benchmarks/bench_feedforward.py.
FEEDFORWARD_PLANNERS = ("toppra", "ruckig")
#: Sampling of a planned move into the cubic-Hermite trajectory the diagram plays (s).
PLAN_SAMPLE_PERIOD = 1e-3


@dataclass(frozen=True)
class PlannedMove:
    """A planned feedforward move: ``trajectory`` (a Drake ``Trajectory`` of q(t), at rest at both ends)
    from ``q_start`` to ``q_end`` in ``duration`` s, by ``planner``."""

    trajectory: object
    q_start: np.ndarray
    q_end: np.ndarray
    duration: float
    planner: str

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q_dot, q_ddot) at times ``t`` (arrays (len(t), n)); held at q_end after the move."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        traj = self.trajectory
        q = np.array([traj.value(ti).ravel() for ti in t])
        v = np.array([traj.EvalDerivative(ti, 1).ravel() for ti in t])
        a = np.array([traj.EvalDerivative(ti, 2).ravel() for ti in t])
        return q, v, a


def _hermite(times, q, v):
    from pydrake.trajectories import PiecewisePolynomial

    return PiecewisePolynomial.CubicHermite(np.asarray(times), np.asarray(q).T, np.asarray(v).T)


def _bounds(limits, margin):
    if limits.acceleration is None:
        raise InvalidArgumentError("the feedforward planners need acceleration limits (limits.acceleration)")
    if not (np.isfinite(margin) and 0 < margin <= 1):
        raise InvalidArgumentError(f"margin must be in (0, 1]; got {margin!r}")
    return margin * limits.speed, margin * limits.acceleration


def plan_ruckig(q_start, q_end, limits, *, margin: float):
    """The straight joint-space move, time-optimal under per-joint speed, acceleration and jerk bounds (ruckig)."""
    from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

    v_max, a_max = _bounds(limits, margin)
    n = len(q_start)
    otg = Ruckig(n)
    inp = InputParameter(n)
    inp.current_position, inp.target_position = list(q_start), list(q_end)
    inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration = v_max.tolist(), a_max.tolist()
    inp.max_jerk = (a_max / JERK_RISE_S).tolist()
    inp.synchronization = Synchronization.Phase  # every joint on one profile: the straight joint-space line
    trajectory = Trajectory(n)
    result = otg.calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise InvalidArgumentError(f"ruckig could not plan the feedforward move: {result}")
    duration = float(trajectory.duration)
    times = np.unique(np.r_[np.arange(0.0, duration, PLAN_SAMPLE_PERIOD), duration])
    states = [trajectory.at_time(float(t)) for t in times]
    q = np.array([s[0] for s in states])
    v = np.array([s[1] for s in states])
    del otg, inp, trajectory
    return _hermite(times, q, v), duration


def plan_toppra(q_start, q_end, limits, *, margin: float, plant, rows, q_other):
    """The straight joint-space move, time-optimal under the speed, acceleration and torque limits (Drake Toppra).

    ``plant`` is the controller's model (all robots); ``rows`` the moving robot's generalized coordinates in it,
    ``q_other`` the others' (held). The torque bound is margin x torque less the motor damping B_m N^2 at the
    planned speed (Toppra's torque is M q_ddot + C q_dot - tau_g, without the joints' damping).
    """
    from pydrake.multibody.optimization import CalcGridPointsOptions, Toppra
    from pydrake.trajectories import PathParameterizedTrajectory, PiecewisePolynomial

    v_max, a_max = _bounds(limits, margin)
    n = plant.num_positions()
    rows = np.asarray(rows)
    a = limits.actuator
    tau_max = margin * limits.torque - a.B_m * a.N**2 * v_max
    if np.any(tau_max <= 0):
        raise InvalidArgumentError(f"no torque left for the feedforward after the damping at speed: {tau_max}")
    q0 = np.array(q_other, float).copy()
    q1 = q0.copy()
    q0[rows], q1[rows] = q_start, q_end
    path = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.c_[q0, q1])
    big = np.full(n, 1e9)
    vel = big.copy()
    acc = big.copy()
    tau = big.copy()
    vel[rows], acc[rows], tau[rows] = v_max, a_max, tau_max
    toppra = Toppra(path, plant, Toppra.CalcGridPoints(path, CalcGridPointsOptions()))
    toppra.AddJointVelocityLimit(-vel, vel)
    toppra.AddJointAccelerationLimit(-acc, acc)
    toppra.AddJointTorqueLimit(-tau, tau)
    s_of_t = toppra.SolvePathParameterization()
    if s_of_t is None:
        raise InvalidArgumentError("Toppra found no time parameterisation of the feedforward move within the limits")
    # the moving robot's own straight line, timed by Toppra's s(t): exact (no resampling of its bang-bang
    # acceleration into a spline)
    line = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.c_[np.asarray(q_start, float), np.asarray(q_end, float)])
    return PathParameterizedTrajectory(line, s_of_t), float(s_of_t.end_time())


def plan_feedforward(q_start, q_end, limits, *, planner: str = "toppra", margin: float | None = None, **toppra):
    """The feedforward move q_start -> q_end (the IK target, section 6.1.2) within ``limits``: a :class:`PlannedMove`.

    ``toppra``: ``plant``, ``rows``, ``q_other`` of :func:`plan_toppra`.
    """
    margin = PLANNING_MARGIN if margin is None else margin
    q_start, q_end = np.asarray(q_start, float), np.asarray(q_end, float)
    n = q_start.size
    if q_start.shape != (n,) or q_end.shape != (n,) or n != limits.speed.size:
        raise InvalidArgumentError(
            f"q_start and q_end must be {limits.speed.size} joint angles (the limits' joints); "
            f"got shapes {q_start.shape}, {q_end.shape}"
        )
    if not (np.all(np.isfinite(q_start)) and np.all(np.isfinite(q_end))):
        raise InvalidArgumentError(f"q_start and q_end must be finite; got {q_start}, {q_end}")
    if planner not in FEEDFORWARD_PLANNERS:
        raise InvalidArgumentError(f"planner must be one of {list(FEEDFORWARD_PLANNERS)}; got {planner!r}")
    if np.allclose(q_start, q_end, atol=1e-12, rtol=0):
        return PlannedMove(_hermite([0.0, 1e-3], [q_start, q_end], np.zeros((2, n))), q_start, q_end, 0.0, planner)
    if planner == "ruckig":
        trajectory, duration = plan_ruckig(q_start, q_end, limits, margin=margin)
    else:
        trajectory, duration = plan_toppra(q_start, q_end, limits, margin=margin, **toppra)
    return PlannedMove(trajectory, q_start, q_end, duration, planner)


class PlannedFeedforward(LeafSystem):
    """T_forward's replacement with limits: q_ff(t) of a :class:`PlannedMove` (held at its end after it).

    .. pydrake_system::

        name: PlannedFeedforward
        output_ports:
        - q_ff
        - q_ff_dot

    ``q_ff`` is the absolute joint reference of the planned move, ``q_ff_dot`` its velocity.
    """

    def __init__(self, move: PlannedMove):
        super().__init__()
        self.move = move
        self._end = np.asarray(move.q_end, float)
        n = self._end.size
        self.DeclareVectorOutputPort("q_ff", n, self._calc_q, prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort("q_ff_dot", n, self._calc_v, prerequisites_of_calc={self.time_ticket()})

    def _calc_q(self, context, output):
        t = context.get_time()
        output.SetFromVector(self._end if t >= self.move.duration else self.move.trajectory.value(t).ravel())

    def _calc_v(self, context, output):
        t = context.get_time()
        output.SetFromVector(
            np.zeros(self._end.size) if t >= self.move.duration else self.move.trajectory.EvalDerivative(t, 1).ravel()
        )
