#!/usr/bin/env python
"""Why the "out of view" tool runs settle sooner than the in-view one (issue 16, item 4; docs/errata.md X21).

Section 7.1.1: in view (Fig. 7.1) "response times under 0.3 seconds"; out of view (Figs. 7.2-7.3) "still
achieves convergence in less than one second", i.e. slower. vsdrake measures tool-scenario-1 0.150 s and
tool-scenario-2/-3 0.006 / 0.008 s (errata X9). This prints, per run (model features, 2 s): the initial
distance, the 2 % band the settling time uses (2 % of that distance), the position error after 5-100 ms, the
settling time in the 2 % band and in absolute bands (12.47 mm = tool-scenario-1's 2 % band, 5 mm, 1 mm), and
the time the markers are out of view; with the default feedforward (tau_forward = 1 ms), without the joint
disturbance d_q (tool-scenario-3 is -2 with d_q), and with a slower feedforward (tau_forward = 0.1 s).

Usage::

    python tools/out_of_view_settling.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vsdrake.control.metrics import settling_time  # noqa: E402
from vsdrake.diagrams.tool_system import simulate_tool  # noqa: E402
from vsdrake.scenarios.mimo import tool_scenario  # noqa: E402
from vsdrake.scenarios.mimo_metrics import tool_pose_errors  # noqa: E402

CASES = [
    ("tool-scenario-1", {}),
    ("tool-scenario-2", {}),
    ("tool-scenario-3", {}),
    ("tool-scenario-1", {"d_q_deg": [0.0] * 6}),
    ("tool-scenario-1", {"tau_forward": 0.1}),
    ("tool-scenario-3", {"tau_forward": 0.1}),
]
ABSOLUTE_BANDS_MM = (12.47, 5.0, 1.0)
TIMES_MS = (5, 10, 20, 50, 100)


def measure(name: str, options: dict, duration: float = 2.0) -> dict:
    """The numbers of one run (see the module docstring)."""
    scenario = tool_scenario(name, duration=duration, **options)
    dut, series, _ = simulate_tool(scenario, features="model")
    t = series["t"]
    e = tool_pose_errors(dut, series)["position_m"]
    dt = np.diff(t, append=t[-1])
    return {
        "initial_distance_mm": float(e[0] * 1e3),
        "band_mm": float(0.02 * e[0] * 1e3),
        "settling_time_s": settling_time(t, e, 0.0, e[0]),
        "error_mm": {ms: float(np.interp(ms / 1e3, t, e) * 1e3) for ms in TIMES_MS},
        "settling_abs_s": {b: settling_time(t, e, 0.0, b / 1e3, band=1.0) for b in ABSOLUTE_BANDS_MM},
        "out_of_view_s": float(np.sum(dt[series["view_margin"][:, 0] < 0])),
    }


def main() -> int:
    head = (
        "| run | d0 (mm) | 2 % band (mm) | T_s 2 % (s) | error at "
        + ", ".join(f"{ms}" for ms in TIMES_MS)
        + " ms (mm) | T_s in "
        + " / ".join(f"{b:g}" for b in ABSOLUTE_BANDS_MM)
        + " mm (s) | out of view (s) |"
    )
    print(head)
    print("|---" * 7 + "|")
    for name, options in CASES:
        m = measure(name, options)
        label = name + ("" if not options else " " + ", ".join(f"{k}={v}" for k, v in options.items()))
        print(
            f"| {label} | {m['initial_distance_mm']:.1f} | {m['band_mm']:.2f} | {m['settling_time_s']:.3f} | "
            + ", ".join(f"{v:.1f}" for v in m["error_mm"].values())
            + " | "
            + " / ".join(f"{v:.3f}" for v in m["settling_abs_s"].values())
            + f" | {m['out_of_view_s']:.3f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
