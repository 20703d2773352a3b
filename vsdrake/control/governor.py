"""The reference governor of ``limits: irb4600``: an online jerk-limited trajectory to the latest command.

Every joint reference that enters an inner loop passes through it (docs/limits.md): the loop then
tracks a reference its actuators can follow, and the linear design of chapter 5 holds. It is ruckig's
time-optimal online trajectory generator (Berscheid and Kroeger, RSS 2021), phase-synchronised so
that a vector command keeps its direction (a MIMO controller's J^+ e is scaled, not bent); the target
is the latest command at rest. The state (position, velocity, acceleration) is the caller's, so a
Drake context owns it.
"""

from __future__ import annotations

import atexit
import weakref

import numpy as np
from ruckig import InputParameter, OutputParameter, Result, Ruckig, Synchronization

from vsdrake.errors import InvalidArgumentError

__all__ = ["GovernorError", "OnlineTrajectory"]


#: Every live generator: their ruckig objects are released at exit, before the interpreter's teardown (a
#: LeafSystem owned by a C++ Diagram would otherwise keep them to the end, and nanobind reports them as leaks).
_LIVE: "weakref.WeakSet[OnlineTrajectory]" = weakref.WeakSet()


@atexit.register
def _release_all() -> None:
    for otg in list(_LIVE):
        otg.release()


class GovernorError(InvalidArgumentError):
    """ruckig could not compute the next step (invalid limits or state)."""


class OnlineTrajectory:
    """One step of the governor: ``step(p, v, a, target) -> (p, v, a)`` after ``period`` s.

    Parameters
    ----------
    max_velocity, max_acceleration, max_jerk : array_like (n,)
        Positive per-joint bounds (rad/s, rad/s^2, rad/s^3).
    period : float
        Step (s).
    """

    def __init__(self, max_velocity, max_acceleration, max_jerk, period: float):
        limits = [np.asarray(v, float) for v in (max_velocity, max_acceleration, max_jerk)]
        n = limits[0].size
        for name, v in zip(("max_velocity", "max_acceleration", "max_jerk"), limits):
            if v.shape != (n,) or not np.all(np.isfinite(v)) or not np.all(v > 0):
                raise InvalidArgumentError(f"{name} must be {n} finite positive values; got {v!r}")
        if not (np.isfinite(period) and period > 0):
            raise InvalidArgumentError(f"period must be > 0 s; got {period!r}")
        self.n, self.period = n, float(period)
        self._otg = Ruckig(n, self.period)
        self._in = InputParameter(n)
        self._out = OutputParameter(n)
        self._in.max_velocity, self._in.max_acceleration, self._in.max_jerk = (v.tolist() for v in limits)
        self._in.target_velocity = [0.0] * n
        self._in.target_acceleration = [0.0] * n
        self._in.synchronization = Synchronization.Phase
        _LIVE.add(self)

    def release(self) -> None:
        """Drop the ruckig objects (the generator cannot step afterwards)."""
        self._otg = self._in = self._out = None

    def step(self, p, v, a, target):
        inp = self._in
        inp.current_position = np.asarray(p, float).tolist()
        inp.current_velocity = np.asarray(v, float).tolist()
        inp.current_acceleration = np.asarray(a, float).tolist()
        inp.target_position = np.asarray(target, float).tolist()
        result = self._otg.update(inp, self._out)
        if result not in (Result.Working, Result.Finished):
            raise GovernorError(
                f"the reference governor (ruckig) failed with {result} from position {inp.current_position}, "
                f"velocity {inp.current_velocity}, acceleration {inp.current_acceleration} to {inp.target_position}"
            )
        out = self._out
        return np.array(out.new_position), np.array(out.new_velocity), np.array(out.new_acceleration)
