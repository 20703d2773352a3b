"""The claims a run is checked against, and their PASS / FAIL: what ``vsdrake run NAME [--check]`` prints.

A run's claims come from its own metrics when it checks itself (``full-sequence``'s per-stage
``checks``; ``headline``'s table), else from the headline table's row for that scenario and feature
source (``tool-scenario-1``, ``tool-scenario-1 (rendered)``, ...). ``--check`` makes the exit
status say whether every claim passed.
"""

from __future__ import annotations

from vsdrake.scenarios.headline import HEADLINE_RUNS, derived_metrics

__all__ = ["collect_claims", "format_claims"]


def _from_checks(metrics: dict, prefix: str = "") -> list[dict]:
    rows = []
    for key, value in metrics.items():
        if key == "checks" and isinstance(value, dict):
            for name, c in value.items():
                if isinstance(c, dict) and ("passed" in c or "agrees" in c):
                    rows.append(
                        {
                            "claim": f"{prefix}{name}",
                            "text": c.get("claim", ""),
                            "value": c.get("value"),
                            "passed": bool(c.get("passed", c.get("agrees"))),
                        }
                    )
        elif isinstance(value, dict):
            rows.extend(_from_checks(value, f"{prefix}{key}."))
    return rows


def collect_claims(name: str, metrics: dict, features: str | None = None, options: dict | None = None) -> list[dict]:
    """[{claim, text, value, passed}] for a run of ``name`` with ``metrics`` (empty if none is recorded).

    ``options``: the run's scenario options (``--set``, ``--duration``, ``--feedback-only``, ...). A headline
    row's claims apply only to a run with exactly that row's options; any other run has none recorded.
    """
    if name == "headline" and isinstance(metrics.get("rows"), list):  # headline.run's result
        metrics = {"scenarios": {r["label"]: r.get("checks", r.get("error")) for r in metrics["rows"]}}
    if name == "headline" and isinstance(metrics.get("scenarios"), dict):  # its metrics.json
        rows = []
        for label, checks in metrics["scenarios"].items():
            if not isinstance(checks, dict):  # a failed row: its error
                rows.append({"claim": label, "text": "runs", "value": checks, "passed": False})
                continue
            rows.extend(
                {"claim": f"{label}: {k}", "text": c["claim"], "value": c["value"], "passed": bool(c["agrees"])}
                for k, c in checks.items()
            )
        return rows
    rows = _from_checks(metrics)
    if rows:
        return rows
    given = {k: v for k, v in (options or {}).items() if v is not None}
    for row_label, scenario, row_options, checks in HEADLINE_RUNS:
        row = dict(row_options)
        row_features = row.pop("features", "model")
        if scenario == name and row_features == (features or "model") and row == given:
            m = derived_metrics(metrics)
            return [
                {"claim": key, "text": text, "value": m.get(key), "passed": bool(m.get(key) is not None and ok(m[key]))}
                for key, (text, ok) in checks.items()
            ]
    return []


def format_claims(rows: list[dict]) -> str:
    """One line per claim: PASS / FAIL, the claim, the value."""
    if not rows:
        return "claims: none recorded for this run"
    lines = []
    for r in rows:
        v = r["value"]
        shown = f"{v:.4g}" if isinstance(v, float) else str(v)
        lines.append(f"  {'PASS' if r['passed'] else 'FAIL'}  {r['claim']} = {shown}  ({r['text']})")
    n_fail = sum(not r["passed"] for r in rows)
    return "claims:\n" + "\n".join(lines) + f"\n{len(rows) - n_fail} of {len(rows)} claims pass"
