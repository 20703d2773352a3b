"""The chapter-5 transfer functions as Drake ``LinearSystem``s (the realisations are pure: :mod:`vsdrake.control`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import Adder, LinearSystem, MatrixGain, Multiplexer, PassThrough

from vsdrake.control.antiwindup import conditioned_matrices
from vsdrake.control.feedback_linearization import state_transformation_realization
from vsdrake.control.youla import DEFAULT_TAU_IN, inner_loop_model_realization, tf_realization

__all__ = [
    "to_linear_system",
    "inner_loop_model_system",
    "state_transformation_system",
    "ConditionedController",
    "add_conditioned_controller",
]


def to_linear_system(
    tf, n_channels: int = 1, *, time_period: float | None = None, discretization: str = "zoh"
) -> LinearSystem:
    """A ``LinearSystem`` realising the python-control ``tf`` on each of ``n_channels`` channels (tf ⊗ I_n),
    discretised at ``time_period`` if given (:func:`vsdrake.control.youla.tf_realization`)."""
    return LinearSystem(*tf_realization(tf, n_channels, time_period=time_period, discretization=discretization))


def inner_loop_model_system(
    tau: float = DEFAULT_TAU_IN, n_channels: int = 1, *, with_rate: bool = False
) -> LinearSystem:
    """The closed inner joint loop T_inner ⊗ I_n (output [q; q_dot] with ``with_rate``)."""
    return LinearSystem(*inner_loop_model_realization(tau, n_channels, with_rate=with_rate))


def state_transformation_system(tau: float = DEFAULT_TAU_IN) -> LinearSystem:
    """The state transformation block of Fig. 5.7 (eqs. 5.44-5.46): [q, q_dot] -> [W, W', W'']."""
    return LinearSystem(*state_transformation_realization(tau))


@dataclass
class ConditionedController:
    """Ports of :func:`add_conditioned_controller`: ``error`` (e), ``correction`` (realised minus commanded
    output) in; ``output`` (the controller's output) out; ``feedthrough`` is its D."""

    error: object
    correction: object
    output: object
    feedthrough: np.ndarray


def add_conditioned_controller(builder, name: str, controller: LinearSystem) -> ConditionedController:
    """Add continuous biproper ``controller`` conditioned against windup (:mod:`vsdrake.control.antiwindup`).

    Its dynamics take [e; correction] with B D^-1 on the correction and no feedthrough (so a correction that
    depends on the output closes no algebraic loop); the output is C x + D e. With the correction at zero it is
    ``controller`` exactly.
    """
    A, B, C, D = conditioned_matrices(controller.A(), controller.B(), controller.C(), controller.D())
    n = controller.num_inputs()
    error = builder.AddNamedSystem(f"{name}_error", PassThrough(n))
    inputs = builder.AddNamedSystem(f"{name}_inputs", Multiplexer([n, n]))
    dynamics = builder.AddNamedSystem(name, LinearSystem(A, B, C, np.zeros_like(D)))
    feedthrough = builder.AddNamedSystem(f"{name}_feedthrough", MatrixGain(np.asarray(controller.D())))
    output = builder.AddNamedSystem(f"{name}_output", Adder(2, controller.num_outputs()))
    builder.Connect(error.get_output_port(), inputs.get_input_port(0))
    builder.Connect(error.get_output_port(), feedthrough.get_input_port())
    builder.Connect(inputs.get_output_port(0), dynamics.get_input_port())
    builder.Connect(dynamics.get_output_port(), output.get_input_port(0))
    builder.Connect(feedthrough.get_output_port(), output.get_input_port(1))
    return ConditionedController(
        error=error.get_input_port(),
        correction=inputs.get_input_port(1),
        output=output.get_output_port(),
        feedthrough=np.asarray(controller.D()),
    )
