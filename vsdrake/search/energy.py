"""Estimated energy cost E(P_a, P_b) of moving the camera (section 4.2.4, eqs. 4.19-4.46).

Inner loop: feedback linearisation u = M(q) v + h(q, q_dot) and the corrected Youla
loop, so every joint follows T(s) = (3 tau s + 1)/(tau s + 1)^3 exactly (docs/errata.md Y1).
The reference is a step (tau_d = 0) or the delayed input of eq. (4.42),
r(t) = q_a + (q_b - q_a)(1 - exp(-t / tau_d)).

Closed-form joint response (derived by partial fractions, checked by simulation in
tests/search/test_energy.py), Delta = q_b - q_a, x = t/tau, tau_d != tau:

  q(t)/Delta - 1 = t^2 e^{-t/tau} / (tau (tau - tau_d)) - (tau + tau_d) t e^{-t/tau} / (tau - tau_d)^2
                   - tau^2 (tau - 3 tau_d) e^{-t/tau} / (tau - tau_d)^3
                   - tau_d^2 (3 tau - tau_d) e^{-t/tau_d} / (tau - tau_d)^3                      (4.45)
  q_dot(t)/Delta = -t^2 e^{-t/tau} / (tau^2 (tau - tau_d)) + (3 tau - tau_d) t e^{-t/tau} / (tau (tau - tau_d)^2)
                   - tau_d (3 tau - tau_d) e^{-t/tau} / (tau - tau_d)^3
                   + tau_d (3 tau - tau_d) e^{-t/tau_d} / (tau - tau_d)^3                        (4.46)
  v(t)/Delta     =  t^2 e^{-t/tau} / (tau^3 (tau - tau_d)) - (5 tau - 3 tau_d) t e^{-t/tau} / (tau^2 (tau - tau_d)^2)
                   + (3 tau - tau_d) e^{-t/tau} / (tau - tau_d)^3
                   - (3 tau - tau_d) e^{-t/tau_d} / (tau - tau_d)^3                              (4.44)

These equal the printed A_v..D_v (4.44) and A_Q..D_Q (4.45) after simplification; the
block printed under (4.46) repeats (4.45)'s coefficients (for q_dot, A = -tau^2/(tau - tau_d),
B = tau (3 tau - tau_d)/(tau - tau_d)^2, C = -tau^2 tau_d (3 tau - tau_d)/(tau - tau_d)^3,
D = tau_d^3 (3 tau - tau_d)/(tau - tau_d)^3 in the printed normalisation).

Electrical model (docs/errata.md D3): the plant input is u = (N K_m / R) V; the armature
current is i = (V - K_m N q_dot)/R (L/R = 3.3 us neglected); P = V i; E = sum_k int P_k dt
(eq. 4.19). With the *decoupled* model u_k = J_k v_k + b q_dot_k (J_k = M_kk, dominated by
the reflected rotor inertia J_m N^2; b = B N^2; Coriolis and gravity left out, see below)
and because int v q_dot dt = [q_dot^2/2] = 0 over a complete move,

  E_k = Delta_k^2 [ (c^2 J_k^2 / R) I_vv + (c b / R)(c b - K_m N) I_qq ],  c = R / (N K_m),

with I_vv = int v_hat^2 dt, I_qq = int q_dot_hat^2 dt of the unit responses: H2 norms,
computed exactly with a Lyapunov equation. Gravity is excluded: holding a pose costs
R i_g^2 per second wherever the camera is, which eq. (4.19) between fixed t_0, t_f cannot
attribute to a move (and Table 4.1's tau_d = 1 s value, 0.009 Ws over 3.5 s, shows the
dissertation did not include it either).

``model="literal"`` uses eq. (4.20) as printed (J_m/r, B/r with r = 1/N, i.e. J_m N and B N
on the joint side) for comparison with Table 4.1.

This module is pure numpy. What needs Drake (the mass-matrix diagonals, the simulated move, Table 4.1
with the link inertias, the calibration to it) is :mod:`vsdrake.diagrams.energy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from vsdrake.errors import InvalidArgumentError
from vsdrake.kinematics import inverse_kinematics
from vsdrake.models.irb4600 import IRB4600_ACTUATOR, ActuatorParameters
from vsdrake.search.space import camera_poses

__all__ = [
    "unit_response",
    "response_integrals",
    "settling_time",
    "check_taus",
    "EnergyModel",
    "energy_weights",
    "energy_cost",
    "energy_matrix",
    "TABLE_4_1",
    "P_INITIAL",
    "P_FINAL",
    "table_4_1_move",
]


def check_taus(tau, tau_d):
    if not (math.isfinite(tau) and tau > 0):
        raise InvalidArgumentError(f"tau_in must be > 0 s; got {tau!r}")
    if not (math.isfinite(tau_d) and tau_d >= 0):
        raise InvalidArgumentError(f"tau_delay must be >= 0 s; got {tau_d!r}")


def unit_response(t, tau: float = 0.01, tau_d: float = 0.0):
    """(q_hat, q_dot_hat, v_hat) for a unit move (Delta = 1, q_a = 0): eqs. (4.34)-(4.36), (4.44)-(4.46).

    At tau_d == tau (|tau_d - tau| < 1e-4 tau) the repeated-pole limit is used.
    """
    check_taus(tau, tau_d)
    t = np.asarray(t, float)
    e = np.exp(-t / tau)
    if tau_d == 0:
        q = 1 + (t**2 / tau**2 - t / tau - 1) * e
        qd = (3 * t / tau**2 - t**2 / tau**3) * e
        v = (t**2 / tau**4 - 5 * t / tau**3 + 3 / tau**2) * e
        return q, qd, v
    if abs(tau_d - tau) < 1e-4 * tau:  # repeated pole: (3 tau s + 1)/(tau s + 1)^4 (exact limit)
        x = t / tau
        q = 1 + (x**3 / 3 - x**2 / 2 - x - 1) * e
        qd = (-(x**3) / 3 + 1.5 * x**2) * e / tau
        v = (x**3 / 3 - 2.5 * x**2 + 3 * x) * e / tau**2
        return q, qd, v
    k = tau - tau_d
    ed = np.exp(-t / tau_d)
    w = 3 * tau - tau_d
    q = (
        1
        + t**2 * e / (tau * k)
        - (tau + tau_d) * t * e / k**2
        - tau**2 * (tau - 3 * tau_d) * e / k**3
        - tau_d**2 * w * ed / k**3
    )
    qd = -(t**2) * e / (tau**2 * k) + w * t * e / (tau * k**2) - tau_d * w * e / k**3 + tau_d * w * ed / k**3
    v = t**2 * e / (tau**3 * k) - (5 * tau - 3 * tau_d) * t * e / (tau**2 * k**2) + w * e / k**3 - w * ed / k**3
    return q, qd, v


def _transfer_functions(tau, tau_d):
    """Numerator/denominator (s-polynomials) of q_dot_hat(s) and v_hat(s) (impulse responses)."""
    num = np.array([3 * tau, 1.0])
    den = np.polymul(np.polymul([tau, 1.0], [tau, 1.0]), [tau, 1.0])
    if tau_d > 0:
        den = np.polymul(den, [tau_d, 1.0])
    return (num, den), (np.polymul(num, [1.0, 0.0]), den)


def _h2_squared(num, den) -> float:
    """int_0^inf g(t)^2 dt for the impulse response of a strictly proper num/den (Lyapunov)."""
    den = np.asarray(den, float)
    num = np.asarray(num, float)
    a = den / den[0]
    b = num / den[0]
    n = len(a) - 1
    b = np.r_[np.zeros(n - len(b)), b]
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = b[None, :]
    P = solve_continuous_lyapunov(A, -B @ B.T)
    return float((C @ P @ C.T)[0, 0])


@lru_cache(maxsize=256)
def response_integrals(tau: float = 0.01, tau_d: float = 0.0) -> tuple[float, float]:
    """(I_vv, I_qq) = (int v_hat^2 dt, int q_dot_hat^2 dt) of a unit move, exact."""
    check_taus(tau, tau_d)
    (nq, dq), (nv, dv) = _transfer_functions(tau, tau_d)
    return _h2_squared(nv, dv), _h2_squared(nq, dq)


def settling_time(tau: float = 0.01, tau_d: float = 0.0, band: float = 0.02) -> float:
    """2 % settling time of the unit move q_hat (last time |q_hat - 1| > band)."""
    check_taus(tau, tau_d)
    T = 12 * tau + 10 * tau_d
    t = np.linspace(0, T, 200001)
    q, _, _ = unit_response(t, tau, tau_d)
    out = np.nonzero(np.abs(q - 1) > band)[0]
    return float(t[out[-1] + 1]) if len(out) else 0.0


@dataclass(frozen=True)
class EnergyModel:
    """Parameters of E(P_a, P_b).

    model : "reflected" (default, physical: u = M_kk v + B N^2 q_dot, M including J_m N^2)
            or "literal" (eq. 4.20 as printed: J_m/r and B/r with r = 1/N -> J_m N, B N, plus the
            link inertia when ``M_diag`` is given).
    """

    tau_in: float = 0.01
    tau_delay: float = 0.0
    actuator: ActuatorParameters = IRB4600_ACTUATOR
    model: str = "reflected"

    def __post_init__(self):
        check_taus(self.tau_in, self.tau_delay)
        if self.model not in ("reflected", "literal"):
            raise InvalidArgumentError(f"model must be 'reflected' or 'literal'; got {self.model!r}")

    @property
    def rotor_inertia(self) -> float:
        a = self.actuator
        return a.J_m * a.N**2 if self.model == "reflected" else a.J_m * a.N

    @property
    def damping(self) -> float:
        a = self.actuator
        return a.B * a.N**2 if self.model == "reflected" else a.B * a.N


def energy_weights(model: EnergyModel, J) -> tuple[np.ndarray, float]:
    """(w_v(J), w_q): E_k = Delta_k^2 (w_v J_k^2-term + w_q); returns coefficient arrays."""
    a = model.actuator
    c = a.R / (a.N * a.K_m)
    Ivv, Iqq = response_integrals(model.tau_in, model.tau_delay)
    J = np.asarray(J, float)
    b = model.damping
    return (c * c / a.R) * J**2 * Ivv, (c * b / a.R) * (c * b - a.K_m * a.N) * Iqq


def _joint_inertia(model: EnergyModel, M_diag_a=None, M_diag_b=None):
    """J_k: mean of the endpoint mass-matrix diagonals (if given) or the rotor inertia alone."""
    if M_diag_a is None:
        return model.rotor_inertia
    Ja = np.asarray(M_diag_a, float)
    Jb = np.asarray(M_diag_b if M_diag_b is not None else M_diag_a, float)
    J = 0.5 * (Ja + Jb)
    if model.model == "literal":  # M from Drake includes J_m N^2; swap in J_m N
        a = model.actuator
        J = J - a.J_m * a.N**2 + a.J_m * a.N
    return J


def energy_cost(q_a, q_b, model: EnergyModel = EnergyModel(), *, M_diag_a=None, M_diag_b=None, per_joint=False):
    """E(P_a, P_b) in W s for joint configurations q_a -> q_b (broadcasting over leading axes)."""
    q_a = np.asarray(q_a, float)
    q_b = np.asarray(q_b, float)
    J = _joint_inertia(model, M_diag_a, M_diag_b)
    wv, wq = energy_weights(model, J)
    E = (q_b - q_a) ** 2 * (wv + wq)
    return E if per_joint else E.sum(axis=-1)


def energy_matrix(q, model: EnergyModel = EnergyModel(), *, M_diag=None, rows=None) -> np.ndarray:
    """E[i, j] = E(node i -> node j) for joint configurations q (m, 6); ``rows`` restricts i.

    Vectorised: one (len(rows), m, 6) evaluation.
    """
    q = np.asarray(q, float)
    qi = q if rows is None else q[np.atleast_1d(rows)]
    if M_diag is None:
        return energy_cost(qi[:, None, :], q[None, :, :], model)
    M_diag = np.asarray(M_diag, float)
    Mi = M_diag if rows is None else M_diag[np.atleast_1d(rows)]
    return energy_cost(qi[:, None, :], q[None, :, :], model, M_diag_a=Mi[:, None, :], M_diag_b=M_diag[None, :, :])


#: Table 4.1 as printed: tau_delay (s) -> (E (W s), t_s (s)).
TABLE_4_1 = {
    0.0: (10.895, 0.07),
    0.2: (0.102, 0.73),
    0.4: (0.030, 1.42),
    0.6: (0.016, 2.11),
    0.8: (0.011, 2.80),
    1.0: (0.009, 3.49),
}
P_INITIAL = (-0.30, 0.05, 1.20)
P_FINAL = (-0.45, 0.45, 1.20)


def table_4_1_move(L_CE: float = 0.017):
    """(q_a, q_b) of section 4.2.4's move P_initial -> P_final.

    P is taken as the camera centre C in V-bar, with section 4.3.3's orientation (optical axis
    down, baseline along X-bar_V; R_VC = diag(1, -1, -1)); ee = C + L_CE up. q_a by Table 3.2's
    default branch, q_b the branch nearest q_a.
    """
    X = camera_poses([P_INITIAL, P_FINAL])
    X[:, :3, 3] -= L_CE * X[:, :3, 2]
    q_a = inverse_kinematics(X[0])
    return q_a, inverse_kinematics(X[1], q_prev=q_a)
