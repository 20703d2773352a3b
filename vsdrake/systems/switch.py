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

Switching instants are located by a witness function on ``view_margin``
(>= 0 while the features are measurable, e.g. alpha/2 - |bearing|), so the
switch happens at the crossing (to the integrator's witness-isolation
accuracy), not at the next sample. Simulations need either a fixed-step
integrator or ``context.SetAccuracy(...)`` for witness isolation.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import (
    BasicVector,
    LeafSystem,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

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

    def __init__(self, size: int = 1, time_constant: float = 0.05):
        super().__init__()
        if not (isinstance(size, (int, np.integer)) and size >= 1):
            raise ValueError(f"size must be a positive integer; got {size!r}")
        if not (np.isfinite(time_constant) and time_constant > 0):
            raise ValueError(f"time_constant must be a finite number of seconds > 0; got {time_constant!r}")
        self._n = int(size)
        self.time_constant = float(time_constant)
        self._meas_port = self.DeclareVectorInputPort(name="measured_features", size=self._n)
        self._est_port = self.DeclareVectorInputPort(name="estimated_features", size=self._n)
        self._margin_port = self.DeclareVectorInputPort(name="view_margin", size=1)
        self._offset_index = self.DeclareContinuousState(self._n)
        self._active_index = self.DeclareDiscreteState(1)
        state = {self.all_state_ticket()}
        self.DeclareVectorOutputPort(
            "image_features", BasicVector(self._n), self._calc_image_features,
            prerequisites_of_calc=state | {self.input_port_ticket(self._meas_port.get_index()),
                                           self.input_port_ticket(self._est_port.get_index())})
        self.DeclareVectorOutputPort("active_source", BasicVector(1), self._calc_active_source,
                                     prerequisites_of_calc=state)
        self.DeclareVectorOutputPort("transfer_offset", BasicVector(self._n), self._calc_transfer_offset,
                                     prerequisites_of_calc=state)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        # The witness is +margin while estimating and -margin while measuring, so it always
        # crosses from negative to non-negative when a switch is due (also when a step lands
        # exactly on margin = 0, where a plain sign test would miss the crossing).
        self._witness = self.MakeWitnessFunction(
            "switch due (view_margin crossed zero)", WitnessFunctionDirection.kNegativeThenNonNegative,
            self._switch_witness, UnrestrictedUpdateEvent(self._on_crossing))
        #: (time, from, to, output jump) of every switch, for tests and plots
        self.switch_log: list[tuple[float, float, float, float]] = []

    # --- helpers -----------------------------------------------------------------
    def _active(self, context) -> float:
        return float(context.get_discrete_state(self._active_index).GetAtIndex(0))

    def _source(self, context, which: float) -> np.ndarray:
        port = self._meas_port if which == MEASURED else self._est_port
        return port.Eval(context)

    def _margin(self, context) -> float:
        return float(self._margin_port.Eval(context)[0])

    def _switch_witness(self, context) -> float:
        m = self._margin(context)
        return m if self._active(context) == ESTIMATED else -m

    def DoGetWitnessFunctions(self, context):
        return [self._witness]

    # --- events ------------------------------------------------------------------
    def _initialize(self, context, state):
        self.switch_log.clear()
        active = MEASURED if self._margin(context) >= 0 else ESTIMATED
        state.get_mutable_discrete_state(self._active_index).SetAtIndex(0, active)
        state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(np.zeros(self._n))

    def _on_crossing(self, context, event, state):
        if self._switch_witness(context) < 0:
            return  # not due (defensive; the witness triggers only at >= 0)
        old = self._active(context)
        new = ESTIMATED if old == MEASURED else MEASURED
        o = np.asarray(context.get_continuous_state_vector().CopyToVector())
        before = self._source(context, old) + o
        # bumpless transfer: keep the output value, then decay the difference
        o_new = before - self._source(context, new)
        state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(o_new)
        state.get_mutable_discrete_state(self._active_index).SetAtIndex(0, new)
        after = self._source(context, new) + o_new
        self.switch_log.append((context.get_time(), old, new, float(np.max(np.abs(after - before)))))

    # --- dynamics and outputs ----------------------------------------------------
    def DoCalcTimeDerivatives(self, context, derivatives):
        o = context.get_continuous_state_vector().CopyToVector()
        derivatives.get_mutable_vector().SetFromVector(-o / self.time_constant)

    def _calc_image_features(self, context, output):
        o = context.get_continuous_state_vector().CopyToVector()
        output.SetFromVector(self._source(context, self._active(context)) + o)


    def _calc_active_source(self, context, output):
        output.SetAtIndex(0, self._active(context))

    def _calc_transfer_offset(self, context, output):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())
