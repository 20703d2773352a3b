"""How well the camera measures the tool: rank, conditioning and the predicted pose error of J_H.

A feature error with independent components of standard deviation sigma (px) gives, to first
order, the joint-space covariance of the least-squares estimate

    Sigma_q = sigma^2 (J_H^T J_H)^+                              (J_H = dH/dq_T, eq. 6.13)

(the pseudo-inverse: with the dissertation's two on-axis markers J_H has rank 5 and q6 is not
measured; it moves neither the tip nor the tool axis). The tool tip's position error and the
tool axis's angular error follow through the geometric Jacobian: v_tip = v_E + w x r_tip,
delta a = w x a.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import forward_kinematics, geometric_jacobian, validate_q
from vsdrake.maps.mimo import ToolModel, h_jacobian

__all__ = ["ToolObservability", "tool_observability"]


@dataclass(frozen=True)
class ToolObservability:
    """Result of :func:`tool_observability` (lengths in mm, angles in degrees, at ``sigma_px``)."""

    rank: int
    singular_values: np.ndarray
    condition_number: float
    sigma_px: float
    tip_position_std_mm: float
    tip_position_std_xyz_mm: np.ndarray
    tool_axis_std_deg: float

    def as_dict(self) -> dict:
        return {
            "rank": self.rank,
            "singular_values": [float(s) for s in self.singular_values],
            "condition_number": self.condition_number,
            "sigma_px": self.sigma_px,
            "tip_position_std_mm": self.tip_position_std_mm,
            "tip_position_std_xyz_mm": [float(s) for s in self.tip_position_std_xyz_mm],
            "tool_axis_std_deg": self.tool_axis_std_deg,
        }


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def tool_observability(
    q_T, model: ToolModel, *, tip=(0.0, 0.0, 0.127), sigma_px: float = 0.1, rank_tol: float = 1e-9
) -> ToolObservability:
    """Rank and condition number of J_H at ``q_T``, and the predicted tip / tool-axis error at ``sigma_px``.

    Parameters
    ----------
    q_T : (6,) joints of the tool robot (rad).
    model : ToolModel
    tip : (3,) tool tip in the ee frame (m); default (0, 0, L_tool).
    sigma_px : float
        Standard deviation of every feature coordinate (px).
    rank_tol : float
        Singular values below ``rank_tol`` x the largest count as zero. The condition number is
        that of the observable part (largest / smallest non-zero singular value).
    """
    if not (np.isfinite(sigma_px) and sigma_px > 0):
        raise InvalidArgumentError(f"sigma_px must be > 0; got {sigma_px!r}")
    q_T = validate_q(q_T)
    J = h_jacobian(q_T, model)
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    keep = s > rank_tol * s[0]
    rank = int(np.count_nonzero(keep))
    # Sigma_q = sigma^2 (J^T J)^+ on the same modes the rank counts
    cov_q = sigma_px**2 * (Vt[keep].T / s[keep] ** 2) @ Vt[keep]
    X = forward_kinematics(q_T, model.params)
    Jg = geometric_jacobian(q_T, model.params)
    Jv, Jw = Jg[:3], Jg[3:]
    r_tip = X[:3, :3] @ np.asarray(tip, float)
    J_tip = Jv - _skew(r_tip) @ Jw
    cov_tip = J_tip @ cov_q @ J_tip.T * 1e6  # mm^2
    a = X[:3, 2]
    P = np.eye(3) - np.outer(a, a)  # rotations about a leave the axis where it is
    cov_w = P @ Jw @ cov_q @ Jw.T @ P
    return ToolObservability(
        rank=rank,
        singular_values=s,
        condition_number=float(s[0] / s[rank - 1]),
        sigma_px=float(sigma_px),
        tip_position_std_mm=float(np.sqrt(np.trace(cov_tip))),
        tip_position_std_xyz_mm=np.sqrt(np.diag(cov_tip)),
        tool_axis_std_deg=float(np.degrees(np.sqrt(np.trace(cov_w)))),
    )
