"""Integration study (issue 17, item 2): integrators, error control, a discrete plant and discrete inner loops.

For tool-scenario-1, tool-scenario-2 and visual-scenario-1 (model features, each scenario's default duration
unless ``--duration``), every setting of :data:`VARIANTS` (an ``integration:`` option, see
:class:`vsdrake.diagrams.simulation.Integration`) is run side by side in one process and compared with the
tight continuous reference (``integration: reference``, RK5 at accuracy 1e-9, steps <= 1 ms):

* real-time factor: simulated time / the CPU time of the advance (``time.process_time``, best of ``--repeat``;
  the host is shared by several jobs, and CPU time is far less sensitive to the load than wall time, which is
  recorded too) and derivative evaluations per simulated second;
* the difference of ``final_position_error_mm``, ``settling_time_s`` and ``final_feature_error_px`` from the
  reference's, and the largest joint deviation from the reference's trajectory over the run (deg);
* the ceiling: the inner loop alone (``build_inner_loop``, the same plant and inner-controller set-up and the
  same ``SimulatorConfig``, the moving robot stepped from the run's start to its target; no Python in the
  loop), plain and with a C++ sample-and-hold of the reference at the 2 ms controller period (the restarts the
  MIMO loop's events force).

``--table docs/performance.md`` rewrites the table between the markers in that file. The machine is
shared: the real-time factors are of one run on a loaded 2-core host, side by side.

    .venv/bin/python benchmarks/bench_integration.py [--repeat 2] [--only tool-scenario-1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vsdrake.diagrams import simulation  # noqa: E402
from vsdrake.diagrams.simulation import Integration, resolve_integration  # noqa: E402

SCENARIOS = ("tool-scenario-1", "tool-scenario-2", "visual-scenario-1")
REFERENCE = "reference"

#: label -> ``integration`` option. The first is the reference of the accuracy columns.
VARIANTS = {
    "reference: RK5, accuracy 1e-9, h <= 1 ms": REFERENCE,
    "continuous (default): RK3, accuracy 1e-3": "continuous",
    "RK3, accuracy 1e-2": Integration(accuracy=1e-2),
    "RK3, accuracy 1e-4": Integration(accuracy=1e-4),
    "RK3, accuracy 1e-6": Integration(accuracy=1e-6),
    "RK3, accuracy 1e-3, h <= 2 ms": Integration(max_step=2e-3),
    "Bogacki-Shampine 3, accuracy 1e-3": Integration(integrator="bogacki_shampine3"),
    "RK5, accuracy 1e-3": Integration(integrator="runge_kutta5"),
    "RK2, fixed 1 ms": Integration(integrator="runge_kutta2", error_control=False, max_step=1e-3),
    "RK2, fixed 2 ms": Integration(integrator="runge_kutta2", error_control=False, max_step=2e-3),
    "semi-explicit Euler, fixed 0.5 ms": Integration(
        integrator="semi_explicit_euler", error_control=False, max_step=5e-4
    ),
    "implicit Euler, accuracy 1e-3": Integration(integrator="implicit_euler"),
    "Radau3, accuracy 1e-3": Integration(integrator="radau3"),
    "discrete plant, SAP 1 ms": Integration(plant_time_step=1e-3, contact_approximation="sap"),
    "discrete plant, TAMSI 1 ms": Integration(plant_time_step=1e-3, contact_approximation="tamsi"),
    "discrete plant, SAP 2 ms": Integration(plant_time_step=2e-3, contact_approximation="sap"),
    "discrete plant, TAMSI 2 ms": Integration(plant_time_step=2e-3, contact_approximation="tamsi"),
    "discrete inner Youla 1 ms (continuous plant)": Integration(youla_period=1e-3),
    "discrete plant SAP + Youla 1 ms (preset discrete)": "discrete",
    "discrete plant SAP + Youla 0.5 ms": Integration(plant_time_step=5e-4, youla_period=5e-4),
}

#: Accuracy-first choice of a default: within these of the reference in every scenario.
FINAL_ERROR_TOL_MM = 0.01
SETTLING_TOL_S = 0.001


class _Capture:
    """The last simulator ``simulate_logged`` made (its integrator's statistics) and the CPU time of its advance."""

    def __enter__(self):
        self.simulator, self.cpu = None, None
        self._make, self._advance = simulation.make_simulator, simulation.advance_recorded

        def make(*a, **k):
            self.simulator = self._make(*a, **k)
            return self.simulator

        def advance(*a, **k):
            cpu0 = time.process_time()
            try:
                return self._advance(*a, **k)
            finally:
                self.cpu = time.process_time() - cpu0

        simulation.make_simulator, simulation.advance_recorded = make, advance
        return self

    def __exit__(self, *exc):
        simulation.make_simulator, simulation.advance_recorded = self._make, self._advance


def _run(name: str, integration, duration: float | None):
    """One model-feature run of scenario ``name``: (dut, config, moving joints, metrics, CPU s, derivatives, wall s)."""
    from vsdrake.scenarios.registry import get_scenario

    scenario = get_scenario(name)
    overrides = {"integration": integration, "features": "model"}
    if duration is not None:
        overrides["duration"] = duration
    options = scenario.configure(overrides)
    config = scenario.diagram_config(options)
    with _Capture() as cap:
        dut, series, wall, metrics, _ = scenario._simulate(config, "model", None)
    derivs = cap.simulator.get_integrator().get_num_derivative_evaluations()
    moving = "tool_robot.state" if name.startswith("tool") else "camera_robot.state"
    return dut, config, series[moving][:, :6], metrics, cap.cpu, derivs, wall


def inner_loop_alone(dut, config, name: str, integration, hold: float | None, repeat: int) -> float:
    """Best-of-``repeat`` CPU time (s) of the inner loop alone over ``config.duration`` (the ceiling)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, ZeroOrderHold

    from vsdrake.diagrams.inner_loop import build_inner_loop

    setting = resolve_integration(integration)
    tool = name.startswith("tool")
    if tool:
        q_V, q_T = dut.q_V, dut.q_T_target
        start = np.r_[dut.q_V, dut.q_T_start]
        moving, d_q = "tool_robot", np.deg2rad(config.d_q_deg)
    else:
        q_V, q_T = dut.q_V_target, dut.q_T
        start = np.r_[dut.q_V_start, dut.q_T]
        moving, d_q = "camera_robot", np.deg2rad(config.d_q_deg)
    scene = config.resolved_scene() if tool else config.scene
    best = np.inf
    for _ in range(repeat):
        builder = DiagramBuilder()
        loop = builder.AddNamedSystem(
            "inner_loop", build_inner_loop(scene, tau=config.tau_in, **setting.plant_options())
        )
        hold_system = None
        for robot, q_ref in (("camera_robot", q_V), ("tool_robot", q_T)):
            src = builder.AddSystem(ConstantVectorSource(np.asarray(q_ref, float)))
            port = src.get_output_port()
            if hold is not None and robot == moving:  # the controller's 2 ms events, in C++
                hold_system = builder.AddSystem(ZeroOrderHold(hold, 6))
                builder.Connect(port, hold_system.get_input_port())
                port = hold_system.get_output_port()
            builder.Connect(port, loop.GetInputPort(f"{robot}.q_ref"))
            dq = d_q if robot == moving else np.zeros(6)
            builder.Connect(
                builder.AddSystem(ConstantVectorSource(dq)).get_output_port(), loop.GetInputPort(f"{robot}.d_q")
            )
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        plant = loop.GetSubsystemByName("plant")
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), start)
        if hold_system is not None:
            hold_system.GetMyMutableContextFromRoot(context).SetDiscreteState(np.asarray(q_T if tool else q_V, float))
        sim_config = setting.simulator_config(1e-3)
        context.SetAccuracy(sim_config.accuracy)
        simulator = simulation.make_simulator(diagram, context, sim_config)
        simulator.Initialize()
        cpu0 = time.process_time()
        simulator.AdvanceTo(config.duration)
        best = min(best, time.process_time() - cpu0)
    return best


def study(names=SCENARIOS, variants=VARIANTS, repeat: int = 2, duration: float | None = None) -> dict:
    """{scenario: {label: row}} for every variant; rows as in the module docstring."""
    out = {}
    for name in names:
        rows = {}
        ref = None
        for label, integration in variants.items():
            best = None
            n = 1 if integration == REFERENCE else repeat
            for _ in range(n):
                run = _run(name, integration, duration)
                if best is None or run[4] < best[4]:
                    best = run
            dut, config, q, metrics, cpu, derivs, wall = best
            if ref is None:
                ref = (q, metrics)
            q_ref, m_ref = ref
            k = min(len(q), len(q_ref))
            alone = inner_loop_alone(dut, config, name, integration, None, n)
            held = inner_loop_alone(dut, config, name, integration, 0.002, n)
            T = config.duration
            row = {
                "sim_s": T,
                "cpu_s": cpu,
                "wall_s": wall,
                "real_time_factor": T / cpu,
                "wall_real_time_factor": T / wall,
                "derivatives_per_sim_s": derivs / T,
                "final_position_error_mm": metrics["final_position_error_mm"],
                "settling_time_s": metrics["settling_time_s"],
                "final_feature_error_px": metrics["final_feature_error_px"],
                "d_final_position_error_mm": metrics["final_position_error_mm"] - m_ref["final_position_error_mm"],
                "d_settling_time_s": _diff(metrics["settling_time_s"], m_ref["settling_time_s"]),
                "d_final_feature_error_px": metrics["final_feature_error_px"] - m_ref["final_feature_error_px"],
                "max_joint_deviation_deg": float(np.rad2deg(np.abs(q[:k] - q_ref[:k]).max())),
                "inner_loop_alone_real_time_factor": T / alone,
                "inner_loop_2ms_events_real_time_factor": T / held,
                "inner_loop_2ms_events_ms_per_sim_s": 1e3 * held / T,
                "rest_ms_per_sim_s": 1e3 * (cpu - held) / T,
            }
            rows[label] = row
            print(_line(name, label, row), flush=True)
        out[name] = rows
    return out


def full_sequence(settings: dict, repeat: int = 1) -> dict:
    """``full-sequence --features model`` (no recording, no plots) under each setting: real-time factors.

    {label: {sim_s, cpu_s, wall_s, real_time_factor, ...}}: sim_s is stage 1's simulated search time plus stages
    2 and 3's; cpu_s the whole run's CPU time (search, both MIMO runs, metrics and CSV files), best of ``repeat``;
    real_time_factor = sim_s / cpu_s.
    """
    import tempfile

    from vsdrake.scenarios.sequence import run as run_sequence

    out = {}
    for label, integration in settings.items():
        best = None
        for _ in range(repeat):
            with tempfile.TemporaryDirectory() as tmp:
                cpu0 = time.process_time()
                summary = run_sequence(out=tmp, features="model", record=False, plots=False, integration=integration)
                summary["cpu_s"] = time.process_time() - cpu0
                stage = {
                    k: json.loads((Path(tmp) / k / "metrics.json").read_text())
                    for k in ("stage1_search", "stage2_camera_adjustment", "stage3_tool")
                }
            if best is None or summary["cpu_s"] < best[0]["cpu_s"]:
                best = (summary, stage)
        summary, stage = best
        stage1_sim = stage["stage1_search"].get("diagram", {}).get("sim_time_s", 0.0) or 0.0
        sims = [stage[k]["sim_time_s"] for k in ("stage2_camera_adjustment", "stage3_tool")]
        walls = [stage[k]["wall_time_s"] for k in ("stage2_camera_adjustment", "stage3_tool")]  # the advances
        out[label] = {
            "sim_s": stage1_sim + sum(sims),
            "cpu_s": summary["cpu_s"],
            "wall_s": summary["wall_time_s"],
            "real_time_factor": (stage1_sim + sum(sims)) / summary["cpu_s"],
            "wall_real_time_factor": (stage1_sim + sum(sims)) / summary["wall_time_s"],
            "stages_2_3_wall_real_time_factor": sum(sims) / sum(walls),
            "stage3_final_position_error_mm": stage["stage3_tool"]["final_position_error_mm"],
            "stage3_settling_time_s": stage["stage3_tool"]["settling_time_s"],
        }
        r = out[label]
        print(
            f"full-sequence (model) {label:12s} {r['real_time_factor']:.2f}x overall ({r['sim_s']:.2f} s in "
            f"{r['cpu_s']:.1f} s CPU, {r['wall_s']:.1f} s wall), stages 2-3 by wall "
            f"{r['stages_2_3_wall_real_time_factor']:.2f}x, stage 3 final "
            f"{r['stage3_final_position_error_mm']:.6f} mm, settling {r['stage3_settling_time_s']} s",
            flush=True,
        )
    return out


def _diff(a, b):
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)):
        return None
    return float(a - b)


def _line(name, label, r) -> str:
    d_settle = "n/a" if r["d_settling_time_s"] is None else f"{r['d_settling_time_s']:+.3f}"
    return (
        f"{name:18s} {label:50s} {r['real_time_factor']:6.2f}x  derivs/s {r['derivatives_per_sim_s']:7.0f}  "
        f"d_final {r['d_final_position_error_mm']:+.2e} mm  d_settle {d_settle} s  "
        f"d_feature {r['d_final_feature_error_px']:+.2e} px  max dq {r['max_joint_deviation_deg']:.1e} deg  "
        f"ceiling {r['inner_loop_alone_real_time_factor']:.1f}x / {r['inner_loop_2ms_events_real_time_factor']:.1f}x"
    )


def within_tolerance(row: dict) -> bool:
    """The accuracy-first criterion: final error within 0.01 mm and settling within 1 ms of the reference."""
    d_settle = row["d_settling_time_s"]
    return (
        abs(row["d_final_position_error_mm"]) <= FINAL_ERROR_TOL_MM
        and d_settle is not None
        and abs(d_settle) <= SETTLING_TOL_S + 1e-12
    )


def markdown(results: dict) -> str:
    """The study as markdown tables, one per scenario."""
    lines = []
    for name, rows in results.items():
        lines += [
            f"**{name}** (model features, {next(iter(rows.values()))['sim_s']:g} s simulated)",
            "",
            "| setting | real time × | derivatives / sim s | Δ final error (mm) | Δ settling (s) | Δ feature error (px)"
            " | max joint dev. (deg) | within 0.01 mm / 1 ms | inner loop alone × | inner loop + 2 ms events × |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for label, r in rows.items():
            d_settle = "n/a" if r["d_settling_time_s"] is None else f"{r['d_settling_time_s']:+.3f}"
            lines.append(
                f"| {label} | {r['real_time_factor']:.2f} | {r['derivatives_per_sim_s']:.0f} | "
                f"{r['d_final_position_error_mm']:+.1e} | {d_settle} | {r['d_final_feature_error_px']:+.1e} | "
                f"{r['max_joint_deviation_deg']:.1e} | {'yes' if within_tolerance(r) else 'no'} | "
                f"{r['inner_loop_alone_real_time_factor']:.1f} | {r['inner_loop_2ms_events_real_time_factor']:.1f} |"
            )
        lines.append("")
    return "\n".join(lines)


BEGIN, END = "<!-- bench_integration: begin -->", "<!-- bench_integration: end -->"


def write_table(path: Path, text: str) -> None:
    doc = path.read_text()
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"{path} has no {BEGIN} ... {END} markers")
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--only", nargs="*", default=None, help="scenarios (default: all three)")
    p.add_argument("--variants", nargs="*", default=None, help="labels of VARIANTS to run (the reference always)")
    p.add_argument("--duration", type=float, default=None, help="simulated time (default: each scenario's)")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--table", type=Path, default=None, help="write the markdown table into this file's markers")
    p.add_argument(
        "--full-sequence",
        nargs="*",
        default=None,
        metavar="PRESET",
        help="also time full-sequence --features model under these presets (default: continuous, discrete)",
    )
    args = p.parse_args(argv)
    if args.full_sequence is not None:
        presets = args.full_sequence or ["continuous", "discrete"]
        results = {"full_sequence": full_sequence({k: k for k in presets}, args.repeat)}
        if args.json:
            args.json.write_text(json.dumps(results, indent=2))
        return results
    variants = VARIANTS
    if args.variants:
        unknown = set(args.variants) - set(VARIANTS)
        if unknown:
            raise SystemExit(f"unknown variants {sorted(unknown)}; valid: {list(VARIANTS)}")
        first = next(iter(VARIANTS))
        variants = {k: v for k, v in VARIANTS.items() if k == first or k in args.variants}
    results = study(args.only or SCENARIOS, variants, args.repeat, args.duration)
    text = markdown(results)
    print(text)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    if args.table:
        write_table(args.table, text)
    return results


if __name__ == "__main__":
    main()
