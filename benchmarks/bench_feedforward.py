"""Which planner serves the limit-aware feedforward better: ruckig or Drake's Toppra (docs/limits.md)?

Run from the repository root::

    .venv/bin/python benchmarks/bench_feedforward.py [--scenarios tool-scenario-1 ...] [--repeat 5]
                                                     [--no-closed-loop] [--json out.json]

For each scenario's feedforward move (the moving robot from its start to the IK of its target, ``limits:
irb4600``), side by side in one run:

- planning time per move (median of ``--repeat``), and the move's duration;
- the plan's own peak speed / acceleration as fractions of the limits, and its peak joint torque
  N K_m i = M q_ddot + C q_dot - tau_g + B_m N^2 q_dot (the controller model's inverse dynamics along the
  plan) as a fraction of the torque limit, and its peak jerk;
- closed loop (unless ``--no-closed-loop``): the scenario run with that planner: time to the 1 mm band
  (tool) / 0.5 px band (visual), the final error, and the peak torque fraction the drives saw.

Toppra is time-optimal along the path under speed, acceleration and torque bounds (bang-bang acceleration);
ruckig is time-optimal under per-joint speed, acceleration and jerk bounds (smooth acceleration).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

_REPO = Path(__file__).resolve().parents[1]
if str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

from vsdrake.diagrams.inner_loop import controller_model  # noqa: E402
from vsdrake.diagrams.tool_system import build_tool_system  # noqa: E402
from vsdrake.diagrams.visual_system import build_visual_system  # noqa: E402
from vsdrake.models.limits import IRB4600_LIMITS  # noqa: E402
from vsdrake.models.scene import load_scene  # noqa: E402
from vsdrake.scenarios.mimo import tool_scenario, visual_scenario  # noqa: E402
from vsdrake.scenarios.registry import get_scenario  # noqa: E402
from vsdrake.systems.feedforward import FEEDFORWARD_PLANNERS, plan_feedforward  # noqa: E402

SCENARIOS = ("tool-scenario-1", "tool-scenario-2", "tool-scenario-3", "visual-scenario-1", "visual-scenario-2")


def _move(name):
    """(q_start, q_end, rows of the moving robot in the 12-joint model, scene) of ``name``'s feedforward."""
    if name.startswith("tool"):
        dut = build_tool_system(tool_scenario(name))
        return dut.q_T_start, dut.q_T_target, np.arange(6, 12), dut.scene
    config = visual_scenario(name)
    dut = build_visual_system(config)
    return dut.q_V_start, dut.q_V_target, np.arange(0, 6), config.scene or load_scene()


def _plan_torque_fraction(move, plant, rows, limits) -> tuple[float, float]:
    """Peak |N K_m i| / torque limit and peak jerk (rad/s^3) along the plan (the model's inverse dynamics)."""
    a = limits.actuator
    t = np.linspace(0.0, move.duration, 801)
    q, v, acc = move.sample(t)
    ctx = plant.CreateDefaultContext()
    peak = 0.0
    for qk, vk, ak in zip(q, v, acc):
        x = np.zeros(24)
        x[rows], x[12 + rows] = qk, vk
        plant.SetPositionsAndVelocities(ctx, x)
        M = plant.CalcMassMatrix(ctx)[np.ix_(rows, rows)]
        h = (plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx))[rows]
        torque = M @ ak + h + a.B_m * a.N**2 * vk
        peak = max(peak, float(np.max(np.abs(torque) / limits.torque)))
    jerk = np.abs(np.diff(acc, axis=0)).max() / (t[1] - t[0]) if len(t) > 1 else 0.0
    return peak, float(jerk)


def bench(names, repeat: int, closed_loop: bool) -> dict:
    limits = IRB4600_LIMITS
    out = {"host": platform.platform(), "python": platform.python_version(), "scenarios": {}}
    for name in names:
        q0, q1, rows, scene = _move(name)
        plant = controller_model(scene)
        row = {"move_deg": np.rad2deg(q1 - q0).round(3).tolist()}
        for planner in FEEDFORWARD_PLANNERS:
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                move = plan_feedforward(q0, q1, limits, planner=planner, plant=plant, rows=rows, q_other=np.zeros(12))
                times.append(time.perf_counter() - t0)
            tt = np.linspace(0.0, move.duration, 801)
            _, v, acc = move.sample(tt)
            torque, jerk = _plan_torque_fraction(move, plant, rows, limits)
            entry = {
                "plan_ms": float(np.median(times) * 1e3),
                "duration_s": float(move.duration),
                "plan_peak_speed_fraction": float(np.max(np.abs(v) / limits.speed)),
                "plan_peak_acceleration_fraction": float(np.max(np.abs(acc) / limits.acceleration)),
                "plan_peak_torque_fraction": torque,
                "plan_peak_jerk_rad_s3": jerk,
            }
            if closed_loop:
                scenario = get_scenario(name)
                result = scenario.run(scenario.configure({"limits": "irb4600", "feedforward_planner": planner}))
                m = result.metrics
                entry.update(
                    {
                        "time_to_1mm_s": m["time_to_1mm_s"],
                        "time_to_0_5px_s": m["time_to_0_5px_s"],
                        "final_position_error_mm": m["final_position_error_mm"],
                        "final_feature_error_px": m["final_feature_error_px"],
                        "closed_loop_peak_torque_fraction": m["peak_torque_fraction"],
                        "closed_loop_peak_speed_fraction": m["peak_speed_fraction"],
                    }
                )
            row[planner] = entry
        out["scenarios"][name] = row
    return out


def _print(result) -> None:
    keys = (
        "plan_ms",
        "duration_s",
        "plan_peak_acceleration_fraction",
        "plan_peak_torque_fraction",
        "plan_peak_jerk_rad_s3",
        "time_to_1mm_s",
        "time_to_0_5px_s",
        "final_position_error_mm",
        "closed_loop_peak_torque_fraction",
    )
    for name, row in result["scenarios"].items():
        print(f"\n{name}: move {row['move_deg']} deg")
        print(f"  {'':34s}" + "".join(f"{p:>12s}" for p in FEEDFORWARD_PLANNERS))
        for k in keys:
            if k in row[FEEDFORWARD_PLANNERS[0]]:
                print(f"  {k:34s}" + "".join(f"{row[p][k]:12.4g}" for p in FEEDFORWARD_PLANNERS))
        ratio = row["toppra"]["plan_ms"] / row["ruckig"]["plan_ms"]
        print(
            f"  planning: ruckig is {ratio:.1f}x faster than Toppra; Toppra's move is "
            f"{(1 - row['toppra']['duration_s'] / row['ruckig']['duration_s']) * 100:.1f}% shorter"
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-closed-loop", action="store_true")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    result = bench(args.scenarios, max(1, args.repeat), not args.no_closed_loop)
    _print(result)
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
