"""The ``inner-loop-step`` scenario (section 5.1, Fig. 5.2): both IRB 4600s step to q_R.

Every joint of both robots runs the feedback-linearised Youla loop on the full
MultibodyPlant; the response is compared joint by joint with the closed loop
T_inner = (3 tau s + 1)/(tau s + 1)^3 it is designed to have.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError
from vsdrake.control.metrics import settling_time, step_metrics, time_in_band, trapezoid
from vsdrake.diagrams.inner_loop import build_inner_loop
from vsdrake.diagrams.simulation import advance_recorded, make_simulator, simulator_config
from vsdrake.diagrams.video import annotate_recording
from vsdrake.kinematics import forward_kinematics
from vsdrake.models.irb4600 import motor_electrics
from vsdrake.models.limits import IRB4600_LIMITS, LimitsSpec, limit_fractions, resolve_limits
from vsdrake.models.scene import load_scene
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.output import save_figure, save_recording, write_metrics, write_timeseries
from vsdrake.scenarios.plots import inner_loop_step_figure

__all__ = ["InnerLoopStepScenario", "InnerLoopRun", "t_inner_step"]

INTEGRATORS = ("runge_kutta2", "runge_kutta3", "runge_kutta5", "radau3", "implicit_euler")


@dataclass
class InnerLoopStepScenario:
    """The ``inner-loop-step`` run's options (defaults: its ``catalog.yaml`` entry).

    Angles in degrees, times in seconds.
    """

    name: str = "inner-loop-step"
    q_start_deg: list[float] = field(default_factory=lambda: [0.0] * 6)
    q_target_deg: list[float] = field(default_factory=lambda: [30.0, 60.0, -45.0, 15.0, 45.0, 90.0])
    tau: float = 0.01
    duration: float = 0.3
    controller_mass_scale: float = 1.0
    d_q_deg: list[float] = field(default_factory=lambda: [0.0] * 6)
    integrator: str = "runge_kutta2"
    max_step: float = 1e-3
    accuracy: float = 1e-3
    feedback_linearization: str = "drake"
    log_period: float = 1e-3
    #: Actuator limits (docs/limits.md): "ideal" (none, section 5.1's), "irb4600" or a limits mapping. With
    #: limits each robot's step passes through the reference governor; give a longer ``duration`` (about 2 s).
    limits: str | LimitsSpec = "ideal"

    def __post_init__(self):
        for key in ("q_start_deg", "q_target_deg", "d_q_deg"):
            v = np.asarray(getattr(self, key), float)
            if v.shape != (6,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"{key} must be six finite joint angles in degrees; got {getattr(self, key)!r}")
        for key in ("tau", "duration", "max_step", "accuracy", "log_period", "controller_mass_scale"):
            v = getattr(self, key)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"{key} must be a positive number; got {v!r}")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"integrator {self.integrator!r} is not one of {list(INTEGRATORS)}")
        resolve_limits(self.limits)  # LimitsError names what is wrong
        if self.feedback_linearization not in ("drake", "python"):
            raise ConfigError(
                f"feedback_linearization must be 'drake' or 'python'; got {self.feedback_linearization!r}"
            )


def t_inner_step(t, tau: float) -> np.ndarray:
    """Unit-step response of T_inner = (3 tau s + 1)/(tau s + 1)^3, closed form.

    y(t) = 1 - e^{-x} (1 + x - x^2), x = t / tau (partial fractions: 1/s - 1/(s+1) - 1/(s+1)^2
    + 2/(s+1)^3 for tau = 1). Peak 1 + 5 e^{-3} = 1.249 at t = 3 tau. Checked against
    python-control in the tests.
    """
    x = np.asarray(t, float) / tau
    return 1.0 - np.exp(-x) * (1.0 + x - x**2)


def _simulate(config: InnerLoopStepScenario, scene, meshcat=None):
    from pydrake.systems.primitives import LogVectorOutput

    diagram = build_inner_loop(
        scene,
        meshcat,
        tau=config.tau,
        controller_mass_scale=config.controller_mass_scale,
        feedback_linearization=config.feedback_linearization,
        limits=config.limits,
    )
    # Log inside a wrapping diagram would copy the model; LogVectorOutput on the built diagram's
    # ports needs a builder, so build a thin outer diagram.
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    inner = builder.AddNamedSystem("inner_loop", diagram)
    logs = {
        name: LogVectorOutput(inner.GetOutputPort(name), builder, config.log_period)
        # The motor electrics are computed afterwards from the logged actuation and state
        # (vsdrake.models.irb4600.motor_electrics, the ActuatorModel's own function),
        # so that no Python callback runs during the simulation.
        for name in ("camera_robot.state", "tool_robot.state", "actuation")
        + (("peak_voltage",) if diagram.HasOutputPort("peak_voltage") else ())  # with limits (L di/dt)
    }
    for name in ("camera_robot.q_ref", "tool_robot.q_ref", "camera_robot.d_q", "tool_robot.d_q"):
        builder.ExportInput(inner.GetInputPort(name), name)
    outer = builder.Build()
    context = outer.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    q0 = np.deg2rad(config.q_start_deg)
    plant.SetPositions(plant_context, np.r_[q0, q0])
    plant.SetVelocities(plant_context, np.zeros(12))
    qR = np.deg2rad(config.q_target_deg)
    d_q = np.deg2rad(config.d_q_deg)
    for robot in ("camera_robot", "tool_robot"):
        outer.GetInputPort(f"{robot}.q_ref").FixValue(context, qR)
        outer.GetInputPort(f"{robot}.d_q").FixValue(context, d_q)
    fixed_step = config.integrator == "runge_kutta2"  # the fixed-step integrator has no error control
    sim_config = simulator_config(config.accuracy, integration_scheme=config.integrator, max_step_size=config.max_step)
    sim_config.use_error_control = not fixed_step
    simulator = make_simulator(outer, context, sim_config)
    integrator = simulator.get_mutable_integrator()
    wall = advance_recorded(simulator, config.duration, meshcat)
    data = {k: log.FindLog(context) for k, log in logs.items()}
    series = {k: (d.sample_times().copy(), d.data().T.copy()) for k, d in data.items()}
    stats = {
        "steps": integrator.get_num_steps_taken(),
        "derivative_evaluations": integrator.get_num_derivative_evaluations(),
    }
    return series, wall, stats


class InnerLoopRun(Scenario):
    """The ``inner-loop`` kind: section 5.1's step on both robots, against T_inner (eq. 5.8)."""

    Config = InnerLoopStepScenario
    fixed = ("name",)
    films = True

    def run(self, config=None, *, out=None, meshcat=None):
        config = self.configure() if config is None else config
        metrics, series = step_response(config, meshcat=meshcat)
        metrics.update(self.provenance(config))
        if meshcat is not None:
            annotate_recording(meshcat)  # the reference scene's view and the camera's frustum
        if out is not None:
            out = Path(out)
            write_metrics(out, metrics)
            write_timeseries(out, series["t"], {k: v for k, v in series.items() if k != "t"})
            _plot(out, series, metrics["end_effector"], config)
            if meshcat is not None:
                save_recording(out, meshcat)
        result = self.result(config, metrics, series, out)
        q = series["q"]  # the plant's positions: the camera robot's six joints, then the tool robot's
        result.motion = {"t": series["t"], "q_V": q[:, :6], "q_T": q[:, 6:12]}
        return result


def step_response(config: InnerLoopStepScenario, *, meshcat=None, scene=None) -> tuple[dict, dict]:
    """Simulate the section 5.1 step on both robots: (metrics, series {t, q, q_T_inner, actuation, electrical_power})."""
    scene = scene or load_scene()
    series, wall, stats = _simulate(config, scene, meshcat)
    t, x_cam = series["camera_robot.state"]
    _, x_tool = series["tool_robot.state"]
    q = np.hstack([x_cam[:, :6], x_tool[:, :6]])
    q0 = np.deg2rad(np.r_[config.q_start_deg, config.q_start_deg])
    qR = np.deg2rad(np.r_[config.q_target_deg, config.q_target_deg])
    d_q = np.deg2rad(np.r_[config.d_q_deg, config.d_q_deg])
    # With a joint-measurement disturbance the loop drives q + d_q to q_R.
    q_final = qR - d_q
    step = q_final - q0
    ref = q0 + np.outer(t_inner_step(t, config.tau), step)
    moving = np.abs(step) > 1e-12
    dev_pct = np.where(moving, np.abs(q - ref).max(axis=0) / np.where(moving, np.abs(step), 1) * 100, 0.0)
    per_joint = [step_metrics(t, q[:, j], q_final[j], q0[j]) for j in range(12)]
    # End effector of each robot: distance to its final pose over time.
    X_final = forward_kinematics(q_final[:6])
    ee = {}
    for k, robot in enumerate(("camera_robot", "tool_robot")):
        X = forward_kinematics(q[:, 6 * k : 6 * k + 6])
        dist = np.linalg.norm(X[:, :3, 3] - X_final[:3, 3], axis=1)
        direction = X_final[:3, 3] - X[0, :3, 3]
        along = (X[:, :3, 3] - X[0, :3, 3]) @ direction / max(np.linalg.norm(direction) ** 2, 1e-300)
        cosang = np.clip((np.einsum("nij,ij->n", X[:, :3, :3], X_final[:3, :3]) - 1) / 2, -1, 1)
        rot_err = np.rad2deg(np.arccos(cosang))
        ee[robot] = {
            "initial_distance_m": float(dist[0]),
            "position_settling_time_s": settling_time(t, dist, 0.0, dist[0]),
            "position_overshoot_pct": float(max(0.0, along.max() - 1.0) * 100),
            "max_position_error_after_start_m": float(dist.max()),
            "orientation_settling_time_s": settling_time(t, rot_err, 0.0, rot_err[0]),
            "final_position_error_mm": float(dist[-1] * 1e3),
            "final_orientation_error_deg": float(rot_err[-1]),
        }

    _, u = series["actuation"]
    q_dot = np.hstack([x_cam[:, 6:], x_tool[:, 6:]])
    volt, _, power = motor_electrics(u, q_dot)
    energy = float(trapezoid(power.sum(axis=1), t))
    ts_T = t_inner_step(t, config.tau)
    metrics = {
        "scenario": config.name,
        "settling_time_s": max(m["settling_time_s"] for m in per_joint),
        "overshoot_pct": max(m["overshoot_pct"] for m in per_joint),
        "steady_state_error": max(m["steady_state_error"] for m in per_joint),
        "stable": bool(all(m["stable"] for m in per_joint) and np.all(np.isfinite(q))),
        "max_deviation_from_T_inner_pct_of_step": float(dev_pct.max()),
        "per_joint": [
            dict(
                m,
                joint=f"{'camera' if j < 6 else 'tool'}_robot.q{j % 6 + 1}",
                deviation_from_T_inner_pct=float(dev_pct[j]),
            )
            for j, m in enumerate(per_joint)
        ],
        "T_inner_reference": {
            "overshoot_pct": float((ts_T.max() - 1) * 100),
            "peak_time_s": float(t[int(np.argmax(ts_T))]),
            "settling_time_s": settling_time(t, ts_T, 1.0, 0.0),
        },
        "end_effector": ee,
        "dissertation_claim": "all responses reach their final values within 0.1 s with no (or little) overshoot (section 5.1)",
        "peak_joint_torque_Nm": float(np.abs(u).max()),
        "peak_voltage_V": float(np.abs(volt).max()),
        "electrical_energy_Ws": energy,
        **_limit_metrics(t, q, q_final, q_dot, u, config, series.get("peak_voltage")),
        "tau_in_s": config.tau,
        "controller_mass_scale": config.controller_mass_scale,
        "integrator": config.integrator,
        "max_step_s": config.max_step,
        "feedback_linearization": config.feedback_linearization,
        "wall_time_s": wall,
        "sim_time_s": config.duration,
        "real_time_factor": config.duration / wall if wall > 0 else float("inf"),
        **stats,
    }
    return metrics, {"t": t, "q": q, "q_T_inner": ref, "actuation": u, "electrical_power": power}


def _limit_metrics(t, q, q_final, q_dot, u, config, peak_voltage=None) -> dict:
    """Peak speed / joint torque / voltage of both robots as fractions of the irb4600 limits (whatever the run's
    limits), and the time from which every joint stays within 0.1 deg of its final value. ``peak_voltage``: the
    drives' logged running peak |V| (with limits; L di/dt included)."""
    limits = resolve_limits(config.limits)
    peak = None if peak_voltage is None else peak_voltage[1][-1]
    fractions = limit_fractions(q_dot, u, limits or IRB4600_LIMITS, peak_voltage=peak)
    return {
        "limits": "ideal" if limits is None else limits.name,
        "time_to_0_1deg_s": time_in_band(t, np.rad2deg(np.abs(q - q_final)).max(axis=1), 0.1),
        "peak_speed_fraction": float(max(fractions["speed"])),
        "peak_torque_fraction": float(max(fractions["torque"])),
        "peak_voltage_fraction": float(max(fractions["voltage"])),
        "limit_fractions_per_joint": fractions,
    }


def _plot(out, series, ee, config):
    fig = inner_loop_step_figure(
        series["t"],
        series["q"],
        series["q_T_inner"],
        tau=config.tau,
        title=f"{config.name}: joint step responses against T_inner (section 5.1)",
    )
    save_figure(out, fig, "joints.png")
