"""Anti-windup by conditioning (Hanus, Kinnaert and Henrotte, Automatica 23(6), 1987): the realisable reference.

A biproper controller x' = A x + B e, v = C x + D e (continuous, or x+ = ... discrete) whose output
is limited to v_applied is *conditioned* by driving its state with the input that would have produced
v_applied:

    e_r = e + D^-1 (v_applied - v)        x' = A x + B e_r = A x + B e + B D^-1 (v_applied - v)

Unsaturated, v_applied = v and the controller is unchanged (same transfer function, bit for bit in
the diagram, since the extra input is then exactly 0). Saturated, its state follows
x' = (A - B D^-1 C) x + B D^-1 v_applied: the controller's zeros, stable for every Youla controller of
this project (the inner Gc's zero is -1/(3 tau); the outer C(s)'s triple zero -1/tau_in), so it cannot
wind up. In a cascade the same rule gives the outer loop its realisable reference: the inner
reference that would not have saturated is r + D_in^-1 (v_applied - v) (docs/limits.md).
"""

from __future__ import annotations

import numpy as np

from vsdrake.errors import InvalidArgumentError

__all__ = ["conditioned_matrices", "conditioned_zeros"]


def conditioned_matrices(A, B, C, D):
    """(A, [B, B D^-1], C, [D, 0]): the conditioned controller with inputs [e; v_applied - v]."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C, D))
    if D.shape[0] != D.shape[1] or abs(np.linalg.det(D)) < 1e-300:
        raise InvalidArgumentError(
            f"conditioning needs a biproper controller (square, invertible D); got D of shape {D.shape}: {D.tolist()}"
        )
    D_inv = np.linalg.inv(D)
    return A, np.hstack([B, B @ D_inv]), C, np.hstack([D, np.zeros_like(D)])


def conditioned_zeros(A, B, C, D) -> np.ndarray:
    """Eigenvalues of A - B D^-1 C: the conditioned controller's state dynamics while saturated."""
    A, B, C, D = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C, D))
    return np.linalg.eigvals(A - B @ np.linalg.solve(D, C))
