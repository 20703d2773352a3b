#!/usr/bin/env python
"""The camera path's goals under the model errors the sweeps use (issue 11, item 3): a table.

Every rendered goal of the headline table (tool-scenario-1..3: <= 1 mm and <= 0.1 deg held over
the last 0.5 s; visual-scenario-1..2: <= 0.5 px) is run through rendered images (``--features
rendered``, the shipped defaults) under each model error, one fresh ``python -m vsdrake run``
process per case:

- ``nominal``;
- tool scenarios: the true tool robot's L2 and L4 at +-5 % (``plant_tool_robot_scale``; the
  controller, IK and estimator keep the nominal lengths); the d_q encoder offsets are those of
  Table 7.1 in tool-scenario-1 and -3 already;
- every scenario: a camera-mount error of 2 mm / 0.2 deg (``camera_mount_error`` = [2, 0, 0, 0,
  0.2, 0]: along the baseline, and about the camera's y axis, which moves the image
  sideways: about 6.6 mm at the bolt);
- ``unseen``: draws that no test uses (seed 20261217): d_q uniform in +-0.5 deg per joint and a
  mount error of 2 mm / 0.2 deg in random directions, per scenario; and three tool-scenario-1 runs
  with, besides, the bolt anywhere in the workpiece's reach (x 2.65-3.1 m, y +-0.25 m) and the start
  offset uniform in +-20 deg per joint from the target joints.
- link-length cases are also run over 3 s (with eq. 6.34 read on the feature Jacobian, errata X4's earlier
  reading, ``--set dls_measure=features``, a 5 % link error was still being corrected at 2 s even with
  exact model features).

The checks are the scenario's rendered-features claims (``catalog.yaml``, ``when: {features: rendered}``). Writes
``OUT/robustness.json`` and prints a Markdown table (docs/sequence.md quotes it). Each run's outputs
stay in its case folder with a ``case.json``; re-running with the same ``--out`` reuses every finished
run (an interrupted table loses nothing), and a failed run is reported in its row, not fatal.

Usage::

    python tools/robustness_rendered.py [--out results/robustness] [--jobs 2] [--only tool-scenario-1] [--case mount]
        [--set KEY=VALUE ...]   (an option added to every case, e.g. dls_lambda_max=0: eq. 6.34's damping off)
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from freeze_golden import run_raw  # noqa: E402  (the golden file's runner: one fresh process per run)

from vsdrake.scenarios.mimo_metrics import derived_metrics  # noqa: E402
from vsdrake.scenarios.registry import get_scenario, parse_set  # noqa: E402

TOOL = ("tool-scenario-1", "tool-scenario-2", "tool-scenario-3")
VISUAL = ("visual-scenario-1", "visual-scenario-2")
MOUNT = [2.0, 0.0, 0.0, 0.0, 0.2, 0.0]
SEED = 20261217


def _unseen(rng, tool: bool) -> dict:
    d = rng.normal(size=3)
    r = rng.normal(size=3)
    mount = np.r_[2.0 * d / np.linalg.norm(d), 0.2 * r / np.linalg.norm(r)].round(4).tolist()
    opts = {"camera_mount_error": mount}
    if tool:
        opts["d_q_deg"] = rng.uniform(-0.5, 0.5, 6).round(3).tolist()
    return opts


def cases(only=None) -> list[tuple[str, str, dict]]:
    rng = np.random.default_rng(SEED)
    out = []
    for name in TOOL + VISUAL:
        tool = name in TOOL
        unseen = _unseen(rng, tool)  # drawn for every scenario, so --only does not change the draws
        if only and name not in only:
            continue
        out.append((name, "nominal", {}))
        if tool:
            for link in ("L2", "L4"):
                for s in (0.95, 1.05):
                    out.append((name, f"{link} x {s:g}", {"plant_tool_robot_scale": {link: s}}))
                    out.append((name, f"{link} x {s:g}, 3 s", {"plant_tool_robot_scale": {link: s}, "duration": 3.0}))
        out.append((name, "mount 2 mm / 0.2 deg", {"camera_mount_error": MOUNT}))
        out.append((name, "unseen d_q + mount" if tool else "unseen mount", unseen))
    # unseen bolts (anywhere in the workpiece's reach, as in benchmarks/bench_detection.py) and starts,
    # with unseen d_q and mount errors
    rng = np.random.default_rng(SEED + 1)
    for k in range(3):
        opts = {
            **_unseen(rng, True),
            "bolt": [round(rng.uniform(2.65, 3.1), 3), round(rng.uniform(-0.25, 0.25), 3), 0.0],
            "start_offset_deg": rng.uniform(-20, 20, 6).round(1).tolist(),
        }
        if not only or "tool-scenario-1" in only:
            out.append(("tool-scenario-1", f"unseen bolt + start {k + 1}", opts))
    return out


def _checks(name: str) -> dict:
    """{metric: claim} of ``name``'s rendered-features claims."""
    return {c.metric: c for c in get_scenario(name).claims_for({"features": "rendered"})}


def _run(name: str, options: dict, d: Path, features: str):
    """One run in a fresh process (``freeze_golden.run_raw``: this repository's vsdrake, headless plots); a
    finished run of the same case (``case.json`` + ``metrics.json``) is reused, so an interrupted table
    resumes where it stopped. Returns (derived metrics, None) or (None, the error's last line)."""
    case = {"scenario": name, "features": features, "options": options}
    if (
        (d / "metrics.json").is_file()
        and (d / "case.json").is_file()
        and json.loads((d / "case.json").read_text()) == case
    ):
        return derived_metrics(json.loads((d / "metrics.json").read_text())), None
    args = ["--features", features]
    for k, v in options.items():
        args += ["--set", f"{k}={json.dumps(v)}"]
    try:
        metrics = run_raw(name, d, args)["metrics.json"]
    except RuntimeError as exc:
        return None, str(exc).strip().splitlines()[-1]
    (d / "case.json").write_text(json.dumps(case))
    return derived_metrics(metrics), None


def run_case(name: str, label: str, options: dict, out: Path) -> dict:
    """The case through rendered images (judged) and with model features (the same loop with a perfect
    camera: what the camera path adds)."""
    d = out / name / label.replace(" ", "_").replace("/", "-").replace(",", "")
    row = {"scenario": name, "case": label, "options": options, "out": str(d)}
    m, err = _run(name, options, d, "rendered")
    if err:
        row["error"] = err
        return row
    row["values"] = {k: m.get(k) for k in _checks(name)}
    row["passed"] = all(c.holds(m.get(k)) for k, c in _checks(name).items())
    if "tool_target" in m:
        row["tool_target"] = m["tool_target"]
    model, err = _run(name, options, d / "model", "model")
    row["model_values"] = {k: model.get(k) for k in _checks(name)} if model else {"error": err}
    return row


def table(rows) -> str:
    lines = [
        "| scenario | case | rendered: tool position (mm) | tool axis (deg) | image (px) | goals | "
        "model features: position (mm) | axis (deg) | image (px) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    keys = (
        "max_position_error_last_0_5_s_mm",
        "max_orientation_error_last_0_5_s_deg",
        "max_true_feature_error_last_0_5_s_px",
    )
    for r in rows:

        def f(v, k):
            return f"{v[k]:.3f}" if isinstance(v.get(k), float) else "-"

        v, mv = r.get("values", {}), r.get("model_values", {})
        verdict = "error: " + r["error"] if "error" in r else ("PASS" if r["passed"] else "**FAIL**")
        lines.append(
            f"| {r['scenario']} | {r['case']} | "
            + " | ".join(f(v, k) for k in keys)
            + f" | {verdict} | "
            + " | ".join(f(mv, k) for k in keys)
            + " |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "results" / "robustness")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--only", nargs="*", default=None, help="scenarios to run (default: all)")
    p.add_argument("--case", default=None, help="only the cases whose label contains this text")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario option added to every case, e.g. --set dls_lambda_max=0 (use its own --out)",
    )
    args = p.parse_args(argv)
    extra = parse_set(args.overrides)  # vsdrake run's --set: KEY=VALUE, the value parsed as YAML
    todo = [
        (n, label, {**opts, **extra}) for n, label, opts in cases(args.only) if args.case is None or args.case in label
    ]
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = list(pool.map(lambda c: run_case(*c, args.out), todo))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "robustness.json").write_text(json.dumps(rows, indent=1))
    print(table(rows))
    n_fail = sum(not r.get("passed", False) for r in rows)
    print(f"\n{len(rows) - n_fail} of {len(rows)} cases pass every goal")
    return 0 if n_fail == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
