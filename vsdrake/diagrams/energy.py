"""The energy model of section 4.2.4 where it needs Drake (the closed form is :mod:`vsdrake.search.energy`).

- :func:`mass_matrix_diagonals`: the camera robot's M(q) diagonal (reflected rotor inertia included);
- :func:`simulate_move_energy`: the electrical energy of a move on the full inner loop (MultibodyPlant);
- :func:`table_4_1`, :func:`calibrated_scale`: Table 4.1's move with the link inertias, and the factor
  that maps the physical model onto the dissertation's energy scale (docs/errata.md section 12).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, LogVectorOutput

from vsdrake.control.metrics import time_in_band, trapezoid
from vsdrake.diagrams.inner_loop import build_inner_loop, controller_model
from vsdrake.diagrams.simulation import make_simulator, simulator_config
from vsdrake.errors import InvalidArgumentError
from vsdrake.models.irb4600 import motor_electrics
from vsdrake.models.limits import resolve_limits
from vsdrake.models.scene import load_scene
from vsdrake.search.energy import (
    TABLE_4_1,
    EnergyModel,
    check_taus,
    energy_cost,
    settling_time,
    table_4_1_move,
)
from vsdrake.systems.feedforward import plan_feedforward

__all__ = ["mass_matrix_diagonals", "simulate_move_energy", "table_4_1", "calibrated_scale"]


def mass_matrix_diagonals(q, scene=None) -> np.ndarray:
    """Diagonal of the camera robot's M(q) (kg m^2, reflected rotor inertia included) from Drake."""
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


def simulate_move_energy(
    q_a,
    q_b,
    tau_delay: float,
    *,
    tau_in: float = 0.01,
    duration: float | None = None,
    scene=None,
    max_step: float = 1e-3,
    accuracy: float = 1e-6,
    limits=None,
) -> dict:
    """Integrate the electrical power of the full Drake inner loop (MultibodyPlant) for q_a -> q_b.

    The camera robot's q_ref is the delayed input of eq. (4.42) (a first-order ``LinearSystem``
    started at q_a; a step when tau_delay = 0); the tool robot holds still. Returns the camera
    robot's energies (W s): ``total`` (gravity included), ``motion`` (the gravity torque
    -tau_g(q(t)) removed from u before computing V and i, i.e. the part eq. (4.19) attributes
    to the move, comparable with :func:`energy_cost`), and ``hold`` = energy of holding q_a for
    the same time (reference).

    ``limits`` (docs/limits.md): the inner loop's drives saturate and the reference passes through the
    reference governor, so the move takes the time the motors need; the default ``duration`` is then the
    governor's planned move (ruckig, same bounds) plus the ideal default. The result adds ``time_to_0_1deg_s``.
    """
    limits = resolve_limits(limits)
    check_taus(tau_in, tau_delay)
    q_a = np.asarray(q_a, float)
    q_b = np.asarray(q_b, float)
    scene = scene or load_scene()
    if duration is None:
        duration = 12 * tau_in + 8 * tau_delay
        if limits is not None:
            duration += plan_feedforward(q_a, q_b, limits, planner="ruckig").duration
    inner = build_inner_loop(scene, tau=tau_in, limits=limits)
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
    # the ideal move lasts ~0.1 s: log at 0.1 ms; a limited one lasts ~1 s at motor-limited rates: 1 ms
    log_period = 1e-4 if limits is None else 1e-3
    log_x = LogVectorOutput(loop.GetOutputPort("camera_robot.state"), builder, log_period)
    log_u = LogVectorOutput(loop.GetOutputPort("actuation"), builder, log_period)
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    plant = inner.GetSubsystemByName("plant")
    pctx = plant.GetMyContextFromRoot(ctx)
    plant.SetPositions(pctx, np.r_[q_a, q_tool])
    if filt is not None:
        filt.GetMyMutableContextFromRoot(ctx).SetContinuousState(q_a)
    sim = make_simulator(diagram, ctx, simulator_config(accuracy, max_step_size=max_step))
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
    _, _, P = motor_electrics(u, x[:, 6:])
    _, _, Pm = motor_electrics(u - g, x[:, 6:])
    _, _, Ph = motor_electrics(np.broadcast_to(g[0], u.shape), np.zeros_like(u))
    return {
        "total": float(trapezoid(P.sum(1), t)),
        "motion": float(trapezoid(Pm.sum(1), t)),
        "hold": float(trapezoid(Ph.sum(1), t)),
        "duration": float(duration),
        "final_error_rad": float(np.abs(x[-1, :6] - q_b).max()),
        "time_to_0_1deg_s": time_in_band(t, np.rad2deg(np.abs(x[:, :6] - q_b)).max(axis=1), 0.1),
    }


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

    The physical model gives 9.9e8 (tau_delay = 0) down to 5.1e7 (tau_delay = 1 s) times Table 4.1, i.e.
    10^9 ... 5 10^7 (docs/errata.md E6, E9); section 4.4's E_bound = 12 W s is only meaningful on the
    dissertation's energy scale, so its reproduction multiplies the energy matrix by this factor (a unit
    calibration, not a change of the model's shape). Which row section 4.4 used, the text does not say,
    and the choice decides its conclusions (E9, docs/search_sensitivity.md).
    """
    if float(model.tau_delay) not in TABLE_4_1:
        raise InvalidArgumentError(f"Table 4.1 has no row for tau_delay = {model.tau_delay}; rows: {sorted(TABLE_4_1)}")
    q_a, q_b = table_4_1_move()
    M = mass_matrix_diagonals([q_a, q_b])
    return TABLE_4_1[float(model.tau_delay)][0] / float(energy_cost(q_a, q_b, model, M_diag_a=M[0], M_diag_b=M[1]))
