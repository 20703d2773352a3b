"""The results page of a run: ``OUT/index.html``, one self-contained page over what the run wrote to ``OUT``.

:func:`write_results_page` writes it (``vsdrake run`` and ``vsdrake.run`` call it once the claims are judged):
the run's name, options and configuration; its claims (metric, op, bound, the measured value, PASS / FAIL and
the dissertation's statement when the metrics carry it) and every metric beside the dissertation's text;
every plot the folder holds (``*.png`` / ``*.svg``, found by globbing, so a renamed plot still shows); the
Meshcat recording (``recording.html``) in an iframe; links to ``metrics.json``, ``timeseries.csv`` and the
other data files. For the headline (metrics with ``rows``) the page is the headline table beside the
claims, each row linked to its own page (written here from the row's folder), and the limits study.

The page works offline from the folder: inline CSS only, no script, no font or stylesheet from elsewhere, and
every ``src`` / ``href`` a relative path inside the folder. Everything that comes from data is HTML-escaped.
"""

from __future__ import annotations

import html
import json
import math
import os
from pathlib import Path
from urllib.parse import quote

from vsdrake.errors import InvalidArgumentError, InvalidTypeError
from vsdrake.plain import to_plain
from vsdrake.scenarios.mimo_metrics import LIMIT_KEYS

__all__ = ["write_results_page", "render_results_page", "PAGE_NAME", "IMAGE_SUFFIXES"]

#: The page's file name inside the run's folder.
PAGE_NAME = "index.html"
#: Plots shown on the page (by suffix).
IMAGE_SUFFIXES = (".png", ".svg")
#: Data files linked from the page (by suffix); ``recording.html`` is embedded instead.
DATA_SUFFIXES = (".json", ".csv", ".md", ".parquet")
RECORDING = "recording.html"
#: A value whose compact JSON is longer than this is folded into a ``<details>`` element.
SHORT = 90
_CLAIM_KEYS = ("claim", "text", "value", "passed")

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 1.5rem auto; max-width: 75rem;
       padding: 0 1rem; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.6rem; margin-bottom: 0.2rem; } h2 { font-size: 1.2rem; margin-top: 2rem;
       border-bottom: 1px solid #ddd; padding-bottom: 0.2rem; }
p.description { color: #444; margin-top: 0; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #d0d0d6; padding: 0.25rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #f2f2f5; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.pass { color: #0a6b2c; font-weight: 600; } .fail { color: #b3121b; font-weight: 600; }
.verdict { display: inline-block; padding: 0.3rem 0.7rem; border-radius: 0.3rem; background: #f2f2f5; }
.verdict.pass { background: #e3f4e8; } .verdict.fail { background: #fbe4e5; }
code, pre { font-family: ui-monospace, "SFMono-Regular", Menlo, Consolas, monospace; font-size: 0.85rem; }
pre { white-space: pre-wrap; max-height: 24rem; overflow: auto; background: #f7f7f9; padding: 0.5rem; }
details summary { cursor: pointer; }
figure { margin: 1rem 0; } figure img { max-width: 100%; height: auto; border: 1px solid #e0e0e4; }
figcaption { font-size: 0.85rem; color: #444; }
iframe.recording { width: 100%; height: 34rem; border: 1px solid #d0d0d6; }
nav a { margin-right: 1rem; } div.scroll { overflow-x: auto; }
"""


def write_results_page(
    out_dir,
    result_or_metrics,
    claims=None,
    *,
    name: str | None = None,
    options: dict | None = None,
    config=None,
    description: str | None = None,
    up: str | None = None,
) -> Path:
    """Write ``out_dir/index.html`` over a run's outputs in ``out_dir`` and return its path.

    Parameters
    ----------
    out_dir : path
        The run's output folder (made if missing; the page's links are relative to it).
    result_or_metrics : Result or dict
        The run's :class:`~vsdrake.scenarios.base.Result` (its name, config, metrics and claims), or its metrics.
    claims : list of dict, optional
        The judged claims ({claim, text, value, passed} and optionally op, bound); default: the Result's.
    name, options, config, description
        The run's name (default: the Result's, the metrics' ``scenario`` or the folder's name), the options it
        was given, its configuration (default: the Result's) and a one-line description.
    up : str, optional
        A relative link to a parent page (a headline row's page links back to the headline's).

    A headline run (metrics with ``rows``) also gets one page per row folder and per limits-study folder.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidArgumentError(f"out_dir {str(out)!r} is a file; give the run's output directory")
    metrics, name, config, claims = _unpack(out, result_or_metrics, claims, name, config)
    if options is not None and not isinstance(options, dict):
        raise InvalidTypeError(f"options must be a dict of option: value or None; got {type(options).__name__}")
    out.mkdir(parents=True, exist_ok=True)
    subpages = _write_headline_subpages(out, metrics) if _is_headline(metrics) else {}
    text = render_results_page(
        out,
        metrics,
        claims,
        name=name,
        options=options,
        config=config,
        description=description,
        up=up,
        subpages=subpages,
    )
    path = out / PAGE_NAME
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def render_results_page(
    out_dir,
    metrics: dict,
    claims: list,
    *,
    name: str,
    options: dict | None = None,
    config=None,
    description: str | None = None,
    up: str | None = None,
    subpages: dict | None = None,
) -> str:
    """The page's HTML for the run whose outputs are in ``out_dir`` (reads only the folder's file names).

    ``subpages``: {row label or folder: relative link} of pages written for a headline's rows (see
    :func:`write_results_page`).
    """
    out = Path(out_dir)
    headline = _is_headline(metrics)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_esc(name)}: vsdrake results</title>",
        f"<style>{_CSS}</style>",
        "</head>",
        "<body>",
    ]
    nav = [f'<a href="{_href(up)}">up</a>'] if up else []
    nav += [f'<a href="{_href(f)}">{_esc(f)}</a>' for f in ("metrics.json", "timeseries.csv") if (out / f).is_file()]
    if (out / RECORDING).is_file():
        nav.append(f'<a href="{_href(RECORDING)}">recording</a>')
    if nav:
        parts.append(f"<nav>{''.join(nav)}</nav>")
    parts.append(f"<h1>{_esc(name)}</h1>")
    if description:
        parts.append(f'<p class="description">{_esc(description)}</p>')
    parts.append(_verdict(claims))
    # what a reader looks for first: the verdicts, the animation and the plots; then every number and option
    if headline:
        parts += _headline_sections(out, metrics, subpages or {})
    else:
        parts += _claims_section(metrics, claims)
    parts += _recording_section(out)
    parts += _plots_section(out, name, recursive=not headline)
    parts += _headline_summary(metrics) if headline else _metrics_section(metrics, claims)
    parts += _run_section(options, config)
    parts += _files_section(out, recursive=not headline)
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


# -- inputs ---------------------------------------------------------------------------------------------------
def _unpack(out: Path, result_or_metrics, claims, name, config):
    """(metrics, name, config, claims) of a Result or a metrics dict, checked."""
    if isinstance(result_or_metrics, dict):
        metrics = result_or_metrics
    elif hasattr(result_or_metrics, "metrics") and isinstance(getattr(result_or_metrics, "metrics"), dict):
        metrics = result_or_metrics.metrics
        name = name if name is not None else result_or_metrics.name
        config = config if config is not None else getattr(result_or_metrics, "config", None)
        claims = claims if claims is not None else getattr(result_or_metrics, "claims", None)
    else:
        raise InvalidTypeError(
            f"result_or_metrics must be a vsdrake Result or a metrics dict; got {type(result_or_metrics).__name__}"
        )
    if name is None:
        name = metrics.get("scenario") if isinstance(metrics.get("scenario"), str) else (out.name or "run")
    if not isinstance(name, str) or not name:
        raise InvalidTypeError(f"name must be a non-empty string; got {name!r}")
    claims = [] if claims is None else claims
    if not isinstance(claims, (list, tuple)):
        raise InvalidTypeError(
            f"claims must be a list of judged claims (dicts with {list(_CLAIM_KEYS)}); got {claims!r}"
        )
    for i, c in enumerate(claims):
        if not isinstance(c, dict) or not set(_CLAIM_KEYS) <= set(c):
            raise InvalidArgumentError(
                f"claims[{i}] must be a dict with keys {list(_CLAIM_KEYS)} (and optionally op, bound); got {c!r}"
            )
    return metrics, name, config, list(claims)


def _is_headline(metrics: dict) -> bool:
    rows = metrics.get("rows")
    return isinstance(rows, list) and all(isinstance(r, dict) and "label" in r for r in rows)


def _read_json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _inside(out: Path, path) -> str | None:
    """``path`` relative to ``out`` (posix) if it lies inside it, else None."""
    try:
        rel = Path(os.path.relpath(Path(path).resolve(), out.resolve()))
    except ValueError:  # another drive
        return None
    return None if rel.parts[:1] == ("..",) or rel.is_absolute() else rel.as_posix()


# -- formatting -----------------------------------------------------------------------------------------------
def _esc(value) -> str:
    return html.escape(str(value), quote=True)


def _href(rel) -> str:
    """A relative link, percent-encoded and escaped (never an absolute URL)."""
    rel = str(rel)
    if "://" in rel or rel.startswith(("/", "\\")):
        raise InvalidArgumentError(f"links on a results page are relative paths inside the folder; got {rel!r}")
    return _esc(quote(rel, safe="/"))


def _shown(value) -> str:
    """A short plain-text form of a value (floats to 4 significant digits; None: '-')."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}" if math.isfinite(value) else str(value)
    if isinstance(value, (int, str)):
        return str(value)
    return json.dumps(to_plain(value, json=True), default=str, separators=(", ", ": "))


def _cell(value) -> str:
    """A table cell's inner HTML: the value, or a folded ``<details>`` with its JSON when it is long."""
    text = _shown(value)
    num = isinstance(value, (int, float)) and not isinstance(value, bool)
    if len(text) <= SHORT:
        return f'<td class="num">{_esc(text)}</td>' if num else f"<td>{_esc(text)}</td>"
    full = json.dumps(to_plain(value, json=True), default=str, indent=1) if not isinstance(value, str) else value
    return f"<td><details><summary>{_esc(text[:SHORT])}&hellip;</summary><pre>{_esc(full)}</pre></details></td>"


def _verdict_cell(passed) -> str:
    if passed is None:
        return "<td>-</td>"
    return '<td class="pass">PASS</td>' if passed else '<td class="fail">FAIL</td>'


def _verdict(claims) -> str:
    if not claims:
        return '<p class="verdict">No claim of the dissertation is recorded for this run\'s options.</p>'
    n_pass = sum(bool(c["passed"]) for c in claims)
    cls = "pass" if n_pass == len(claims) else "fail"
    return f'<p class="verdict {cls}">{n_pass} of {len(claims)} claims pass</p>'


def _dissertation(metrics: dict) -> dict:
    """The dissertation's statements per metric (``dissertation_claims``), if the metrics carry them."""
    d = metrics.get("dissertation_claims")
    return {str(k): v for k, v in d.items()} if isinstance(d, dict) else {}


def _claim_text(c: dict) -> str:
    """A claim's text, marked as vsdrake's own goal when the dissertation does not state it."""
    if c.get("source", "dissertation") == "goal":
        return f"{_esc(c['text'])} <em>(vsdrake's goal, not the dissertation's)</em>"
    return f"{_esc(c['text'])} <em>(the dissertation)</em>"


def _reconstruction_note(metrics: dict) -> list[str]:
    if not metrics.get("reconstruction"):
        return []
    return [
        f'<p class="verdict fail">Reconstruction: this result was made to match the text where the text does not '
        f"determine it. {_esc(metrics.get('reconstruction_reason') or '')} (docs/errata.md)</p>"
    ]


def _table(head: list[str], rows: list[str]) -> str:
    th = "".join(f"<th>{_esc(h)}</th>" for h in head)
    body = "\n".join(rows)
    return f'<div class="scroll"><table><thead><tr>{th}</tr></thead><tbody>\n{body}\n</tbody></table></div>'


# -- sections -------------------------------------------------------------------------------------------------
def _claims_section(metrics: dict, claims: list) -> list[str]:
    parts = ['<h2 id="claims">Claims</h2>', *_reconstruction_note(metrics)]
    said = metrics.get("dissertation_claim")
    if isinstance(said, str) and said:
        parts.append(f"<p>The dissertation: {_esc(said)}</p>")
    if not claims:
        parts.append(
            "<p>No claim applies to this run: the catalog's claims are stated for the scenario's default run "
            "(or for the options in their <code>when</code>).</p>"
        )
        return parts
    text = _dissertation(metrics)
    rows = []
    for c in claims:
        metric = str(c["claim"])
        rows.append(
            "<tr>"
            + _verdict_cell(c["passed"])
            + f"<td><code>{_esc(metric)}</code></td>"
            + f"<td>{_esc(c.get('op', '-'))}</td>"
            + _cell(c.get("bound"))
            + _cell(c["value"])
            + f"<td>{_claim_text(c)}</td>"
            + f"<td>{_esc(text.get(metric, ''))}</td>"
            + "</tr>"
        )
    parts.append(_table(["verdict", "metric", "op", "bound", "measured", "claim (source)", "the dissertation"], rows))
    return parts


def _metrics_section(metrics: dict, claims: list) -> list[str]:
    text = _dissertation(metrics)
    by_metric: dict[str, list] = {}
    for c in claims:
        by_metric.setdefault(str(c["claim"]), []).append(c)
    rows = []
    for key in sorted(metrics, key=str):
        if key == "dissertation_claims":
            continue
        judged = by_metric.get(str(key), [])
        verdict = (
            "<td>"
            + "<br>".join(
                f'<span class="{"pass" if c["passed"] else "fail"}">{"PASS" if c["passed"] else "FAIL"}</span> '
                + _esc(f"{c.get('op', '')} {_shown(c.get('bound'))}".strip())
                for c in judged
            )
            + "</td>"
        )
        rows.append(
            f"<tr><td><code>{_esc(key)}</code></td>"
            + _cell(metrics[key])
            + f"<td>{_esc(text.get(str(key), ''))}</td>"
            + verdict
            + "</tr>"
        )
    return ['<h2 id="metrics">Metrics</h2>', _table(["metric", "value", "the dissertation", "claim"], rows)]


def _run_section(options, config) -> list[str]:
    parts = ['<h2 id="run">Options and configuration</h2>']
    if options:
        rows = [f"<tr><td><code>{_esc(k)}</code></td>{_cell(to_plain(v))}</tr>" for k, v in sorted(options.items())]
        parts += ["<p>Options given (besides the catalog's defaults):</p>", _table(["option", "value"], rows)]
    else:
        parts.append("<p>Options given: none (the catalog's defaults).</p>")
    plain = to_plain(config, json=True) if config is not None else None
    if isinstance(plain, dict):
        rows = [f"<tr><td><code>{_esc(k)}</code></td>{_cell(v)}</tr>" for k, v in plain.items()]
        parts += ["<p>The validated configuration:</p>", _table(["field", "value"], rows)]
    elif plain is not None:
        parts.append(f"<p>The configuration: <code>{_esc(_shown(plain))}</code></p>")
    return parts


def _recording_section(out: Path) -> list[str]:
    if not (out / RECORDING).is_file():
        return []
    src = _href(RECORDING)
    return [
        '<h2 id="recording">Meshcat recording</h2>',
        f'<p>Both robots as simulated (Meshcat: Animations &gt; play, drag to orbit). <a href="{src}">Open the '
        "recording on its own</a>.</p>",
        f'<iframe class="recording" src="{src}" title="Meshcat recording of the run"></iframe>',
    ]


def _images(out: Path, recursive: bool) -> list[str]:
    found = set()
    for suffix in IMAGE_SUFFIXES:
        found.update(out.rglob(f"*{suffix}") if recursive else out.glob(f"*{suffix}"))
    return sorted(p.relative_to(out).as_posix() for p in found if p.is_file())


def _caption(rel: str) -> str:
    stem = Path(rel)
    folder = f"{stem.parent.as_posix()}: " if stem.parent.as_posix() != "." else ""
    return folder + stem.stem.replace("_", " ").replace("-", " ")


def _plots_section(out: Path, name: str, recursive: bool) -> list[str]:
    images = _images(out, recursive)
    if not images:
        return []
    parts = ['<h2 id="plots">Plots</h2>']
    for rel in images:
        caption = _caption(rel)
        parts.append(
            f'<figure><img src="{_href(rel)}" alt="{_esc(f"{name}: {caption}")}" loading="eager">'
            f'<figcaption>{_esc(caption)} (<a href="{_href(rel)}">{_esc(rel)}</a>)</figcaption></figure>'
        )
    return parts


def _files_section(out: Path, recursive: bool) -> list[str]:
    files = sorted(
        p.relative_to(out).as_posix()
        for p in (out.rglob("*") if recursive else out.glob("*"))
        if p.is_file() and p.suffix in DATA_SUFFIXES
    )
    if not files:
        return []
    items = "".join(f'<li><a href="{_href(f)}">{_esc(f)}</a></li>' for f in files)
    return ['<h2 id="files">Files</h2>', f"<ul>{items}</ul>"]


# -- the headline ---------------------------------------------------------------------------------------------
def _row_claims(row: dict) -> list[dict]:
    """A headline row's checks as judged claims."""
    return [
        {
            "claim": metric,
            "text": c.get("claim", ""),
            "value": c.get("value"),
            "passed": bool(c.get("agrees")),
            **{k: c[k] for k in ("op", "bound", "source") if k in c},
        }
        for metric, c in (row.get("checks") or {}).items()
        if isinstance(c, dict)
    ]


def _write_headline_subpages(out: Path, metrics: dict) -> dict:
    """One page per headline row folder and per limits-study folder; {label or folder: relative link}."""
    links = {}
    for row in metrics["rows"]:
        rel = _inside(out, row["out"]) if isinstance(row.get("out"), str) else None
        if rel is None or rel == "." or not (out / rel / "metrics.json").is_file():
            continue
        sub_metrics = _read_json(out / rel / "metrics.json")
        if not isinstance(sub_metrics, dict):
            continue
        up = "/".join([".."] * len(Path(rel).parts)) + "/" + PAGE_NAME
        write_results_page(out / rel, sub_metrics, _row_claims(row), name=str(row["label"]), up=up)
        links[str(row["label"])] = f"{rel}/{PAGE_NAME}"
    limits = out / "limits"
    for sub in sorted(limits.glob("*/metrics.json")) if limits.is_dir() else []:
        sub_metrics = _read_json(sub)
        if isinstance(sub_metrics, dict):
            rel = sub.parent.relative_to(out).as_posix()
            write_results_page(
                sub.parent, sub_metrics, [], name=f"limits study: {sub.parent.name}", up=f"../../{PAGE_NAME}"
            )
            links[rel] = f"{rel}/{PAGE_NAME}"
    return links


def _headline_sections(out: Path, metrics: dict, links: dict) -> list[str]:
    parts = ['<h2 id="claims">Scenarios beside the dissertation\'s claims</h2>']
    rows = []
    for row in metrics["rows"]:
        label = str(row["label"])
        link = links.get(label)
        shown = f'<a href="{_href(link)}">{_esc(label)}</a>' if link else _esc(label)
        if row.get("error"):
            rows.append(
                f'<tr><td>{shown}</td><td>(failed)</td><td colspan="5">{_esc(row["error"])}</td>'
                '<td class="fail">FAIL</td></tr>'
            )
            continue
        sub = _read_json(out / link.rsplit("/", 1)[0] / "metrics.json") if link else None
        said = _dissertation(sub) if isinstance(sub, dict) else {}
        for c in _row_claims(row):
            rows.append(
                f"<tr><td>{shown}</td><td><code>{_esc(c['claim'])}</code></td>"
                + _cell(c["value"])
                + f"<td>{_esc(c.get('op', '-'))}</td>"
                + _cell(c.get("bound"))
                + f"<td>{_claim_text(c)}</td><td>{_esc(said.get(c['claim'], ''))}</td>"
                + _verdict_cell(c["passed"])
                + "</tr>"
            )
        flags = ", ".join(str(f) for f in row.get("flags") or []) or "-"
        rows.append(f'<tr><td>{shown}</td><td>flags</td><td colspan="6">{_esc(flags)}</td></tr>')
        if row.get("reconstruction"):
            rows.append(
                f'<tr><td>{shown}</td><td>reconstruction: true</td><td colspan="6">'
                f"{_esc(row.get('reconstruction_reason') or '')}</td></tr>"
            )
    parts.append(
        _table(["scenario", "metric", "vsdrake", "op", "bound", "claim (source)", "the dissertation", "verdict"], rows)
    )
    parts.append(
        "<p>Disagreements are explained in docs/errata.md; <code>exceeds_joint_speed_limits</code>: faster than "
        "ABB's IRB 4600 axis speeds.</p>"
    )
    study = metrics.get("limits_study") or []
    if study:
        keys = [k for k in LIMIT_KEYS if k != "limits"]
        body = []
        for r in study:
            if r.get("error"):
                body.append(
                    f"<tr><td>{_esc(r.get('label', ''))}</td><td>{_esc(r.get('limits', ''))}</td>"
                    f'<td colspan="{len(keys)}">failed: {_esc(r["error"])}</td></tr>'
                )
                continue
            body.append(
                f"<tr><td>{_esc(r.get('label', ''))}</td><td>{_esc(r.get('limits', ''))}</td>"
                + "".join(_cell(r.get(k)) for k in keys)
                + "</tr>"
            )
        parts += [
            '<h2 id="limits">With real limits (docs/limits.md)</h2>',
            _table(["scenario", "limits", *keys], body),
        ]
        pages = sorted(k for k in links if k.startswith("limits/"))
        if pages:
            items = "".join(f'<li><a href="{_href(links[k])}">{_esc(k.split("/", 1)[1])}</a></li>' for k in pages)
            parts.append(f"<p>The limits study's runs:</p><ul>{items}</ul>")
    return parts


def _headline_summary(metrics: dict) -> list[str]:
    other = {k: v for k, v in metrics.items() if k not in ("rows", "limits_study")}
    rows = [f"<tr><td><code>{_esc(k)}</code></td>{_cell(v)}</tr>" for k, v in sorted(other.items())]
    return ['<h2 id="metrics">Summary</h2>', _table(["key", "value"], rows)]
