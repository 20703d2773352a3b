"""The claims a run is checked against, and their PASS / FAIL: what ``vsdrake run NAME [--check]`` prints.

The claims are data: each catalog entry's ``claims`` (:class:`~vsdrake.scenarios.base.Claim`), applying to
a run whose options (besides the entry's defaults) equal the claim's ``when``; ``full-sequence`` checks
itself (each stage's ``checks``) and ``headline`` judges its rows. ``--check`` makes the exit status say
whether every claim passed.
"""

from __future__ import annotations

from vsdrake.scenarios.registry import get_scenario

__all__ = ["collect_claims", "format_claims"]


def collect_claims(name: str, metrics: dict, options: dict | None = None) -> list[dict]:
    """[{claim, text, value, passed, op, bound}] for a run of ``name`` with ``options`` and ``metrics`` (empty if none applies)."""
    return get_scenario(name).judge(metrics, options)


def format_claims(rows: list[dict]) -> str:
    """One line per claim: PASS / FAIL, the claim, the value."""
    if not rows:
        return "claims: none recorded for this run"
    lines = []
    for r in rows:
        v = r["value"]
        shown = f"{v:.4g}" if isinstance(v, float) else str(v)
        source = "vsdrake's goal" if r.get("source") == "goal" else "dissertation"
        lines.append(f"  {'PASS' if r['passed'] else 'FAIL'}  {r['claim']} = {shown}  ({source}: {r['text']})")
    n_fail = sum(not r["passed"] for r in rows)
    return "claims:\n" + "\n".join(lines) + f"\n{len(rows) - n_fail} of {len(rows)} claims pass"
