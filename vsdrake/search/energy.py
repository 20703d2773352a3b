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
current is i = (V - K_m N q_dot)/R (eq. 3.108 neglects L: L/R = 3.3 ms, a third of tau_in); P = V i;
E = sum_k int P_k dt (eq. 4.19). With the *decoupled* model u_k = J_k v_k + b q_dot_k (J_k = M_kk, dominated by
the reflected rotor inertia J_m N^2; b = B N^2; Coriolis and gravity left out, see below)
and because int v q_dot dt = [q_dot^2/2] = 0 over a complete move,

  E_k = Delta_k^2 [ (c^2 J_k^2 / R) I_vv + (c b / R)(c b - K_m N) I_qq ],  c = R / (N K_m),

with I_vv = int v_hat^2 dt, I_qq = int q_dot_hat^2 dt of the unit responses: H2 norms,
computed exactly with a Lyapunov equation. Gravity is excluded: holding a pose costs
R i_g^2 per second wherever the camera is, which eq. (4.19) between fixed t_0, t_f cannot
attribute to a move (and Table 4.1's tau_d = 1 s value, 0.009 Ws over 3.5 s, shows the
dissertation did not include it either).

The armature inductance (eqs. 3.100, 4.25-4.27; docs/errata.md E8). For the same motion the current
is the same (the torque N K_m i moves the joint), and eq. (3.100) with L kept adds L di/dt to the voltage:
V_L = R i + L di/dt + K_m N q_dot. Its share of the energy is int L (di/dt) i dt = L/2 (i_end^2 - i_start^2),
zero from rest to rest, so E is unchanged (:func:`move_energy`); the voltage is not (:func:`move_voltage`,
:func:`peak_voltage`): di/dt = (c J_k v_dot + (c b - K_m N) v)/R needs the jerk v_dot of the response
(:func:`unit_jerk`). At tau_d = 0 the reference is a step, v jumps to 3 Delta/tau^2 and so does i: with L
that takes a voltage impulse L i(0+) delta(t) (the peak voltage is unbounded) and stores L i(0+)^2/2 in the
inductance, which the move returns.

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
    "unit_jerk",
    "response_integrals",
    "settling_time",
    "check_taus",
    "EnergyModel",
    "energy_weights",
    "energy_cost",
    "energy_matrix",
    "move_current",
    "move_voltage",
    "move_energy",
    "peak_voltage",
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


def unit_jerk(t, tau: float = 0.01, tau_d: float = 0.0):
    """v_hat_dot(t) for t > 0: the time derivative of :func:`unit_response`'s v_hat (the jerk of a unit move).

    Differentiated term by term from eqs. (4.34), (4.44) (and the repeated-pole limit). At tau_d = 0 the
    reference is a step and v_hat jumps from 0 to 3/tau^2 at t = 0: that jump (an impulse in the jerk) is
    not included; the value at t = 0 is the limit from the right, -8/tau^3.
    """
    check_taus(tau, tau_d)
    t = np.asarray(t, float)
    e = np.exp(-t / tau)
    if tau_d == 0:
        return (-(t**2) / tau**5 + 7 * t / tau**4 - 8 / tau**3) * e
    if abs(tau_d - tau) < 1e-4 * tau:
        x = t / tau
        return (-(x**3) / 3 + 3.5 * x**2 - 8 * x + 3) * e / tau**3
    k = tau - tau_d
    ed = np.exp(-t / tau_d)
    w = 3 * tau - tau_d
    p = 5 * tau - 3 * tau_d
    return (
        -(t**2) * e / (tau**4 * k)
        + t * e * (2 / (tau**3 * k) + p / (tau**3 * k**2))
        - p * e / (tau**2 * k**2)
        - w * e / (tau * k**3)
        + w * ed / (tau_d * k**3)
    )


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


def move_current(t, q_a, q_b, model: EnergyModel = EnergyModel(), *, M_diag_a=None, M_diag_b=None):
    """(i, di/dt) of the six motors along the closed-form move q_a -> q_b (arrays (len(t), 6); A, A/s).

    The decoupled model of :func:`energy_cost`: the electrical torque N K_m i = J_k v + (b - N^2 K_m^2/R) q_dot
    (eqs. 3.110-3.112, 4.24: i = (c J_k v + (c b - K_m N) q_dot)/R with c = R/(N K_m)), so
    di/dt = (c J_k v_dot + (c b - K_m N) v)/R with v_dot from :func:`unit_jerk`. Valid for t > 0 (at tau_d = 0,
    t = 0 is the limit from the right: the step's jump is not in di/dt).
    """
    a = model.actuator
    c = a.R / (a.N * a.K_m)
    t = np.asarray(t, float)
    delta = np.asarray(q_b, float) - np.asarray(q_a, float)
    J = _joint_inertia(model, M_diag_a, M_diag_b)
    _, qd, v = unit_response(t, model.tau_in, model.tau_delay)
    jerk = unit_jerk(t, model.tau_in, model.tau_delay)
    damping = c * model.damping - a.K_m * a.N
    i = (c * J * v[:, None] + damping * qd[:, None]) * delta / a.R
    di = (c * J * jerk[:, None] + damping * v[:, None]) * delta / a.R
    return i, di


def move_voltage(
    t, q_a, q_b, model: EnergyModel = EnergyModel(), *, M_diag_a=None, M_diag_b=None, inductance: bool = True
):
    """(V, i): armature voltages and currents of the closed-form move q_a -> q_b (arrays (len(t), 6); V, A).

    V = R i + L di/dt + K_m N q_dot (eq. 3.100 with L kept; the Laplace form is eq. 4.25), or without the
    L di/dt term (``inductance=False``: eq. 3.108's assumption, V = R u/(N K_m) of eq. 4.24). Same current
    either way: the motion, and so the torque N K_m i, is the same. At tau_d = 0 and t = 0 the impulse
    L i(0+) delta(t) that makes the current jump is not in V (see :func:`peak_voltage`).
    """
    a = model.actuator
    i, di = move_current(t, q_a, q_b, model, M_diag_a=M_diag_a, M_diag_b=M_diag_b)
    _, qd, _ = unit_response(np.asarray(t, float), model.tau_in, model.tau_delay)
    qd = qd[:, None] * (np.asarray(q_b, float) - np.asarray(q_a, float))
    V = a.R * i + a.K_m * a.N * qd
    return (V + a.L * di if inductance else V), i


def move_energy(
    q_a, q_b, model: EnergyModel = EnergyModel(), *, M_diag_a=None, M_diag_b=None, inductance: bool = True
) -> float:
    """E of the complete move q_a -> q_b (W s), from rest (t_0 = 0-) to rest (t_f -> inf), eq. (4.19).

    With L kept the power is V_L i = V i + L i di/dt, and int L i di/dt dt = L/2 (i(t_f)^2 - i(t_0)^2) for
    any current, jumps included (the impulse that makes a jump stores L i^2/2, returned as the current
    decays). From rest to rest both currents are 0 (gravity excluded, as in :func:`energy_cost`), so the
    inductance adds exactly 0: ``inductance`` does not change the result, by this identity
    (tests/search/test_inductance.py integrates the power numerically to check it).
    """
    E = float(energy_cost(q_a, q_b, model, M_diag_a=M_diag_a, M_diag_b=M_diag_b))
    if not inductance:
        return E
    i_start = i_end = np.zeros(6)  # at rest before the reference moves and after it settles
    return E + 0.5 * model.actuator.L * float(np.sum(i_end**2 - i_start**2))


def peak_voltage(
    q_a,
    q_b,
    model: EnergyModel = EnergyModel(),
    *,
    M_diag_a=None,
    M_diag_b=None,
    inductance: bool = True,
    after_jump: bool = False,
    samples: int = 200001,
) -> np.ndarray:
    """Peak |V| per joint (V) of the closed-form move, with or without the L di/dt term (:func:`move_voltage`).

    Evaluated on ``samples`` points over [0, 12 tau_in + 10 tau_delay] (the response's extrema are resolved
    to better than 1e-6 relative at the default). At tau_delay = 0 with ``inductance`` the step makes the
    current jump, which with L takes an unbounded voltage: the result is ``inf`` unless ``after_jump`` (the
    peak over t > 0, the impulse at t = 0 left out).
    """
    if inductance and model.tau_delay == 0 and not after_jump:
        delta = np.asarray(q_b, float) - np.asarray(q_a, float)
        return np.where(delta != 0, np.inf, 0.0)
    t = np.linspace(0.0, 12 * model.tau_in + 10 * model.tau_delay, samples)
    V, _ = move_voltage(t, q_a, q_b, model, M_diag_a=M_diag_a, M_diag_b=M_diag_b, inductance=inductance)
    return np.abs(V).max(axis=0)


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
