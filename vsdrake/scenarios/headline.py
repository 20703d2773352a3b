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
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsdrake.config import ConfigError, check_choice
from vsdrake.scenarios.base import Scenario
from vsdrake.scenarios.mimo_metrics import LIMIT_KEYS
from vsdrake.scenarios.output import json_safe, write_metrics
from vsdrake.scenarios.registry import get_scenario, scenarios

__all__ = ["HeadlineConfig", "HeadlineRun", "results_table", "limits_table", "reconstructions_table"]


def _bound(c: dict) -> str:
    op, bound = c.get("op"), c.get("bound")
    return "" if op is None else f"{op} {bound:g}" if isinstance(bound, (int, float)) else f"{op} {bound}"


def results_table(rows: list[dict]) -> str:
    """Markdown: one line per (scenario, metric) with vsdrake's value, what the dissertation says (only that),
    vsdrake's own goal where the check is ours, the check applied and the verdict; a row reconstructed to
    match the text (docs/errata.md) says so, with its reason."""
    lines = [
        "| scenario | metric | vsdrake | dissertation | goal (vsdrake's) | check | agrees |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['label']} | (failed) | {r['error']} | | | | no |")
            continue
        for key, c in r["checks"].items():
            v = c["value"]
            shown = f"{v:.4g}" if isinstance(v, float) else str(v)
            said, goal = (c["claim"], "-") if c.get("source", "dissertation") == "dissertation" else ("-", c["claim"])
            lines.append(
                f"| {r['label']} | {key} | {shown} | {said} | {goal} | {_bound(c)} | {'yes' if c['agrees'] else 'NO'} |"
            )
        lines.append(f"| {r['label']} | flags | {', '.join(r['flags']) or '-'} | | | | |")
        if r.get("reconstruction"):
            lines.append(f"| {r['label']} | reconstruction: true | {r['reconstruction_reason']} | | | | |")
    return "\n".join(lines)


def reconstructions_table() -> str:
    """Markdown: every result of the catalog that is reconstructed to match the text, with its reason."""
    lines = ["| errata | scenario | applies to runs with | reason |", "|---|---|---|---|"]
    for name, scenario in scenarios().items():
        for rec in scenario.reconstructions:
            when = ", ".join(f"{k} = {v}" for k, v in rec.when.items()) or "every run"
            lines.append(f"| {rec.id} | {name} | {when} | {rec.reason} |")
    return "\n".join(lines)


def _limit_parts(label: str, metrics: dict):
    """(row label, the limits study's values) of a run: one row, or one per stage of a sequence."""
    if "stages" in metrics:
        for stage, sm in metrics["stages"].items():
            if "limits_study" in sm:
                yield f"{label} {stage}", dict(sm["limits_study"])
        return
    yield label, {k: metrics[k] for k in LIMIT_KEYS if k in metrics}


def limits_table(study: list[dict]) -> str:
    """Markdown: the limits study, ideal and irb4600 rows side by side."""
    head = (
        "| scenario | limits | time to 1 mm (s) | time to 0.5 px (s) | final error (mm) | final feature error (px) "
        "| peak speed / torque / voltage (x limit) | energy (J) |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    fmt = lambda v: "-" if v is None else (f"{v:.4g}" if isinstance(v, (int, float)) else str(v))  # noqa: E731
    for r in study:
        if r.get("error"):
            lines.append(f"| {r['label']} | {r['limits']} | (failed: {r['error']}) | | | | | |")
            continue
        peaks = " / ".join(
            fmt(r.get(k)) for k in ("peak_speed_fraction", "peak_torque_fraction", "peak_voltage_fraction")
        )
        lines.append(
            f"| {r['label']} | {r['limits']} | {fmt(r.get('time_to_1mm_s'))} | {fmt(r.get('time_to_0_5px_s'))} "
            f"| {fmt(r.get('final_position_error_mm'))} | {fmt(r.get('final_feature_error_px'))} | {peaks} "
            f"| {fmt(r.get('energy_j'))} |"
        )
    return "\n".join(lines)


@dataclass
class HeadlineConfig:
    """Options of the headline: every row's feature source (a row's own ``features`` wins) and a duration
    that replaces every row's."""

    features: str = "model"
    duration: float | None = None
    #: Also run the limits study (``limits_rows``, ideal and irb4600 side by side; docs/limits.md).
    limits_study: bool = True

    def __post_init__(self):
        check_choice("features", self.features, ("model", "rendered"))
        if self.duration is not None and not (np.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"duration must be None or > 0 s; got {self.duration!r}")


def _dirname(label: str) -> str:
    return label.replace(" ", "-").replace("/", "-")


class HeadlineRun(Scenario):
    """The ``headline`` kind: its entry's ``rows``, each a registered scenario with options, judged on its claims."""

    Config = HeadlineConfig
    data_keys = ("rows", "limits_rows")

    @property
    def rows(self) -> list[dict]:
        return self.data.get("rows", [])

    @property
    def limits_rows(self) -> list[dict]:
        return self.data.get("limits_rows", [])

    def judge(self, metrics: dict, overrides: dict | None = None) -> list[dict]:
        """Every row's checks (from a run's result, ``rows``, or its metrics.json, ``scenarios``)."""
        if isinstance(metrics.get("rows"), list):
            metrics = {"scenarios": {r["label"]: r.get("checks", r.get("error")) for r in metrics["rows"]}}
        judged = []
        for label, checks in metrics.get("scenarios", {}).items():
            if not isinstance(checks, dict):  # a failed row: its error
                judged.append({"claim": label, "text": "runs", "value": checks, "passed": False})
                continue
            judged.extend(
                {
                    "claim": f"{label}: {k}",
                    "text": c["claim"],
                    "value": c["value"],
                    "passed": bool(c["agrees"]),
                    **{key: c[key] for key in ("op", "bound", "source") if key in c},
                }
                for k, c in checks.items()
            )
        return judged

    def run(self, config=None, *, out=None, meshcat=None):
        config = self.configure() if config is None else config
        if out is not None:
            result, series = self._rows(config, Path(out), meshcat)
        else:  # the rows write their outputs: into a directory that is dropped
            with tempfile.TemporaryDirectory(prefix="vsdrake-headline-") as tmp:
                result, series = self._rows(config, Path(tmp), meshcat)
        return self.result(config, result, series, out)

    def _rows(self, config, out: Path, meshcat):
        """Run the rows into ``out``; return ({"rows": [...], "all_agree": bool, ...}, {label: series})."""
        series, stream = {}, sys.stdout
        rows = []
        t0 = time.perf_counter()
        for entry in self.rows:
            label, sub = entry["label"], out / _dirname(entry["label"])
            if meshcat is not None:
                meshcat.Delete()
                meshcat.DeleteRecording()
            try:
                scenario = get_scenario(entry["scenario"])
                options = {"features": config.features, **entry.get("options", {})}
                if config.duration is not None:
                    options["duration"] = config.duration
                result = scenario.run(scenario.configure(options), out=sub, meshcat=meshcat)
            except Exception as exc:  # noqa: BLE001 - a failed scenario is a row, the others still run
                rows.append({"label": label, "error": f"{type(exc).__name__}: {exc}"})
                print(f"{label}: FAILED ({type(exc).__name__}: {exc})", file=stream, flush=True)
                continue
            series[label] = result.series
            m = result.metrics
            row = {
                "label": label,
                "out": str(sub),
                "flags": m.get("flags", []),
                "reconstruction": bool(m.get("reconstruction")),
                "reconstruction_reason": m.get("reconstruction_reason"),
                "checks": {},
            }
            for c in scenario.judge(m, entry.get("options", {})):
                row["checks"][c["claim"]] = {
                    "value": c["value"],
                    "claim": c["text"],
                    "agrees": c["passed"],
                    "op": c["op"],
                    "bound": c["bound"],
                    "source": c["source"],
                }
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
        study = self._limits_study(config, out / "limits", stream) if config.limits_study else []
        result = {
            "rows": rows,
            "limits_study": study,
            "features": config.features,
            "wall_time_s": time.perf_counter() - t0,
            "all_agree": all(not r.get("error") and all(c["agrees"] for c in r["checks"].values()) for r in rows),
        }
        out.mkdir(parents=True, exist_ok=True)
        (out / "results.md").write_text(
            "# vsdrake headline results (model features; rows marked rendered: through the camera)\n\n"
            + table
            + "\n\nThe dissertation column holds only what the dissertation says; the goal column, vsdrake's own goals "
            "(the text states no precision at the bolt). Disagreements are explained in "
            "docs/errata.md; flags: `exceeds_joint_speed_limits` = faster than ABB's IRB 4600 axis speeds.\n"
            + "\n## Reconstructions (results made to match the text where it does not determine them)\n\n"
            + reconstructions_table()
            + "\n"
            + (
                "\n## With real limits (docs/limits.md)\n\n"
                + limits_table(study)
                + "\n\nPeaks are fractions of the irb4600 limits (docs/limits.md) for both rows; energy is eq. (4.19)'s "
                "sum int V i dt of the moving robot's motors.\n"
                if study
                else ""
            )
        )
        (out / "results.json").write_text(json.dumps(json_safe(result), indent=2))
        write_metrics(
            out,
            {
                "all_agree": result["all_agree"],
                "wall_time_s": result["wall_time_s"],
                "scenarios": {r["label"]: r.get("checks", r.get("error")) for r in rows},
                "reconstructions": {r["label"]: r["reconstruction_reason"] for r in rows if r.get("reconstruction")},
            },
        )
        shown = table + ("\n\n" + limits_table(study) if study else "")
        print("\n" + shown + f"\n\nwrote {out / 'results.md'}", file=stream, flush=True)
        return result, series

    def _limits_study(self, config, out: Path, stream) -> list[dict]:
        """Every ``limits_rows`` entry run with ``limits: ideal`` and ``limits: irb4600`` (model features)."""
        study = []
        for entry in self.limits_rows:
            for limits in ("ideal", "irb4600"):
                label = f"{entry['label']} [{limits}]"
                options = {**entry.get("options", {}), "limits": limits}
                if config.duration is not None:
                    options["duration"] = config.duration
                try:
                    scenario = get_scenario(entry["scenario"])
                    m = scenario.run(
                        scenario.configure(options), out=out / _dirname(f"{entry['label']}-{limits}")
                    ).metrics
                except Exception as exc:  # noqa: BLE001 - a failed run is a row, the others still run
                    study.append({"label": entry["label"], "limits": limits, "error": f"{type(exc).__name__}: {exc}"})
                    print(f"{label}: FAILED ({type(exc).__name__}: {exc})", file=stream, flush=True)
                    continue
                for part, values in _limit_parts(entry["label"], m):
                    study.append({"label": part, "limits": limits, **values})
                print(f"{label}: done", file=stream, flush=True)
        return study
