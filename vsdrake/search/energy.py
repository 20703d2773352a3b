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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from vsdrake.models.irb4600 import IRB4600_ACTUATOR, ActuatorParameters

__all__ = [
    "unit_response",
    "response_integrals",
    "settling_time",
    "EnergyModel",
    "energy_weights",
    "energy_cost",
    "energy_matrix",
    "mass_matrix_diagonals",
    "simulate_move_energy",
    "TABLE_4_1",
    "P_INITIAL",
    "P_FINAL",
    "table_4_1_move",
    "table_4_1",
    "calibrated_scale",
]


def _check_taus(tau, tau_d):
    if not (math.isfinite(tau) and tau > 0):
        raise ValueError(f"tau_in must be > 0 s; got {tau!r}")
    if not (math.isfinite(tau_d) and tau_d >= 0):
        raise ValueError(f"tau_delay must be >= 0 s; got {tau_d!r}")


def unit_response(t, tau: float = 0.01, tau_d: float = 0.0):
    """(q_hat, q_dot_hat, v_hat) for a unit move (Delta = 1, q_a = 0): eqs. (4.34)-(4.36), (4.44)-(4.46).

    At tau_d == tau (|tau_d - tau| < 1e-4 tau) the repeated-pole limit is used.
    """
    _check_taus(tau, tau_d)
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
    q = 1 + t**2 * e / (tau * k) - (tau + tau_d) * t * e / k**2 - tau**2 * (tau - 3 * tau_d) * e / k**3 - tau_d**2 * w * ed / k**3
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
    _check_taus(tau, tau_d)
    (nq, dq), (nv, dv) = _transfer_functions(tau, tau_d)
    return _h2_squared(nv, dv), _h2_squared(nq, dq)


def settling_time(tau: float = 0.01, tau_d: float = 0.0, band: float = 0.02) -> float:
    """2 % settling time of the unit move q_hat (last time |q_hat - 1| > band)."""
    _check_taus(tau, tau_d)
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
        _check_taus(self.tau_in, self.tau_delay)
        if self.model not in ("reflected", "literal"):
            raise ValueError(f"model must be 'reflected' or 'literal'; got {self.model!r}")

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


def mass_matrix_diagonals(q, scene=None) -> np.ndarray:
    """Diagonal of the camera robot's M(q) (kg m^2, reflected rotor inertia included) from Drake."""
    from vsdrake.diagrams.inner_loop import controller_model
    from vsdrake.scenarios.scene import load_scene

    plant = controller_model(scene or load_scene())
    ctx = plant.CreateDefaultContext()
    q = np.atleast_2d(np.asarray(q, float))
    out = np.empty_like(q)
    n = plant.num_positions()
    for i, qi in enumerate(q):
        x = np.zeros(n)
        x[:6] = qi
        plant.SetPositions(ctx, x)
        out[i] = np.diag(plant.CalcMassMatrix(ctx))[:6]
    return out


def simulate_move_energy(q_a, q_b, tau_delay: float, *, tau_in: float = 0.01, duration: float | None = None,
                         scene=None, max_step: float = 1e-3, accuracy: float = 1e-6) -> dict:
    """Integrate the electrical power of the full Drake inner loop (MultibodyPlant) for q_a -> q_b.

    The camera robot's q_ref is the delayed input of eq. (4.42) (a first-order ``LinearSystem``
    started at q_a; a step when tau_delay = 0); the tool robot holds still. Returns the camera
    robot's energies (W s): ``total`` (gravity included), ``motion`` (the gravity torque
    -tau_g(q(t)) removed from u before computing V and i, i.e. the part eq. (4.19) attributes
    to the move, comparable with :func:`energy_cost`), and ``hold`` = energy of holding q_a for
    the same time (reference).
    """
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, LogVectorOutput

    from vsdrake.diagrams.inner_loop import build_inner_loop
    from vsdrake.scenarios.scene import load_scene
    from vsdrake.systems.inner_loop import motor_electrics

    _check_taus(tau_in, tau_delay)
    q_a = np.asarray(q_a, float)
    q_b = np.asarray(q_b, float)
    scene = scene or load_scene()
    duration = duration or (12 * tau_in + 8 * tau_delay)
    inner = build_inner_loop(scene, tau=tau_in)
    builder = DiagramBuilder()
    loop = builder.AddNamedSystem("inner_loop", inner)
    q_tool = scene.q_T_target()
    target = builder.AddSystem(ConstantVectorSource(q_b))
    if tau_delay > 0:
        filt = builder.AddNamedSystem(
            "delayed_reference",
            LinearSystem(-np.eye(6) / tau_delay, np.eye(6) / tau_delay, np.eye(6), np.zeros((6, 6))),
        )
        builder.Connect(target.get_output_port(), filt.get_input_port())
        builder.Connect(filt.get_output_port(), loop.GetInputPort("camera_robot.q_ref"))
    else:
        filt = None
        builder.Connect(target.get_output_port(), loop.GetInputPort("camera_robot.q_ref"))
    tool_ref = builder.AddSystem(ConstantVectorSource(q_tool))
    builder.Connect(tool_ref.get_output_port(), loop.GetInputPort("tool_robot.q_ref"))
    for name in ("camera_robot.d_q", "tool_robot.d_q"):
        z = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
        builder.Connect(z.get_output_port(), loop.GetInputPort(name))
    log_x = LogVectorOutput(loop.GetOutputPort("camera_robot.state"), builder, 1e-4)
    log_u = LogVectorOutput(loop.GetOutputPort("actuation"), builder, 1e-4)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    plant = inner.GetSubsystemByName("plant")
    pctx = plant.GetMyContextFromRoot(ctx)
    plant.SetPositions(pctx, np.r_[q_a, q_tool])
    if filt is not None:
        filt.GetMyMutableContextFromRoot(ctx).SetContinuousState(q_a)
    sim = Simulator(diagram, ctx)
    ResetIntegratorFromFlags(sim, "runge_kutta3", max_step)
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    sim.AdvanceTo(duration)
    t = log_x.FindLog(ctx).sample_times()
    x = log_x.FindLog(ctx).data().T
    u = log_u.FindLog(ctx).data().T[:, :6]
    # gravity torque along the simulated path (camera robot joints)
    g = np.empty_like(u)
    c2 = plant.CreateDefaultContext()
    for i, qi in enumerate(x[:, :6]):
        plant.SetPositions(c2, np.r_[qi, q_tool])
        g[i] = -plant.CalcGravityGeneralizedForces(c2)[:6]
    trap = getattr(np, "trapezoid", None) or np.trapz
    _, _, P = motor_electrics(u, x[:, 6:])
    _, _, Pm = motor_electrics(u - g, x[:, 6:])
    _, _, Ph = motor_electrics(np.broadcast_to(g[0], u.shape), np.zeros_like(u))
    return {"total": float(trap(P.sum(1), t)), "motion": float(trap(Pm.sum(1), t)),
            "hold": float(trap(Ph.sum(1), t)), "duration": float(duration),
            "final_error_rad": float(np.abs(x[-1, :6] - q_b).max())}


#: Table 4.1 as printed: tau_delay (s) -> (E (W s), t_s (s)).
TABLE_4_1 = {0.0: (10.895, 0.07), 0.2: (0.102, 0.73), 0.4: (0.030, 1.42), 0.6: (0.016, 2.11), 0.8: (0.011, 2.80),
             1.0: (0.009, 3.49)}
P_INITIAL = (-0.30, 0.05, 1.20)
P_FINAL = (-0.45, 0.45, 1.20)


def table_4_1_move(L_CE: float = 0.017):
    """(q_a, q_b) of section 4.2.4's move P_initial -> P_final.

    P is taken as the camera centre C in V-bar, with section 4.3.3's orientation (optical axis
    down, baseline along X-bar_V; R_VC = diag(1, -1, -1)); ee = C + L_CE up. q_a by Table 3.2's
    default branch, q_b the branch nearest q_a.
    """
    from vsdrake.kinematics import inverse_kinematics
    from vsdrake.search.space import camera_poses

    X = camera_poses([P_INITIAL, P_FINAL])
    X[:, :3, 3] -= L_CE * X[:, :3, 2]
    q_a = inverse_kinematics(X[0])
    return q_a, inverse_kinematics(X[1], q_prev=q_a)


def table_4_1(tau_delays=(0.0, 0.2, 0.4, 0.6, 0.8, 1.0), model: str = "reflected", with_links: bool = True):
    """Rows (tau_delay, E closed form W s, t_s s, printed E, printed t_s) for the Table 4.1 move."""
    q_a, q_b = table_4_1_move()
    M = mass_matrix_diagonals([q_a, q_b]) if with_links else [None, None]
    rows = []
    for td in tau_delays:
        m = EnergyModel(tau_delay=td, model=model)
        E = float(energy_cost(q_a, q_b, m, M_diag_a=M[0], M_diag_b=M[1]))
        printed = TABLE_4_1.get(float(td), (float("nan"), float("nan")))
        rows.append((float(td), E, settling_time(m.tau_in, td), *printed))
    return rows


def calibrated_scale(model: EnergyModel = EnergyModel()) -> float:
    """Factor that maps this model's E(P_initial, P_final) onto Table 4.1's printed value at model.tau_delay.

    The physical model gives 10^4-10^9 times Table 4.1 (docs/errata.md section 12); section 4.4's
    E_bound = 12 W s is only meaningful on the dissertation's energy scale, so its reproduction
    multiplies the energy matrix by this factor (a unit calibration, not a change of the model's shape).
    """
    if float(model.tau_delay) not in TABLE_4_1:
        raise ValueError(f"Table 4.1 has no row for tau_delay = {model.tau_delay}; rows: {sorted(TABLE_4_1)}")
    q_a, q_b = table_4_1_move()
    M = mass_matrix_diagonals([q_a, q_b])
    return TABLE_4_1[float(model.tau_delay)][0] / float(energy_cost(q_a, q_b, model, M_diag_a=M[0], M_diag_b=M[1]))
