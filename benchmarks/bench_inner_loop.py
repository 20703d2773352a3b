"""Sim-time / wall-time ratio of the ``inner-loop-step`` scenario on the full two-arm plant.

Measured side by side in one run: Drake's C++ InverseDynamics vs the Python
FeedbackLinearization LeafSystem, fixed-step RK2 vs error-controlled RK3, and a
cProfile breakdown of where the time goes.

    .venv/bin/python benchmarks/bench_inner_loop.py [--repeat 3] [--json out.json] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import json
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vsdrake.scenarios.registry import get_scenario  # noqa: E402

VARIANTS = {
    "drake_fl_rk2_1ms": {},
    "python_fl_rk2_1ms": {"feedback_linearization": "python"},
    "drake_fl_rk3_acc1e-3": {"integrator": "runge_kutta3", "accuracy": 1e-3},
    "drake_fl_rk3_acc1e-6": {"integrator": "runge_kutta3", "accuracy": 1e-6},
}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--profile", action="store_true", help="print a cProfile breakdown of the default variant")
    args = p.parse_args(argv)
    base = get_scenario("inner-loop-step").configure()
    results = {}
    print(f"{'variant':<24} {'realtime x':>10} {'wall s':>8} {'derivs':>7} {'max dev % of step':>18}")
    for name, kw in VARIANTS.items():
        cfg = dataclasses.replace(base, **kw)
        best = None
        for _ in range(args.repeat):
            m = get_scenario("inner-loop-step").run(cfg).metrics
            if best is None or m["wall_time_s"] < best["wall_time_s"]:
                best = m
        results[name] = {
            "real_time_factor": best["real_time_factor"],
            "wall_time_s": best["wall_time_s"],
            "sim_time_s": best["sim_time_s"],
            "derivative_evaluations": best["derivative_evaluations"],
            "max_deviation_from_T_inner_pct_of_step": best["max_deviation_from_T_inner_pct_of_step"],
            "us_per_derivative": 1e6 * best["wall_time_s"] / max(best["derivative_evaluations"], 1),
        }
        r = results[name]
        print(
            f"{name:<24} {r['real_time_factor']:>10.2f} {r['wall_time_s']:>8.3f} {r['derivative_evaluations']:>7d} "
            f"{r['max_deviation_from_T_inner_pct_of_step']:>18.4f}"
        )
    ratio = results["drake_fl_rk2_1ms"]["real_time_factor"] / results["python_fl_rk2_1ms"]["real_time_factor"]
    print(
        f"\nC++ InverseDynamics vs Python FeedbackLinearization: {ratio:.2f}x faster; goal >= 10x real time: "
        f"{'PASS' if results['drake_fl_rk2_1ms']['real_time_factor'] >= 10 else 'FAIL'}"
    )
    results["ratio_drake_over_python_fl"] = ratio
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        get_scenario("inner-loop-step").run(dataclasses.replace(base, feedback_linearization="python")).metrics
        prof.disable()
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("cumulative").print_stats(15)
        print(s.getvalue())
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
