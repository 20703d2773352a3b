"""The chapter-5 transfer functions as Drake ``LinearSystem``s (the realisations are pure: :mod:`vsdrake.control`)."""

from __future__ import annotations

from pydrake.systems.primitives import LinearSystem

from vsdrake.control.feedback_linearization import state_transformation_realization
from vsdrake.control.youla import DEFAULT_TAU_IN, inner_loop_model_realization, tf_realization

__all__ = ["to_linear_system", "inner_loop_model_system", "state_transformation_system"]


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
