"""One-DoF (SISO) camera models of section 3.7.

Angles in radians. ``F`` is the focal length in the unit the image coordinate
should come out in (2.8 mm in section 5.4, or f_v in pixels).
"""

from __future__ import annotations

import numpy as np

from vsdrake.errors import InvalidArgumentError, VsdrakeError

__all__ = [
    "SisoDomainError",
    "siso_camera_on_robot",
    "siso_camera_on_robot_derivative",
    "siso_camera_on_robot_inverse",
    "siso_tool_Q",
    "siso_camera_and_tool",
    "siso_camera_and_tool_derivative",
    "siso_camera_and_tool_inverse",
    "siso_bearing",
    "siso_in_view",
]


class SisoDomainError(VsdrakeError, ValueError):
    """An image coordinate or angle outside the domain of a SISO map."""


def _check_positive(**kw):
    for k, v in kw.items():
        if not (np.isfinite(v) and v > 0):
            raise InvalidArgumentError(f"{k} must be a finite positive number; got {v!r}")


def siso_camera_on_robot(q_V, phi, F):
    """Eq. (3.170): v = F tan(phi + q_V)."""
    _check_positive(F=F)
    return F * np.tan(np.asarray(phi) + np.asarray(q_V))


def siso_camera_on_robot_derivative(q_V, phi, F):
    """dv/dq_V of eq. (3.170): F / cos^2(phi + q_V)."""
    _check_positive(F=F)
    return F / np.cos(np.asarray(phi) + np.asarray(q_V)) ** 2


def siso_camera_on_robot_inverse(v, phi, F):
    """Inverse of eq. (3.170): q_V = atan(v / F) - phi (principal branch)."""
    _check_positive(F=F)
    return np.arctan(np.asarray(v) / F) - np.asarray(phi)


def siso_tool_Q(q_T, L_VT, L_t):
    """Q(q_T) = L_t sin q_T / (L_VT - L_t cos q_T) of eq. (3.187)."""
    _check_positive(L_VT=L_VT, L_t=L_t)
    q_T = np.asarray(q_T, float)
    return L_t * np.sin(q_T) / (L_VT - L_t * np.cos(q_T))


def siso_camera_and_tool(q_T, q_V_bar, L_VT, L_t, F):
    """Eq. (3.187): v = F (Q + tan q_V) / (1 - Q tan q_V) = F tan(atan Q + q_V)."""
    _check_positive(F=F)
    Q = siso_tool_Q(q_T, L_VT, L_t)
    t = np.tan(q_V_bar)
    return F * (Q + t) / (1 - Q * t)


def siso_bearing(q_T, q_V_bar, L_VT, L_t):
    """The angle of I1 off the optical axis, atan(Q) + q_V (so v = F tan(bearing))."""
    return np.arctan(siso_tool_Q(q_T, L_VT, L_t)) + np.asarray(q_V_bar)


def siso_camera_and_tool_derivative(q_T, q_V_bar, L_VT, L_t, F):
    """dv/dq_T of eq. (3.187), via v = F tan(atan Q + q_V)."""
    q_T = np.asarray(q_T, float)
    Q = siso_tool_Q(q_T, L_VT, L_t)
    den = L_VT - L_t * np.cos(q_T)
    dQ = (L_t * np.cos(q_T) * den - L_t * np.sin(q_T) * L_t * np.sin(q_T)) / den**2
    b = np.arctan(Q) + q_V_bar
    return F / np.cos(b) ** 2 * dQ / (1 + Q**2)


def siso_camera_and_tool_inverse(v, q_V_bar, L_VT, L_t, F):
    """Corrected inverse of eq. (3.187) (eqs. 5.60-5.66 are wrong; docs/errata.md).

    With sigma = atan(v/F) - q_V, tan(sigma) = Q(q_T) gives
    L_VT sin(sigma) = L_t sin(q_T + sigma), so
    q_T = asin((L_VT / L_t) sin sigma) - sigma (principal branch).

    Raises
    ------
    SisoDomainError
        If |(L_VT / L_t) sin sigma| > 1: no tool angle produces that image coordinate.
    """
    _check_positive(F=F, L_VT=L_VT, L_t=L_t)
    sigma = np.arctan(np.asarray(v, float) / F) - q_V_bar
    arg = L_VT / L_t * np.sin(sigma)
    if np.any(np.abs(arg) > 1 + 1e-12):
        bad = float(np.max(np.abs(arg)))
        raise SisoDomainError(
            f"image coordinate out of range of the tool model: |(L_VT/L_t) sin(sigma)| = {bad:.4g} > 1; "
            f"valid sigma = atan(v/F) - q_V satisfies |sin sigma| <= L_t/L_VT = {L_t / L_VT:.4g}"
        )
    return np.arcsin(np.clip(arg, -1.0, 1.0)) - sigma


def siso_in_view(bearing, alpha):
    """|bearing| <= alpha / 2: the point is inside the angle of field (eq. 3.176)."""
    if not (0 < alpha < np.pi):
        raise InvalidArgumentError(f"angle of field alpha must be in (0, pi) rad; got {alpha}")
    return np.abs(np.asarray(bearing)) <= alpha / 2
