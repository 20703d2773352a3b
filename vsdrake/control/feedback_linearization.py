"""Feedback linearisation of the SISO outer loops (sections 5.2.2, 5.3.2, Appendix E).

The closed inner loop T_inner = (3 tau s + 1)/(tau s + 1)^3 is written with a
state W (eqs. 5.25, 5.27)::

    tau^3 W''' + 3 tau^2 W'' + 3 tau W' + W = u       (u = q_feedback, the inner-loop reference)
    q = 3 tau W' + W,   q~ = q + d                    (d: joint disturbance)

and the image coordinate is y = h(q~) with h the SISO camera model
(eq. 3.170: h = F tan(phi + q~); eq. 3.187: h = F tan(atan Q(q~) + q_V)).
Differentiating y twice along the W dynamics gives (eq. 5.29)

    y'' = R(W, W', W'') + G(W, W', W'') u

and the nonlinear interface u = (U - R)/G (eq. 5.47) makes y'' = U, the
nominal plant 1/s^2 (eq. 5.37). With theta = q~ = 3 tau W' + W + d and
theta' = 3 tau W'' + W':

visual (eqs. 5.30-5.31, correct as printed in chapter 5)::

    R = 2 F sec^2(b) tan(b) theta'^2 - F sec^2(b) (8 W'' + 9 W'/tau + 3 W/tau^2),   b = phi + theta
    G = 3 F sec^2(b) / tau^2

tool (eqs. 5.67-5.71 with the slip fixed: the B term carries theta'^2, not theta')::

    R = 2 F sec^2(b) tan(b) A^2 theta'^2 + F sec^2(b) B theta'^2 - F sec^2(b) A (8 W'' + 9 W'/tau + 3 W/tau^2)
    G = 3 F sec^2(b) A / tau^2,      b = sigma + q_V,  sigma = atan Q(theta)
    A = d sigma/d theta = (L_VT L_t cos theta - L_t^2) / (L_t^2 + L_VT^2 - 2 L_t L_VT cos theta)
    B = d A/d theta    = L_t L_VT sin theta (L_t^2 - L_VT^2) / (L_t^2 + L_VT^2 - 2 L_t L_VT cos theta)^2

:func:`derive_R_G` re-derives both with sympy (used by the tests).

The text evaluates R and G with the true disturbance d (eqs. 5.30, 5.69).
The models below take d as an argument; :meth:`disturbance_from_feature`
recovers it from the fed-back image coordinate (d = h^-1(y) - q), which is what
a realisable controller can do, and is exact when y is the measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsdrake.control.youla import DEFAULT_TAU_IN, ParameterRangeError
from vsdrake.errors import InvalidArgumentError
from vsdrake.maps.siso import siso_camera_and_tool, siso_camera_and_tool_inverse, siso_camera_on_robot

__all__ = [
    "theta_dot_dot_terms",
    "visual_R_G",
    "tool_R_G",
    "VisualFLModel",
    "ToolFLModel",
    "state_transformation_realization",
    "derive_R_G",
]


def _pos(name, v):
    if not (np.isfinite(v) and v > 0):
        raise ParameterRangeError(f"{name} must be a finite number > 0; got {v!r}")
    return float(v)


def theta_dot_dot_terms(W, Wd, Wdd, tau):
    """theta'' = drift + (3/tau^2) u with drift = -(8 W'' + 9 W'/tau + 3 W/tau^2) (Appendix E, E6-E7)."""
    return -(8.0 * Wdd + 9.0 * Wd / tau + 3.0 * W / tau**2), 3.0 / tau**2


def visual_R_G(W, Wd, Wdd, *, phi, d, F, tau, xp=np):
    """R and G of eqs. 5.30-5.31 (SISO camera-on-robot, v = F tan(phi + q~)).

    ``xp`` is the math module (``numpy`` for arrays, ``math`` for fast scalars).
    """
    b = phi + 3 * tau * Wd + W + d
    thd = 3 * tau * Wdd + Wd
    sec2 = 1.0 / xp.cos(b) ** 2
    drift, gain = theta_dot_dot_terms(W, Wd, Wdd, tau)
    R = 2 * F * sec2 * xp.tan(b) * thd**2 + F * sec2 * drift
    G = F * sec2 * gain
    return R, G


def _tool_A_B(theta, L_VT, L_t, xp=np):
    c, s = xp.cos(theta), xp.sin(theta)
    D = L_t**2 + L_VT**2 - 2 * L_t * L_VT * c
    A = (L_VT * L_t * c - L_t**2) / D
    B = L_t * L_VT * s * (L_t**2 - L_VT**2) / D**2
    return A, B


def tool_R_G(W, Wd, Wdd, *, q_V_bar, d, L_VT, L_t, F, tau, xp=np):
    """R and G of eqs. 5.67-5.71 with the theta'^2 slip fixed (SISO camera-and-tool).

    ``xp`` as in :func:`visual_R_G`.
    """
    theta = 3 * tau * Wd + W + d
    thd = 3 * tau * Wdd + Wd
    atan2 = xp.arctan2 if xp is np else xp.atan2
    sigma = atan2(L_t * xp.sin(theta), L_VT - L_t * xp.cos(theta))
    A, B = _tool_A_B(theta, L_VT, L_t, xp)
    b = sigma + q_V_bar
    sec2 = 1.0 / xp.cos(b) ** 2
    drift, gain = theta_dot_dot_terms(W, Wd, Wdd, tau)
    R = 2 * F * sec2 * xp.tan(b) * A**2 * thd**2 + F * sec2 * B * thd**2 + F * sec2 * A * drift
    G = F * sec2 * A * gain
    return R, G


def _scalars(*xs) -> bool:
    return all(isinstance(x, (float, int)) for x in xs)


@dataclass(frozen=True)
class VisualFLModel:
    """Feedback-linearisation model of the SISO visual loop (camera on robot, eq. 3.170)."""

    phi: float
    F: float = 2.8
    tau: float = DEFAULT_TAU_IN

    def __post_init__(self):
        _pos("F", self.F)
        _pos("tau", self.tau)
        if not abs(self.phi) < math.pi / 2:
            raise ParameterRangeError(f"phi must be in (-90 deg, 90 deg); got {math.degrees(self.phi):.4g} deg")

    def output(self, theta):
        """y = F tan(phi + theta), theta = q~."""
        return siso_camera_on_robot(theta, self.phi, self.F)

    def R_G(self, W, Wd, Wdd, d=0.0):
        xp = math if _scalars(W, Wd, Wdd, d) else np
        return visual_R_G(W, Wd, Wdd, phi=self.phi, d=d, F=self.F, tau=self.tau, xp=xp)

    def angle_from_feature(self, y):
        """theta = q~ with F tan(phi + q~) = y (principal branch)."""
        if _scalars(y):
            return math.atan(y / self.F) - self.phi
        return np.arctan(np.asarray(y) / self.F) - self.phi

    def disturbance_from_feature(self, y, W, Wd):
        """d = h^-1(y) - q with q = 3 tau W' + W (eq. 5.27)."""
        return self.angle_from_feature(y) - (3 * self.tau * Wd + W)


@dataclass(frozen=True)
class ToolFLModel:
    """Feedback-linearisation model of the SISO tool loop (camera and tool, eq. 3.187)."""

    q_V_bar: float
    L_VT: float = 4.2
    L_t: float = 0.135
    F: float = 2.8
    tau: float = DEFAULT_TAU_IN

    def __post_init__(self):
        for k in ("L_VT", "L_t", "F", "tau"):
            _pos(k, getattr(self, k))
        if self.L_t >= self.L_VT:
            raise ParameterRangeError(f"need L_t < L_VT; got L_t = {self.L_t}, L_VT = {self.L_VT}")

    def output(self, theta):
        return siso_camera_and_tool(theta, self.q_V_bar, self.L_VT, self.L_t, self.F)

    def R_G(self, W, Wd, Wdd, d=0.0):
        xp = math if _scalars(W, Wd, Wdd, d) else np
        return tool_R_G(
            W, Wd, Wdd, q_V_bar=self.q_V_bar, d=d, L_VT=self.L_VT, L_t=self.L_t, F=self.F, tau=self.tau, xp=xp
        )

    def angle_from_feature(self, y):
        """theta = q~_T from the corrected inverse (principal branch |theta| < acos(L_t/L_VT)).

        Scalars take a ``math`` path with the same formula and domain check as
        :func:`vsdrake.maps.siso.siso_camera_and_tool_inverse`.
        """
        if _scalars(y):
            sigma = math.atan(y / self.F) - self.q_V_bar
            arg = self.L_VT / self.L_t * math.sin(sigma)
            if abs(arg) > 1 + 1e-12:
                return siso_camera_and_tool_inverse(y, self.q_V_bar, self.L_VT, self.L_t, self.F)  # raises
            return math.asin(max(-1.0, min(1.0, arg))) - sigma
        return siso_camera_and_tool_inverse(y, self.q_V_bar, self.L_VT, self.L_t, self.F)

    def disturbance_from_feature(self, y, W, Wd):
        return self.angle_from_feature(y) - (3 * self.tau * Wd + W)


def state_transformation_realization(tau: float = DEFAULT_TAU_IN):
    """(A, B, C, D, 0) of the state transformation block of Fig. 5.7 (eqs. 5.44-5.46); the Drake
    ``LinearSystem`` is :func:`vsdrake.systems.linear.state_transformation_system`.

    Input [q, q_dot], output [W, W', W'']: W = q/(3 tau s + 1), W' = q_dot/(3 tau s + 1),
    W'' = s q_dot/(3 tau s + 1) = (q_dot - W')/(3 tau). Exact (for zero initial
    conditions) because q = (3 tau s + 1) W.
    """
    tau = _pos("tau", tau)
    k = 1.0 / (3 * tau)
    A = -k * np.eye(2)
    B = k * np.eye(2)
    C = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, -k]])
    D = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, k]])
    return A, B, C, D, 0.0


def derive_R_G(kind: str = "visual"):
    """Derive R and G symbolically (sympy) by differentiating y = h(theta) twice along the W dynamics.

    Returns
    -------
    (R, G, symbols) : sympy expressions and a dict of the symbols used
        (W, Wd, Wdd, u, tau, F, d, and phi or q_V, L_VT, L_t).
    """
    import sympy as sp

    W, Wd, Wdd, u, d = sp.symbols("W Wd Wdd u d", real=True)
    tau, F = sp.symbols("tau F", positive=True)
    theta = 3 * tau * Wd + W + d
    syms = dict(W=W, Wd=Wd, Wdd=Wdd, u=u, tau=tau, F=F, d=d)
    if kind == "visual":
        phi = sp.symbols("phi", real=True)
        syms["phi"] = phi
        y = F * sp.tan(phi + theta)
    elif kind == "tool":
        qV = sp.symbols("q_V", real=True)
        L_VT, L_t = sp.symbols("L_VT L_t", positive=True)
        syms.update(q_V=qV, L_VT=L_VT, L_t=L_t)
        Q = L_t * sp.sin(theta) / (L_VT - L_t * sp.cos(theta))
        y = F * (Q + sp.tan(qV)) / (1 - Q * sp.tan(qV))  # eq. 3.187 literally
    else:
        raise InvalidArgumentError(f"kind must be 'visual' or 'tool'; got {kind!r}")
    Wddd = (u - W - 3 * tau * Wd - 3 * tau**2 * Wdd) / tau**3  # eq. 5.25 / E6

    def ddt(expr):
        return sp.diff(expr, W) * Wd + sp.diff(expr, Wd) * Wdd + sp.diff(expr, Wdd) * Wddd

    y2 = ddt(ddt(y))
    G = sp.diff(y2, u)
    R = y2.subs(u, 0)
    return R, G, syms
