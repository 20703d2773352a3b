"""One way to simulate a vsdrake diagram: Drake's ``SimulatorConfig``, ``LogVectorOutput`` and a Meshcat recording.

:func:`simulate_logged` wraps ``system`` in a root diagram with one ``VectorLogSink`` per named output
port, applies a ``SimulatorConfig`` (``ApplySimulatorConfig``: the integrator, its accuracy and maximum
step), records to Meshcat if one is given (:func:`advance_recorded`) and returns the logged series as
arrays. The MIMO loops' ``simulate_tool`` / ``simulate_visual`` are this function with their own port
lists and initial conditions.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from pydrake.systems.analysis import ApplySimulatorConfig, GetIntegrationSchemes, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from vsdrake.config import ConfigError
from vsdrake.errors import InvalidArgumentError
from vsdrake.progress import periodic as progress_periodic

__all__ = [
    "DEFAULT_LOG_PERIOD",
    "INITIAL_STEP_SIZE_TARGET",
    "simulator_config",
    "Integration",
    "INTEGRATION_PRESETS",
    "CONTACT_APPROXIMATIONS",
    "resolve_integration",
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


#: Drake's discrete-plant solvers (``MultibodyPlant.set_discrete_contact_approximation``).
CONTACT_APPROXIMATIONS = ("tamsi", "sap", "similar", "lagged")


@dataclass(frozen=True)
class Integration:
    """How a MIMO run is integrated: the ``integration:`` option (a preset name, or this mapping).

    ``integrator``, ``accuracy``, ``max_step`` and ``error_control`` are Drake's ``SimulatorConfig``
    (``integration_scheme``, ``accuracy``, ``max_step_size``, ``use_error_control``); ``accuracy`` None is
    the run's own default (1e-3; 1e-4 with the tool loop's continuous switch). ``plant_time_step`` > 0 makes
    the two-arm ``MultibodyPlant`` discrete with ``contact_approximation`` (its solver: "tamsi", "sap",
    "similar", "lagged"; the cell has no contact, so it only decides how the joint damping is stepped:
    implicitly by the three SAP-based ones, explicitly by TAMSI); with the SAP-based ones the feedback
    linearisation adds ``plant_time_step`` B N^2 v (the implicit damping's share of the step, see
    :func:`~vsdrake.diagrams.inner_loop.add_inner_loop`). ``youla_period``: the inner Youla controllers
    discretised (Tustin) at this period, None: continuous. docs/performance.md measures them all against a
    tight continuous reference.
    """

    integrator: str = "runge_kutta3"
    accuracy: float | None = None
    max_step: float = 0.1
    error_control: bool = True
    plant_time_step: float = 0.0
    contact_approximation: str = "sap"
    youla_period: float | None = None

    def __post_init__(self):
        schemes = GetIntegrationSchemes()
        if self.integrator not in schemes:
            raise ConfigError(f"integration.integrator must be one of {schemes}; got {self.integrator!r}")
        for name in ("accuracy", "max_step", "plant_time_step", "youla_period"):
            v = getattr(self, name)
            if v is None and name in ("accuracy", "youla_period"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"integration.{name} must be a finite number; got {v!r}")
            if name == "plant_time_step" and v < 0:
                raise ConfigError(f"integration.plant_time_step must be >= 0 s (0: a continuous plant); got {v!r}")
            if name != "plant_time_step" and v <= 0:
                raise ConfigError(f"integration.{name} must be > 0; got {v!r}")
        if not isinstance(self.error_control, bool):
            raise ConfigError(f"integration.error_control must be true or false; got {self.error_control!r}")
        if self.contact_approximation not in CONTACT_APPROXIMATIONS:
            raise ConfigError(
                f"integration.contact_approximation must be one of {list(CONTACT_APPROXIMATIONS)}; "
                f"got {self.contact_approximation!r}"
            )

    def simulator_config(self, default_accuracy: float = 1e-3) -> SimulatorConfig:
        """This setting's ``SimulatorConfig`` (``default_accuracy`` where ``accuracy`` is None)."""
        accuracy = default_accuracy if self.accuracy is None else self.accuracy
        return SimulatorConfig(
            integration_scheme=self.integrator,
            max_step_size=self.max_step,
            accuracy=accuracy,
            use_error_control=self.error_control,
        )

    def plant_options(self) -> dict:
        """The inner loop's keywords (:func:`~vsdrake.diagrams.inner_loop.add_inner_loop`) of this setting."""
        return dict(
            time_step=float(self.plant_time_step),
            contact_approximation=self.contact_approximation,
            youla_period=self.youla_period,
        )


#: Named settings (docs/performance.md): "continuous" (the continuous plant and inner controllers, RK3 with
#: error control at the run's accuracy: the runs before the integration study, to the last digit), "reference"
#: (the same at accuracy 1e-8 and steps <= 1 ms: the study's reference) and "discrete" (the plant stepped by SAP
#: at 1 ms, the inner Youla controllers discretised at 1 ms).
INTEGRATION_PRESETS = {
    "continuous": Integration(),
    "reference": Integration(integrator="runge_kutta5", accuracy=1e-9, max_step=1e-3),
    "discrete": Integration(plant_time_step=1e-3, contact_approximation="sap", youla_period=1e-3),
}


def resolve_integration(spec) -> Integration:
    """A preset name (:data:`INTEGRATION_PRESETS`) or an :class:`Integration` -> the :class:`Integration`."""
    if isinstance(spec, Integration):
        return spec
    if isinstance(spec, str):
        if spec not in INTEGRATION_PRESETS:
            raise ConfigError(
                f"integration must be one of {sorted(INTEGRATION_PRESETS)} or an integration mapping; got {spec!r}"
            )
        return INTEGRATION_PRESETS[spec]
    raise ConfigError(f"integration must be a preset name or an Integration mapping; got {type(spec).__name__}")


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
