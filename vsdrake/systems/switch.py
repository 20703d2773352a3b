"""Bumpless switch between measured and estimated image features (Figs. 2.6, 5.11).

When the tool leaves the camera's view the feedback loop must run on the
model estimate p~ (section 5.3.4); when it comes back, on the measurement p^.
The two differ (by the effect of the unknown joint disturbance), so a hard
switch would put a step into the controller's input. This switch does
bumpless transfer by *offset decay*:

    output = active_source + o,      o' = -o / time_constant

At the switching instant the offset is reset to o <- output(t-) - new_source(t),
so the output is continuous (no step), and it then converges exponentially to
the new source with the stated time constant. The output's derivative jumps
(a kink), its value does not.

Two realisations:

* continuous (default, ``period=None``): the offset is a continuous state and
  the switching instants are located by a witness function on ``view_margin``
  (>= 0 while the features are measurable, e.g. alpha/2 - |bearing|), so the
  switch happens at the crossing (to the integrator's witness-isolation
  accuracy), not at the next sample. Simulations need either a fixed-step
  integrator or ``context.SetAccuracy(...)`` for witness isolation.
* sampled (``period`` in s): the offset is a discrete state updated every
  ``period`` (exact decay o <- exp(-period / time_constant) o), and
  ``view_margin`` is checked at the samples only. Use it in front of a discrete
  controller with the same period: the controller only reads the features at its
  samples, so it sees the same switch (delayed to the next sample, at most one
  period), and the simulation needs no witness isolation and no continuous state
  here (in the MIMO tool system this removes most of the Python work per
  integrator step; tests/systems/test_siso_systems.py compares the two).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from vsdrake.errors import InvalidArgumentError

__all__ = ["BumplessSwitch", "MEASURED", "ESTIMATED"]

#: Values of the ``active_source`` output.
MEASURED = 1.0
ESTIMATED = 0.0


class BumplessSwitch(LeafSystem):
    """Switch the fed-back features between measurement and estimate without a step.

    .. pydrake_system::

        name: BumplessSwitch
        input_ports:
        - measured_features
        - estimated_features
        - view_margin
        output_ports:
        - image_features
        - active_source
        - transfer_offset

    Parameters
    ----------
    size : int
        Number of feature coordinates.
    time_constant : float
        Time constant (s) of the offset decay after a switch (default 0.05 s,
        half the outer loop's 1/omega_n = 0.1 s).

    period : float, optional
        Sampled realisation with this period (s); default: continuous.

    Ports
    -----
    measured_features, estimated_features : size
        p^ (camera) and p~ (model). ``measured_features`` is read only while
        ``view_margin`` >= 0 and at the switching instant itself.
    view_margin : 1
        >= 0 when the features are in view (continuous, so the crossing can be
        located).
    image_features : size
        The fed-back features.
    active_source : 1
        1 (``MEASURED``) or 0 (``ESTIMATED``).
    transfer_offset : size
        The decaying offset o (0 except after a switch).
    """

    def __init__(self, size: int = 1, time_constant: float = 0.05, period: float | None = None):
        super().__init__()
        if not (isinstance(size, (int, np.integer)) and size >= 1):
            raise InvalidArgumentError(f"size must be a positive integer; got {size!r}")
        if not (np.isfinite(time_constant) and time_constant > 0):
            raise InvalidArgumentError(f"time_constant must be a finite number of seconds > 0; got {time_constant!r}")
        if period is not None and not (np.isfinite(period) and period > 0):
            raise InvalidArgumentError(
                f"period must be None (continuous) or a finite number of seconds > 0; got {period!r}"
            )
        self._n = int(size)
        self.time_constant = float(time_constant)
        self.period = None if period is None else float(period)
        self._meas_port = self.DeclareVectorInputPort(name="measured_features", size=self._n)
        self._est_port = self.DeclareVectorInputPort(name="estimated_features", size=self._n)
        self._margin_port = self.DeclareVectorInputPort(name="view_margin", size=1)
        if self.period is None:
            self._offset_index = self.DeclareContinuousState(self._n)
        else:
            self._offset_index = self.DeclareDiscreteState(self._n)
            self._decay = float(np.exp(-self.period / self.time_constant))
        self._active_index = self.DeclareDiscreteState(1)
        state = {self.all_state_ticket()}
        self.DeclareVectorOutputPort(
            "image_features",
            BasicVector(self._n),
            self._calc_image_features,
            prerequisites_of_calc=state
            | {self.input_port_ticket(self._meas_port.get_index()), self.input_port_ticket(self._est_port.get_index())},
        )
        self.DeclareStateOutputPort("active_source", self._active_index)
        if self.period is None:
            self.DeclareVectorOutputPort(
                "transfer_offset", BasicVector(self._n), self._calc_transfer_offset, prerequisites_of_calc=state
            )
        else:
            self.DeclareStateOutputPort("transfer_offset", self._offset_index)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        #: (time, from, to, output jump) of every switch, for tests and plots
        self.switch_log: list[tuple[float, float, float, float]] = []
        if self.period is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(self.period, 0.0, self._on_sample)
            return
        # The witness is +margin while estimating and -margin while measuring, so it always
        # crosses from negative to non-negative when a switch is due (also when a step lands
        # exactly on margin = 0, where a plain sign test would miss the crossing).
        self._witness = self.MakeWitnessFunction(
            "switch due (view_margin crossed zero)",
            WitnessFunctionDirection.kNegativeThenNonNegative,
            self._switch_witness,
            UnrestrictedUpdateEvent(self._on_crossing),
        )

    # --- helpers -----------------------------------------------------------------
    def _active(self, context) -> float:
        return float(context.get_discrete_state(self._active_index).GetAtIndex(0))

    def _source(self, context, which: float) -> np.ndarray:
        port = self._meas_port if which == MEASURED else self._est_port
        return port.Eval(context)

    def _offset(self, context) -> np.ndarray:
        if self.period is None:
            return context.get_continuous_state_vector().CopyToVector()
        return context.get_discrete_state(self._offset_index).get_value()

    def _set_offset(self, state, o) -> None:
        if self.period is None:
            state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(o)
        else:  # state: a State (initialisation) or the DiscreteValues of a discrete update
            discrete = state.get_mutable_discrete_state() if hasattr(state, "get_mutable_discrete_state") else state
            discrete.get_mutable_vector(self._offset_index).SetFromVector(o)

    def _set_active(self, state, active: float) -> None:
        discrete = state.get_mutable_discrete_state() if hasattr(state, "get_mutable_discrete_state") else state
        discrete.get_mutable_vector(self._active_index).SetAtIndex(0, active)

    def _margin(self, context) -> float:
        return float(self._margin_port.Eval(context)[0])

    @staticmethod
    def _witness_value(margin: float, active: float) -> float:
        """+margin while estimating, -margin while measuring: >= 0 when a switch is due."""
        return margin if active == ESTIMATED else -margin

    def _switch_witness(self, context) -> float:
        return self._witness_value(self._margin(context), self._active(context))

    def DoGetWitnessFunctions(self, context):
        return [self._witness] if self.period is None else []

    # --- events ------------------------------------------------------------------
    def _initialize(self, context, state):
        self.switch_log.clear()
        active = MEASURED if self._margin(context) >= 0 else ESTIMATED
        self._set_active(state, active)
        self._set_offset(state, np.zeros(self._n))

    def _switch(self, context, state, o) -> bool:
        """Bumpless transfer: keep the output value, then decay the difference.

        A source with a missing (NaN) entry, e.g. a marker the detector has not found yet, is
        not switched to: the switch stays and tries again at the next sample (returns False).
        Where the old output is NaN there is no value to keep, and that entry starts without offset.
        """
        old = self._active(context)
        new = ESTIMATED if old == MEASURED else MEASURED
        target = np.asarray(self._source(context, new))
        if not np.all(np.isfinite(target)):
            return False
        before = self._source(context, old) + o
        o_new = np.where(np.isfinite(before), before - target, 0.0)
        self._set_offset(state, o_new)
        self._set_active(state, new)
        after = target + o_new
        jump = np.abs(after - before)
        self.switch_log.append((context.get_time(), old, new, float(np.max(jump[np.isfinite(jump)], initial=0.0))))
        return True

    def _on_crossing(self, context, event, state):
        if self._switch_witness(context) < 0:
            return  # not due (defensive; the witness triggers only at >= 0)
        # A refused switch (incomplete measurement) is not retried until the next crossing: the
        # continuous switch expects complete measurements (the sampled one retries every sample).
        self._switch(context, state, np.asarray(self._offset(context)))

    def _on_sample(self, context, state):
        # The sampled realisation's states are both discrete: read them once (this runs at every sample).
        xd = context.get_discrete_state()
        o = xd.get_value(self._offset_index)
        due = self._witness_value(self._margin_port.Eval(context)[0], xd.get_value(self._active_index)[0]) >= 0
        if not (due and self._switch(context, state, np.asarray(o))):
            state.set_value(self._offset_index, self._decay * o)

    # --- dynamics and outputs ----------------------------------------------------
    def DoCalcTimeDerivatives(self, context, derivatives):
        if self.period is None:
            o = context.get_continuous_state_vector().CopyToVector()
            derivatives.get_mutable_vector().SetFromVector(-o / self.time_constant)

    def _calc_image_features(self, context, output):
        if self.period is None:
            output.SetFromVector(self._source(context, self._active(context)) + self._offset(context))
            return
        xd = context.get_discrete_state()  # sampled: the same sum, with the two states read at once
        port = self._meas_port if xd.get_value(self._active_index)[0] == MEASURED else self._est_port
        output.SetFromVector(port.Eval(context) + xd.get_value(self._offset_index))

    def _calc_transfer_offset(self, context, output):
        output.SetFromVector(self._offset(context))
