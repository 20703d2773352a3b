#!/usr/bin/env python
"""Do the X13 / X16 robustness ranges depend on the horizon or on the convergence rule? (issue 16, item 7)

Errata X13 (tool, section 7.1.2, Fig. 7.4) and X16 (visual, section 7.2.2, Figs. 7.9-7.10) give 1 %
robustness ranges of the true robot's L2 / L4, measured at one horizon (6 s tool, 3 s visual) with the
final value. This script re-runs the sweep files' grid points (50-130 % in steps of 10 %) **once at the
longest horizon** (12 s tool, 6 s visual) and reads every shorter horizon from the same run (the
simulation is causal: the run of T s is the first T s of a longer one; ``--check-prefix`` checks it),
under three rules:

- ``final``: the error at the horizon T is < 1 % (the sweeps' ``steady_state_error_x_pct`` / ``v1_ss_pct``,
  ``v3_ss_pct``);
- ``held``: the largest error over the last 10 % of the horizon is < 1 %;
- ``converging``: ``final`` and the error at T is no larger than at T/2 (X13 / X16's added test).

Tool: X error |X - X_target| / |X_target| in V-bar (as ``tool_metrics``). Visual: the larger of v1's and
v3's errors in % of their target values (as ``visual_metrics``). Model features, the sweep files' other
settings (``sweeps/robustness-tool.yaml``, ``sweeps/robustness-visual.yaml``). Writes ``OUT/horizons.json``
(and a per-system cache, so an interrupted study resumes) and prints Markdown tables (docs/sweeps.md,
"Horizon and convergence rule"; docs/errata.md X22). One process, one core: ~26 min on the shared machine.

Usage::

    python tools/robustness_horizons.py [--out results/horizons] [--only tool|visual] [--check-prefix]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vsdrake.diagrams.tool_system import simulate_tool  # noqa: E402
from vsdrake.diagrams.visual_system import simulate_visual  # noqa: E402
from vsdrake.scenarios.mimo import tool_scenario, visual_scenario  # noqa: E402
from vsdrake.scenarios.mimo_metrics import tool_pose_errors  # noqa: E402

#: the points: the sweep files' grid, 50-130 % in steps of 10 % (nominal, 100 %, is the exact model)
TOOL_POINTS = [0.5, 0.6, 0.7, 0.8, 0.9, 1.1, 1.2, 1.3]
VISUAL_POINTS = [0.5, 0.6, 0.7, 0.8, 0.9, 1.1, 1.2, 1.3]
#: (longest horizon simulated, the horizons read from it) per system
TOOL_HORIZONS = (12.0, (3.0, 6.0, 12.0))
VISUAL_HORIZONS = (6.0, (1.5, 3.0, 6.0))
RULES = ("final", "held", "converging")
THRESHOLD_PCT = 1.0


def tool_error_pct(length: str, scale: float, duration: float):
    """(t, X error % over time) of tool-scenario-1 with the true tool robot's ``length`` scaled."""
    scenario = tool_scenario("tool-scenario-1", duration=duration, plant_tool_robot_scale={length: scale})
    dut, series, _ = simulate_tool(scenario, features="model")
    pose = tool_pose_errors(dut, series)
    x, x_target = pose["X"][:, 0, 3], pose["X_target"][0, 3]
    return series["t"], np.abs(x - x_target) / abs(x_target) * 100.0


def visual_error_pct(length: str, scale: float, duration: float):
    """(t, max(v1, v3) error % over time) of visual-scenario-1 with the true camera robot's ``length`` scaled."""
    scenario = visual_scenario("visual-scenario-1", duration=duration, plant_camera_robot_scale={length: scale})
    dut, series, _ = simulate_visual(scenario, features="model")
    f, d = series["image_features"], series["desired_features"]
    v1 = np.abs(f[:, 2] - d[:, 2]) / np.abs(d[:, 2]) * 100.0
    v3 = np.abs(f[:, 8] - d[:, 8]) / np.abs(d[:, 8]) * 100.0
    return series["t"], np.maximum(v1, v3)


def error_at(t, e, time_s: float) -> float:
    """The error at the last logged sample at or before ``time_s``."""
    return float(e[np.searchsorted(t, time_s + 1e-9) - 1])


def rule_values(t, e, horizon: float) -> dict:
    """The error measures of one run read at ``horizon`` (s): final, held (max over the last 10 %), half."""
    keep = t <= horizon + 1e-9
    t, e = t[keep], e[keep]
    return {
        "final": error_at(t, e, horizon),
        "held": float(np.max(e[t >= 0.9 * horizon - 1e-9])),
        "half": error_at(t, e, horizon / 2),
    }


def passes(values: dict, rule: str) -> bool:
    """Whether a point is inside the 1 % range under ``rule``."""
    if rule == "final":
        return values["final"] < THRESHOLD_PCT
    if rule == "held":
        return values["held"] < THRESHOLD_PCT
    return values["final"] < THRESHOLD_PCT and values["final"] <= values["half"]


def one_range(points: dict, horizon: float, rule: str) -> str:
    """The contiguous run of passing scales around nominal (1.0 always passes: exact model), as 'lo-hi %'."""
    ok = {s: passes(points[s][horizon], rule) for s in points}
    scales = sorted([*ok, 1.0])
    ok[1.0] = True
    i = scales.index(1.0)
    lo = hi = i
    while lo > 0 and ok[scales[lo - 1]]:
        lo -= 1
    while hi < len(scales) - 1 and ok[scales[hi + 1]]:
        hi += 1
    lo_txt = f"{scales[lo] * 100:.0f}" if lo > 0 else f"≤{scales[0] * 100:.0f}"
    hi_txt = f"{scales[hi] * 100:.0f}" if hi < len(scales) - 1 else f"≥{scales[-1] * 100:.0f}"
    return f"{lo_txt}-{hi_txt} %"


def study(system: str, out: Path) -> dict:
    points, (longest, horizons), run = (
        (TOOL_POINTS, TOOL_HORIZONS, tool_error_pct)
        if system == "tool"
        else (VISUAL_POINTS, VISUAL_HORIZONS, visual_error_pct)
    )
    cache = out / f"{system}.json"
    done = json.loads(cache.read_text()) if cache.exists() else {}
    for length in ("L2", "L4"):
        for scale in points:
            key = f"{length}@{scale}"
            if key in done:
                continue
            start = time.perf_counter()
            t, e = run(length, scale, longest)
            done[key] = {str(h): rule_values(t, e, h) for h in horizons}
            done[key]["wall_s"] = time.perf_counter() - start
            cache.write_text(json.dumps(done, indent=1))
            print(f"{system} {key}: {done[key]}", flush=True)
    return done


def table(system: str, done: dict) -> list[str]:
    horizons = (TOOL_HORIZONS if system == "tool" else VISUAL_HORIZONS)[1]
    lines = [
        f"| {system} | length | " + " | ".join(f"{r} @ {h:g} s" for h in horizons for r in RULES) + " |",
        "|---|---|" + "---|" * (len(horizons) * len(RULES)),
    ]
    for length in ("L2", "L4"):
        pts = {
            float(k.split("@")[1]): {float(h): v for h, v in d.items() if h != "wall_s"}
            for k, d in done.items()
            if k.startswith(length + "@")
        }
        cells = [one_range(pts, h, r) for h in horizons for r in RULES]
        lines.append(f"| | {length} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"| {system} point | " + " | ".join(f"final / held / half @ {h:g} s" for h in horizons) + " |")
    lines.append("|---|" + "---|" * len(horizons))
    for key, d in sorted(done.items()):
        cells = [f"{d[str(h)]['final']:.3g} / {d[str(h)]['held']:.3g} / {d[str(h)]['half']:.3g}" for h in horizons]
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def check_prefix() -> None:
    """A run of T s against the first T s of a longer run, at one tool and one visual point."""
    for name, run, scale, (short, long_) in (
        ("tool", tool_error_pct, 0.6, (3.0, 6.0)),
        ("visual", visual_error_pct, 0.8, (1.5, 3.0)),
    ):
        t1, e1 = run("L2", scale, short)
        t2, e2 = run("L2", scale, long_)
        print(
            f"{name} L2@{scale}: error at {short} s alone {error_at(t1, e1, short):.6g} %, "
            f"in the {long_} s run {error_at(t2, e2, short):.6g} %"
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/horizons"))
    parser.add_argument("--only", choices=("tool", "visual"))
    parser.add_argument("--check-prefix", action="store_true")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.check_prefix:
        check_prefix()
        return 0
    results = {}
    for system in ("tool", "visual"):
        if args.only in (None, system):
            results[system] = study(system, args.out)
    (args.out / "horizons.json").write_text(json.dumps(results, indent=1))
    for system, done in results.items():
        print("\n".join(table(system, done)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
