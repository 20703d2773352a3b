"""diagrams.simulation: the one simulation path (SimulatorConfig, LogVectorOutput, Meshcat recording)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator

from vsdrake.diagrams.simulation import INITIAL_STEP_SIZE_TARGET, simulate_logged, simulator_config


def _ramp():
    """x' = 2 (x(0) = 1): exported output "x" = 1 + 2 t."""
    b = DiagramBuilder()
    src = b.AddSystem(ConstantVectorSource([2.0]))
    integ = b.AddNamedSystem("integrator", Integrator(1))
    b.Connect(src.get_output_port(), integ.get_input_port())
    b.ExportOutput(integ.get_output_port(), "x")
    return b.Build()


def test_the_initial_step_target_is_drakes_default_simulators():
    """ApplySimulatorConfig leaves the first step unset; simulate_logged requests the default Simulator's, so the
    runs before and after the move to SimulatorConfig agree to the last digit (tests/golden)."""
    assert Simulator(_ramp()).get_integrator().get_initial_step_size_target() == INITIAL_STEP_SIZE_TARGET


def test_simulate_logged_logs_every_output_and_initializes():
    def initialize(system, root_context):  # simulate_logged passes the root context
        integ = system.GetSubsystemByName("integrator")
        integ.set_integral_value(integ.GetMyMutableContextFromRoot(root_context), [1.0])

    series, wall = simulate_logged(
        _ramp(), "ramp", ("x",), 0.5, simulator_config(1e-6), log_period=0.1, initialize=initialize
    )
    assert set(series) == {"t", "x"} and wall >= 0
    np.testing.assert_allclose(series["t"], np.arange(0, 0.51, 0.1), atol=1e-12)
    np.testing.assert_allclose(series["x"][:, 0], 1.0 + 2.0 * series["t"], rtol=1e-9)


def test_simulator_config_rejects_a_bad_accuracy():
    with pytest.raises(ValueError, match="accuracy must be > 0"):
        simulator_config(0.0)
