"""The README's main job: the headline MIMO scenarios, one results table next to the dissertation.

``vsdrake run headline --out results`` runs ``tool-scenario-1..3`` and ``visual-scenario-1..2``
(feedforward + feedback, visual-scenario-2 with feedback only, and the R1/R2-only feedback that
reproduces section 7.2.1, docs/errata.md X12) in model mode, and the tool and visual scenarios
again through rendered images (rows marked "(rendered)", docs/errata.md V11), each into
``OUT/<scenario>/`` (metrics.json, timeseries.csv, plots, and a Meshcat recording.html of both
robots), then prints and writes ``OUT/results.md`` and ``OUT/results.json``: scenario x metric,
each next to the dissertation's claim, with a verdict. A scenario that fails is recorded as a
row with its error, and the others still run.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.scenarios import mimo
from vsdrake.scenarios.mimo import R1R2_DEMO_START_OFFSET_DEG
from vsdrake.scenarios.output import json_safe, write_metrics

__all__ = ["HEADLINE_SCENARIOS", "HEADLINE_RUNS", "run", "results_table"]

HEADLINE_SCENARIOS = {
    "headline": "the README's main job: tool-scenario-1..3 and visual-scenario-1..2 (+ feedback only) in model "
    "mode, Meshcat recordings, and a results table next to the dissertation's claims",
}

#: (row label, scenario, run() options, {metric: (claim text, check)})
HEADLINE_RUNS = [
    (
        "tool-scenario-1",
        "tool-scenario-1",
        {},
        {
            "settling_time_s": ("< 0.3 s", lambda v: v < 0.3),
            "final_position_error_mm": ("<= 1 mm", lambda v: v <= 1.0),
            "final_orientation_error_deg": ("<= 0.1 deg (tool axis)", lambda v: v <= 0.1),
        },
    ),
    (
        "tool-scenario-2",
        "tool-scenario-2",
        {},
        {
            "settling_time_s": ("< 1 s", lambda v: v < 1.0),
            "final_position_error_mm": ("<= 1 mm", lambda v: v <= 1.0),
            "max_switch_jump_px": ("no step at the switch", lambda v: v < 1e-9),
        },
    ),
    (
        "tool-scenario-3",
        "tool-scenario-3",
        {},
        {
            "settling_time_s": ("< 1 s", lambda v: v < 1.0),
            "final_position_error_mm": ("<= 1 mm", lambda v: v <= 1.0),
            "max_switch_jump_px": ("no step at the switch", lambda v: v < 1e-9),
        },
    ),
    (
        "visual-scenario-1",
        "visual-scenario-1",
        {},
        {
            "settling_time_s": ("< 2 s (feedforward)", lambda v: v < 2.0),
            "final_feature_error_px": ("all nine <= 0.5 px", lambda v: v <= 0.5),
        },
    ),
    (
        "visual-scenario-2",
        "visual-scenario-2",
        {},
        {
            "settling_time_s": ("< 2 s (feedforward)", lambda v: v < 2.0),
            "final_feature_error_px": ("all nine <= 0.5 px", lambda v: v <= 0.5),
        },
    ),
    (
        "visual-scenario-2 feedback only",
        "visual-scenario-2",
        {"feedforward": False},
        {
            "settling_time_s": ("< 3 s, slower than with feedforward", lambda v: v < 3.0),
            "final_feature_error_px_R3": ("R3 unmatched (local minimum, section 7.2.1)", lambda v: v > 0.5),
        },
    ),
    # The same scenarios through the camera (docs/errata.md V11): rendered HD1080 images at 30 fps,
    # pixel-area integrated marker windows, the sphere fit. The checks use the *true* errors
    # (the robots' real poses), held over the last 0.5 s; they are vsdrake's goals for the camera path.
    (
        "tool-scenario-1 (rendered)",
        "tool-scenario-1",
        {"features": "rendered"},
        {
            "max_position_error_last_0_5_s_mm": ("goal: <= 1 mm, held over the last 0.5 s", lambda v: v <= 1.0),
            "max_orientation_error_last_0_5_s_deg": ("goal: <= 0.1 deg tool axis, held", lambda v: v <= 0.1),
        },
    ),
    (
        "tool-scenario-2 (rendered)",
        "tool-scenario-2",
        {"features": "rendered"},
        {
            "max_position_error_last_0_5_s_mm": ("goal: <= 1 mm, held over the last 0.5 s", lambda v: v <= 1.0),
            "max_orientation_error_last_0_5_s_deg": ("goal: <= 0.1 deg tool axis, held", lambda v: v <= 0.1),
        },
    ),
    (
        "tool-scenario-3 (rendered)",
        "tool-scenario-3",
        {"features": "rendered"},
        {
            "max_position_error_last_0_5_s_mm": ("goal: <= 1 mm, held over the last 0.5 s", lambda v: v <= 1.0),
            "max_orientation_error_last_0_5_s_deg": ("goal: <= 0.1 deg tool axis, held", lambda v: v <= 0.1),
        },
    ),
    (
        "visual-scenario-1 (rendered)",
        "visual-scenario-1",
        {"features": "rendered"},
        {
            "max_true_feature_error_last_0_5_s_px": (
                "goal: all nine <= 0.5 px, held over the last 0.5 s",
                lambda v: v <= 0.5,
            ),
        },
    ),
    (
        "visual-scenario-2 (rendered)",
        "visual-scenario-2",
        {"features": "rendered"},
        {
            "max_true_feature_error_last_0_5_s_px": (
                "goal: all nine <= 0.5 px, held over the last 0.5 s",
                lambda v: v <= 0.5,
            ),
        },
    ),
    # docs/errata.md X12: the printed result comes back when only R1 and R2 are fed back
    (
        "visual R1/R2-only feedback",
        "visual-scenario-1",
        {
            "feedforward": False,
            "feedback_points": [0, 1],
            "q_start_offset_deg": list(R1R2_DEMO_START_OFFSET_DEG),
            "duration": 4.0,
        },
        {
            "final_feature_error_px_R1R2": ("R1, R2 matched (<= 0.5 px)", lambda v: v <= 0.5),
            "final_feature_error_px_R3": ("R3 unmatched (section 7.2.1)", lambda v: v > 0.5),
        },
    ),
]


def _dirname(label: str) -> str:
    return label.replace(" ", "-").replace("/", "-")


def derived_metrics(metrics: dict) -> dict:
    """``metrics`` plus the values the headline's checks read (switch jump, R3 and R1/R2 feature errors)."""
    m = dict(metrics)
    log = m.get("switch_log")
    if log is not None:  # None (fails the check) when nothing switched or a jump is not a number
        jumps = [s["output_jump_px"] for s in log]
        m["max_switch_jump_px"] = (
            float(max(jumps)) if jumps and all(j is not None and np.isfinite(j) for j in jumps) else None
        )
    per_point = m.get("final_feature_error_px_per_point")
    if per_point:
        m["final_feature_error_px_R3"] = per_point["R3"]
        m["final_feature_error_px_R1R2"] = max(per_point["R1"], per_point["R2"])
    return m


def results_table(rows: list[dict]) -> str:
    """Markdown: one line per (scenario, metric) with vsdrake's value, the claim and the verdict."""
    lines = ["| scenario | metric | vsdrake | dissertation | agrees |", "|---|---|---|---|---|"]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['label']} | (failed) | {r['error']} | | no |")
            continue
        for key, c in r["checks"].items():
            v = c["value"]
            shown = f"{v:.4g}" if isinstance(v, float) else str(v)
            lines.append(f"| {r['label']} | {key} | {shown} | {c['claim']} | {'yes' if c['agrees'] else 'NO'} |")
        lines.append(f"| {r['label']} | flags | {', '.join(r['flags']) or '-'} | | |")
    return "\n".join(lines)


def run(name: str = "headline", *, out=None, duration=None, meshcat=None, features: str = "model", stream=None) -> dict:
    """Run the headline scenarios into ``out``; return {"rows": [...], "all_agree": bool, ...}."""

    if name != "headline":
        raise InvalidArgumentError(f"unknown scenario {name!r}; valid: ['headline']")
    stream = sys.stdout if stream is None else stream
    out = Path("results") if out is None else Path(out)
    rows = []
    t0 = time.perf_counter()
    for label, scenario, options, checks in HEADLINE_RUNS:
        sub = out / _dirname(label)
        if meshcat is not None:
            meshcat.Delete()
            meshcat.DeleteRecording()
        try:
            opts = dict(options)
            own = opts.pop("duration", None)
            d = own if duration is None else duration
            row_features = opts.pop("features", features)
            m = derived_metrics(mimo.run(scenario, out=sub, duration=d, meshcat=meshcat, features=row_features, **opts))
        except Exception as exc:  # noqa: BLE001 - a failed scenario is a row, the others still run
            rows.append({"label": label, "error": f"{type(exc).__name__}: {exc}"})
            print(f"{label}: FAILED ({type(exc).__name__}: {exc})", file=stream, flush=True)
            continue
        row = {"label": label, "out": str(sub), "flags": m.get("flags", []), "checks": {}}
        for key, (claim, ok) in checks.items():
            v = m.get(key)
            row["checks"][key] = {"value": v, "claim": claim, "agrees": bool(v is not None and ok(v))}
        rows.append(row)
        print(
            f"{label}: "
            + ", ".join(
                f"{k}={c['value']:.4g}" if isinstance(c["value"], float) else f"{k}={c['value']}"
                for k, c in row["checks"].items()
            ),
            file=stream,
            flush=True,
        )
    table = results_table(rows)
    result = {
        "rows": rows,
        "features": features,
        "wall_time_s": time.perf_counter() - t0,
        "all_agree": all(not r.get("error") and all(c["agrees"] for c in r["checks"].values()) for r in rows),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text(
        "# vsdrake headline results (model features; rows marked rendered: through the camera)\n\n"
        + table
        + "\n\nDisagreements are explained in "
        "docs/errata.md; flags: `exceeds_joint_speed_limits` = faster than ABB's IRB 4600 axis speeds.\n"
    )
    (out / "results.json").write_text(json.dumps(json_safe(result), indent=2))
    write_metrics(
        out,
        {
            "all_agree": result["all_agree"],
            "wall_time_s": result["wall_time_s"],
            "scenarios": {r["label"]: r.get("checks", r.get("error")) for r in rows},
        },
    )
    print("\n" + table + f"\n\nwrote {out / 'results.md'}", file=stream, flush=True)
    return result
