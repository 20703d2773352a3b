"""One way to simulate a vsdrake diagram: Drake's ``SimulatorConfig``, ``LogVectorOutput`` and a Meshcat recording.

:func:`simulate_logged` wraps ``system`` in a root diagram with one ``VectorLogSink`` per named output
port, applies a ``SimulatorConfig`` (``ApplySimulatorConfig``: the integrator, its accuracy and maximum
step), records to Meshcat if one is given (:func:`advance_recorded`) and returns the logged series as
arrays. The MIMO loops' ``simulate_tool`` / ``simulate_visual`` are this function with their own port
lists and initial conditions.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from vsdrake.errors import InvalidArgumentError
from vsdrake.progress import periodic as progress_periodic

__all__ = [
    "DEFAULT_LOG_PERIOD",
    "INITIAL_STEP_SIZE_TARGET",
    "simulator_config",
    "make_simulator",
    "advance_recorded",
    "logged_root",
    "simulate_logged",
]

#: Log period of the MIMO runs' series (s): the controller's period.
DEFAULT_LOG_PERIOD = 0.002
#: The first step the error-controlled integrator tries (s): what Drake's default ``Simulator`` requests
#: (pydrake 1.51: 1e-4 s), and ``ApplySimulatorConfig`` leaves unset (it has no field for it). Kept, so
#: the metrics stay those of the runs before the change to ``SimulatorConfig``, to the last digit.
INITIAL_STEP_SIZE_TARGET = 1e-4


def simulator_config(
    accuracy: float, *, integration_scheme: str = "runge_kutta3", max_step_size: float = 0.1
) -> SimulatorConfig:
    """The error-controlled integrator of the MIMO runs (Drake's default scheme and step, the given accuracy)."""
    if not (accuracy > 0):
        raise InvalidArgumentError(f"accuracy must be > 0; got {accuracy!r}")
    return SimulatorConfig(
        integration_scheme=integration_scheme, max_step_size=max_step_size, accuracy=accuracy, use_error_control=True
    )


def make_simulator(root, context, config: SimulatorConfig, *, initial_step: float | None = INITIAL_STEP_SIZE_TARGET):
    """A ``Simulator`` of ``root`` from ``context`` with ``config`` applied (``ApplySimulatorConfig``).

    An error-controlled integrator first tries ``initial_step`` (None: Drake's choice); see
    :data:`INITIAL_STEP_SIZE_TARGET`.
    """
    simulator = Simulator(root, context)
    ApplySimulatorConfig(config, simulator)
    if config.use_error_control and initial_step is not None:
        simulator.get_mutable_integrator().request_initial_step_size_target(initial_step)
    return simulator


def advance_recorded(simulator, duration: float, meshcat=None) -> float:
    """Initialize and advance ``simulator`` to ``duration``, recording to ``meshcat`` if given.

    Returns the wall time (s) of the advance alone (initialisation excluded).
    """
    if meshcat is not None:
        meshcat.StartRecording()
    simulator.Initialize()
    tick = progress_periodic("simulated t =", duration)
    if tick is not None:  # progress on (vsdrake run): a line every few seconds of wall time

        def monitor(context):
            tick(context.get_time())
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)
    wall0 = time.perf_counter()
    try:
        simulator.AdvanceTo(duration)
    finally:
        if tick is not None:
            simulator.clear_monitor()
    wall = time.perf_counter() - wall0
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
    return wall


@dataclass(frozen=True)
class LoggedRoot:
    """``system`` inside a root diagram with one ``VectorLogSink`` per output (:func:`logged_root`)."""

    diagram: object
    logs: dict
    outputs: tuple
    log_period: float


def logged_root(system, name: str, outputs: Sequence[str], log_period: float = DEFAULT_LOG_PERIOD) -> LoggedRoot:
    """The root diagram :func:`simulate_logged` runs: ``system`` (added as ``name``) and a log of each output."""
    builder = DiagramBuilder()
    sys = builder.AddNamedSystem(name, system)
    logs = {n: LogVectorOutput(sys.GetOutputPort(n), builder, log_period) for n in outputs}
    return LoggedRoot(builder.Build(), logs, tuple(outputs), log_period)


def simulate_logged(
    system,
    name: str,
    outputs: Sequence[str],
    duration: float,
    config: SimulatorConfig,
    *,
    meshcat=None,
    log_period: float = DEFAULT_LOG_PERIOD,
    initialize: Callable | None = None,
    root: LoggedRoot | None = None,
) -> tuple[dict, float]:
    """Simulate ``system`` (added as ``name``) for ``duration`` s; return (series, wall time s).

    ``series`` maps "t" (the sample times of the first output's log) and every name in ``outputs`` to an
    array (samples x size). ``initialize(system, root_context)`` sets initial conditions. The context's
    accuracy is set to ``config.accuracy`` too (witness isolation uses it). ``root``: a :func:`logged_root` of
    ``system`` built before, simulated again from a new context (a sweep worker's reuse; Drake builds a system
    into one diagram only).
    """
    built = logged_root(system, name, outputs, log_period) if root is None else root
    if built.outputs != tuple(outputs) or built.log_period != log_period:
        raise InvalidArgumentError("root logs other outputs or another period than this simulation asks for")
    root, logs = built.diagram, built.logs
    context = root.CreateDefaultContext()
    if initialize is not None:
        initialize(system, context)
    context.SetAccuracy(config.accuracy)
    simulator = make_simulator(root, context, config)
    wall = advance_recorded(simulator, duration, meshcat)
    data = {n: log.FindLog(context) for n, log in logs.items()}
    series = {"t": data[outputs[0]].sample_times().copy()}
    for n, d in data.items():
        series[n] = d.data().T.copy()
    return series, wall
