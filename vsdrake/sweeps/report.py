"""``vsdrake report DIR``: summary tables, robustness ranges, curves with spread bands, HTML.

The sweep file's ``report:`` block says what to show (docs/sweeps.md):

- ``success``: criteria a run must meet (besides ``status == ok``), e.g. the 1 % steady-state
  error of section 7.1.2 and ``stable``;
- ``ranges``: the interval of a parameter around its nominal value over which every run
  succeeds (the "1 % robustness range");
- ``curves``: a metric against a parameter (Figs. 7.4, 7.9, 7.10), one curve per value of
  ``group``; with several runs per point (random parameters, seeds) the median with a
  10-90 % band and a min-max band;
- ``tables``: a rows x columns table of the success rate or a metric's mean (Tables 4.2-4.3).

Every table is also written as CSV; the page is ``report/index.html``.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsdrake.config import from_dict as typed
from vsdrake.config import read_yaml_file
from vsdrake.sweeps import store
from vsdrake.sweeps.spec import ReportSpec, SweepError, SweepFile, normalise_name

__all__ = ["Report", "load_results", "success_mask", "robust_range", "curve_stats", "write_report"]


@dataclass
class Report:
    out: Path
    html: Path
    total: int
    finished: int
    failed: int
    tables: dict = field(default_factory=dict)  # name -> DataFrame
    figures: list = field(default_factory=list)  # PNG paths
    highlights: list = field(default_factory=list)


def _report_spec(directory: Path) -> tuple[ReportSpec, str | None]:
    """The sweep file's report block (and a warning instead when it cannot be read)."""
    path = directory / store.SWEEP_COPY
    try:
        data = read_yaml_file(path, "sweep file") if path.is_file() else {}
        return typed(SweepFile, normalise_name(data or {"scenario": "?"})).report, None
    except Exception as e:  # noqa: BLE001 - an old or hand-edited sweep.yaml: report without its report block
        return ReportSpec(), f"the report block of {path} was not used: {e}"


def load_results(directory):
    """(tasks x studies DataFrame joined with their rows, manifest). One line per (task, study).

    Parameter columns come from the manifest (``param.<name>``); rows add ``status``, the
    ``metric.<name>`` columns and run information. Unfinished tasks have ``status`` NaN.
    """
    import pandas as pd

    directory = Path(directory)
    manifest = store.read_manifest(directory)
    if manifest is None:
        raise SweepError(f"{directory} is not a sweep directory ({store.MANIFEST} is missing)")
    lines = []
    for t in manifest["tasks"]:
        for study in t["studies"]:
            line = {"task_key": t["key"], "study": study, "sample": t["sample"], "seed": t["seed"]}
            line.update({f"param.{k}": v for k, v in t["params"].items()})
            lines.append(line)
    tasks = pd.DataFrame(lines)
    tasks["seed"] = tasks["seed"].astype("Int64")
    rows = store.read_rows(directory, keys=[t["key"] for t in manifest["tasks"]])
    if rows.empty:
        rows = pd.DataFrame({"task_key": pd.Series(dtype=str), "status": pd.Series(dtype=str)})
    keep = [c for c in rows.columns if not c.startswith("param.") and c not in ("sample", "seed")]
    df = tasks.merge(rows[keep], on="task_key", how="left")
    return df, manifest


def success_mask(df, criteria) -> "np.ndarray":
    """True where the run finished ok and meets every criterion.

    A criterion applies to the studies whose rows have its metric (a sweep may pool studies of
    different scenarios); within such a study a run without the metric does not meet it.
    """
    ok = (df["status"] == "ok").to_numpy(dtype=bool, copy=True)
    for c in criteria:
        col = f"metric.{c.metric}"
        if col not in df:
            continue
        v = df[col]
        if "study" in df:
            applies = df.groupby("study")[col].transform(lambda s: s.notna().any()).to_numpy(dtype=bool)
        else:
            applies = np.ones(len(df), bool)
        met = np.ones(len(df), bool)
        if c.equals is not None:
            met &= (v == c.equals).fillna(False).to_numpy(dtype=bool)
        if c.max is not None or c.min is not None:
            x = pd_float(v)
            if c.max is not None:
                met &= np.nan_to_num(x, nan=np.inf) <= c.max
            if c.min is not None:
                met &= np.nan_to_num(x, nan=-np.inf) >= c.min
        ok &= ~applies | met
    return ok


def pd_float(series) -> np.ndarray:
    """A column as float64 (None and non-numbers -> NaN)."""
    import pandas as pd

    return pd.to_numeric(series, errors="coerce").to_numpy(dtype=float, na_value=np.nan)


def robust_range(values, rates, nominal=None):
    """The contiguous interval of sorted ``values`` with success rate 1 containing ``nominal``.

    Returns (low, high, at_low_edge, at_high_edge) or None. Without ``nominal`` the longest
    such interval.
    """
    v = np.asarray(values, float)
    r = np.asarray(rates, float)
    order = np.argsort(v)
    v, r = v[order], r[order]
    good = r >= 1.0 - 1e-12
    runs, start = [], None
    for i, g in enumerate(good):
        if g and start is None:
            start = i
        if (not g or i == len(good) - 1) and start is not None:
            runs.append((start, i if g else i - 1))
            start = None
    if not runs:
        return None
    if nominal is not None:
        inside = [(a, b) for a, b in runs if v[a] - 1e-12 <= nominal <= v[b] + 1e-12]
        if not inside:
            return None
        a, b = inside[0]
    else:
        a, b = max(runs, key=lambda ab: ab[1] - ab[0])
    return float(v[a]), float(v[b]), a == 0, b == len(v) - 1


def curve_stats(df, x: str, y: str, group: str | None = None):
    """Per (group, x): n, median, p10, p90, min, max of ``y`` over ok runs."""
    import pandas as pd

    ok = df[df["status"] == "ok"].copy()
    ok[y] = ok[y].astype(float)
    keys = [group, x] if group else [x]
    g = ok.groupby(keys, dropna=False)[y]
    stats = pd.DataFrame(
        {
            "n": g.size(),
            "median": g.median(),
            "p10": g.quantile(0.1),
            "p90": g.quantile(0.9),
            "min": g.min(),
            "max": g.max(),
            "mean": g.mean(),
        }
    )
    return stats.reset_index()


def _fmt(v):
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return f"{v:.4g}"
    return str(v)


def _is_numeric(series) -> bool:
    values = series.dropna()
    return all(isinstance(v, (bool, int, float, np.integer, np.floating)) for v in values)


def _param_columns(df, study):
    cols = [c for c in df.columns if c.startswith("param.")]
    sub = df[df["study"] == study]
    return [c for c in cols if sub[c].notna().any()]


def _hashable(df, col):
    """Lists (vector parameters) as tuples so they can be grouped."""
    return df[col].map(lambda v: tuple(v) if isinstance(v, (list, np.ndarray)) else v)


def write_report(directory, out=None) -> Report:
    """Write ``report/index.html`` (+ PNG, CSV) for sweep directory ``directory``; return a :class:`Report`."""
    import matplotlib.pyplot as plt
    import pandas as pd

    directory = Path(directory)
    df, manifest = load_results(directory)
    spec, warning = _report_spec(directory)
    out = Path(out) if out is not None else directory / "report"
    out.mkdir(parents=True, exist_ok=True)
    for c in [c for c in df.columns if c.startswith("param.")]:
        df[c] = _hashable(df, c)
    df["success"] = success_mask(df, spec.success)
    finished_keys = set(df.loc[df["status"].notna(), "task_key"])
    failed_keys = set(df.loc[df["status"] == "failed", "task_key"])
    report = Report(
        out=out,
        html=out / "index.html",
        total=int(manifest["n_tasks"]),
        finished=len(finished_keys),
        failed=len(failed_keys),
    )
    sections = []
    if warning:
        report.highlights.append(f"warning: {warning}")
        sections.append(("Warning", f"<p>{html.escape(warning)}</p>", None))
    criteria = (
        " and ".join(
            f"{c.metric}"
            + (f" <= {c.max:g}" if c.max is not None else "")
            + (f" >= {c.min:g}" if c.min is not None else "")
            + (f" == {c.equals}" if c.equals is not None else "")
            for c in spec.success
        )
        or "status ok"
    )

    # -- status --------------------------------------------------------------------------
    status = df.groupby("study", sort=False).agg(
        tasks=("task_key", "size"),
        finished=("status", lambda s: int(s.notna().sum())),
        ok=("status", lambda s: int((s == "ok").sum())),
        failed=("status", lambda s: int((s == "failed").sum())),
        successful=("success", "sum"),
        median_wall_time_s=("wall_time_s", "median") if "wall_time_s" in df else ("task_key", "size"),
    )
    status["remaining"] = status["tasks"] - status["finished"]
    status["success_rate"] = status["successful"] / status["finished"].where(status["finished"] > 0)
    report.tables["status"] = status.reset_index()
    sections.append(
        (
            "Status",
            f"<p>{report.finished} of {report.total} tasks finished, {report.failed} failed. "
            f"Success: {html.escape(criteria)}.</p>",
            status.reset_index(),
        )
    )
    if failed_keys:
        fails = (
            df[df["status"] == "failed"]
            .groupby(["study", "error_type"])
            .agg(runs=("task_key", "size"), example=("error_message", "first"))
            .reset_index()
        )
        fails["example"] = fails["example"].str.slice(0, 300)
        report.tables["failures"] = fails
        sections.append(("Failures", "<p>Failed runs by error type (the rows keep message and traceback).</p>", fails))

    # -- robustness ranges ----------------------------------------------------------------
    range_lines = []
    for r in spec.ranges:
        col = f"param.{r.parameter}"
        for study in [r.study] if r.study else list(dict.fromkeys(df["study"])):
            sub = df[(df["study"] == study) & df["status"].notna()]
            if col not in sub or sub[col].isna().all():
                continue
            if not _is_numeric(sub[col]):
                report.highlights.append(f"warning: {study}: range of {r.parameter} skipped (not a number)")
                continue
            per = sub.groupby(col)["success"].agg(["mean", "size"]).reset_index()
            rng = robust_range(per[col], per["mean"], r.nominal)
            if rng is None:
                text = "none"
            else:
                lo, hi, at_lo, at_hi = rng
                text = f"{'<= ' if at_lo else ''}{lo:g} .. {hi:g}{' (grid edge)' if at_hi else ''}"
            range_lines.append(
                {
                    "study": study,
                    "parameter": r.parameter,
                    "nominal": r.nominal,
                    "robust range": text,
                    "values": len(per),
                    "runs": int(per["size"].sum()),
                    "title": r.title,
                }
            )
            report.highlights.append(f"{study}: {r.parameter} robust range {text} ({criteria})")
    if range_lines:
        table = pd.DataFrame(range_lines)
        report.tables["ranges"] = table
        sections.append(
            (
                "Robustness ranges",
                f"<p>Contiguous parameter interval around the nominal value over which "
                f"every finished run succeeds ({html.escape(criteria)}); 'grid edge': "
                "the interval reaches the end of the swept grid.</p>",
                table,
            )
        )

    # -- curves ---------------------------------------------------------------------------
    for i, c in enumerate(spec.curves):
        x, y = f"param.{c.x}", f"metric.{c.y}"
        group = f"param.{c.group}" if c.group else None
        for study in [c.study] if c.study else list(dict.fromkeys(df["study"])):
            sub = df[df["study"] == study]
            if x not in sub or sub[x].isna().all() or y not in sub or (group and sub[group].isna().all()):
                continue
            if not (_is_numeric(sub[x]) and _is_numeric(sub[y])):
                report.highlights.append(f"warning: {study}: curve {c.y} vs {c.x} skipped (not numbers)")
                continue
            stats = curve_stats(sub, x, y, group)
            if stats.empty:
                continue
            fig, ax = plt.subplots(figsize=(7, 4.5))
            groups = list(dict.fromkeys(stats[group])) if group else [None]
            for gv in groups:
                s = stats[stats[group] == gv] if group else stats
                s = s.sort_values(x)
                xs = s[x].astype(float).to_numpy()
                label = f"{c.group} = {gv}" if group else c.y
                (line,) = ax.plot(xs, s["median"], "o-", ms=3, label=label)
                if (s["n"] > 1).any():
                    ax.fill_between(xs, s["p10"], s["p90"], color=line.get_color(), alpha=0.25, lw=0)
                    ax.fill_between(xs, s["min"], s["max"], color=line.get_color(), alpha=0.1, lw=0)
            if c.hline is not None:
                ax.axhline(c.hline, color="r", ls="--", lw=1)
            if c.logy:
                ax.set_yscale("log")
            ax.set_xlabel(c.x)
            ax.set_ylabel(c.y)
            n_max = int(stats["n"].max())
            ax.set_title(
                (c.title or f"{c.y} vs {c.x}")
                + f" [{study}]"
                + (f"\nmedian, 10-90 % and min-max over up to {n_max} runs per point" if n_max > 1 else ""),
                fontsize=9,
            )
            ax.grid(True, alpha=0.4)
            if group or c.hline is not None:
                ax.legend(fontsize=8)
            path = out / f"curve_{i}_{study}.png"
            fig.savefig(path, dpi=110, bbox_inches="tight")
            plt.close(fig)
            report.figures.append(path)
            stats.to_csv(out / f"curve_{i}_{study}.csv", index=False)
            sections.append((f"{c.title or c.y + ' vs ' + c.x} [{study}]", f'<img src="{path.name}">', stats))

    # -- tables ---------------------------------------------------------------------------
    for i, t in enumerate(spec.tables):
        rows_col = f"param.{t.rows}"
        cols_col = f"param.{t.columns}" if t.columns else None
        for study in [t.study] if t.study else list(dict.fromkeys(df["study"])):
            sub = df[(df["study"] == study) & df["status"].notna()]
            if rows_col not in sub or sub[rows_col].isna().all() or (cols_col and sub[cols_col].isna().all()):
                continue
            keys = [rows_col, cols_col] if cols_col else [rows_col]
            if t.value == "success_rate":
                cell = sub.groupby(keys)["success"].mean()
            else:
                col = f"metric.{t.value}"
                if col not in sub:
                    continue
                cell = sub[sub["status"] == "ok"].groupby(keys)[col].apply(lambda s: s.astype(float).mean())
            n = sub.groupby(keys).size()
            if cols_col:
                table = cell.unstack(cols_col)
                table.columns = [f"{t.columns} = {v}" for v in table.columns]
            else:
                table = pd.DataFrame({t.value: cell, "runs": n})
                extra = [f"metric.{m}" for m in spec.columns if f"metric.{m}" in sub]
                for m in extra:
                    table[m.removeprefix("metric.") + " (mean)"] = (
                        sub[sub["status"] == "ok"].groupby(keys)[m].apply(lambda s: s.astype(float).mean())
                    )
            table = table.reset_index().rename(columns={rows_col: t.rows})
            name = f"table_{i}_{study}"
            report.tables[name] = table
            table.to_csv(out / f"{name}.csv", index=False)
            title = (t.title or f"{t.value} by {t.rows}" + (f" x {t.columns}" if t.columns else "")) + f" [{study}]"
            sections.append(
                (
                    title,
                    f"<p>{html.escape(t.value)} over the finished runs of each cell "
                    f"(success: {html.escape(criteria)}).</p>",
                    table,
                )
            )

    # -- per-parameter statistics (everything else) --------------------------------------------
    metric_cols = [c for c in df.columns if c.startswith("metric.")]
    shown = [f"metric.{m}" for m in spec.columns if f"metric.{m}" in df] or metric_cols[:8]
    for study in dict.fromkeys(df["study"]):
        sub = df[(df["study"] == study) & (df["status"] == "ok")]
        for p in _param_columns(df, study):
            if sub.empty or sub[p].nunique() < 2 or sub[p].nunique() > 60:
                continue
            numeric = [m for m in shown if m in sub and pd.api.types.is_numeric_dtype(sub[m].dropna().infer_objects())]
            if not numeric:
                continue
            table = sub.groupby(p)[numeric].agg(lambda s: s.astype(float).mean())
            table.insert(0, "runs", sub.groupby(p).size())
            table = table.reset_index()
            table.columns = [c.removeprefix("param.").removeprefix("metric.") for c in table.columns]
            name = f"mean_by_{p.removeprefix('param.')}_{study}"
            report.tables[name] = table
            table.to_csv(out / f"{name}.csv", index=False)
            sections.append((f"Mean metrics by {p.removeprefix('param.')} [{study}]", "", table))

    report.tables["status"].to_csv(out / "status.csv", index=False)
    _write_html(report, manifest, sections)
    return report


def _write_html(report: Report, manifest: dict, sections) -> None:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>vsdrake sweep {html.escape(manifest['sweep'])}</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1100px} table{border-collapse:collapse;"
        "font-size:12px;margin-bottom:1em} td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        " img{max-width:100%} h2{margin-top:1.5em}</style></head><body>",
        f"<h1>Sweep {html.escape(manifest['sweep'])}</h1>",
        f"<p>scenario {html.escape(str(manifest.get('scenario')))}; code "
        f"{html.escape(str(manifest.get('code_versions')))}; git {html.escape(str(manifest.get('git_describe')))}; "
        f"updated {html.escape(str(manifest.get('updated')))}</p>",
    ]
    for title, intro, table in sections:
        parts.append(f"<h2>{html.escape(title)}</h2>{intro}")
        if table is not None and len(table):
            parts.append(table.to_html(index=False, float_format=_fmt, na_rep="", border=0, escape=True))
    parts.append("</body></html>")
    report.html.write_text("\n".join(parts))
