"""The notebook API: run a registered scenario and get its metrics, series and plots back.

::

    import vsdrake
    r = vsdrake.run("tool-scenario-1", features="rendered")
    r.metrics, r.series, r.plot()

:func:`run` is ``vsdrake run`` as a function: the same registry, option checks and outputs
(``metrics.json``, ``timeseries.csv``, PNG plots (and SVG with ``svg=True``) in ``out``; a temporary directory by
default).
Keyword options are the scenario's ``--set`` fields (``d_q_deg=[...]``, ``camera_mount_error=[...]``, ...)
plus ``features`` and ``duration``; the SISO cases take ``zetas`` and ``method``. ``Result.series`` is the
run's logged series in memory.
"""

from __future__ import annotations

import io
import sys
import tempfile
from contextlib import nullcontext, redirect_stdout
from pathlib import Path

import numpy as np

from vsdrake.cli import check_video, run_scenario
from vsdrake.errors import InvalidArgumentError
from vsdrake.scenarios.base import Result
from vsdrake.scenarios.registry import descriptions, get_scenario

__all__ = ["Result", "run", "list_scenarios", "read_timeseries", "show", "metrics_table"]


def list_scenarios() -> dict[str, str]:
    """Registered scenario name -> one-line description (what ``vsdrake list`` shows)."""
    return descriptions()


def read_timeseries(path) -> dict[str, np.ndarray]:
    """A ``timeseries.csv`` as {column: array}: ``t`` and scalar columns 1-D, vector columns ``name[0]``,
    ``name[1]``, ... joined into one (samples x n) array under ``name``."""
    path = Path(path)
    text = path.read_text()
    header = text.split("\n", 1)[0].strip().split(",")
    has_rows = any(line.strip() for line in text.splitlines()[1:])
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2) if has_rows else np.empty((0, len(header)))
    series: dict[str, np.ndarray] = {}
    vectors: dict[str, list[int]] = {}
    for k, name in enumerate(header):
        if name.endswith("]") and "[" in name:
            vectors.setdefault(name[: name.index("[")], []).append(k)
        else:
            series[name] = data[:, k]
    for name, cols in vectors.items():
        series[name] = data[:, cols]
    return series


def run(
    name: str,
    *,
    out=None,
    meshcat=None,
    zetas=None,
    method: str | None = None,
    quiet: bool = True,
    video=None,
    svg: bool = False,
    plots: bool = True,
    **options,
) -> Result:
    """Run scenario ``name`` (see :func:`list_scenarios`) and return its :class:`Result`.

    ``options`` are the scenario's options (``vsdrake run NAME --set KEY=VALUE``: ``features``, ``duration``,
    the fields of its config); ``zetas`` (a number or a list) and ``method`` are the SISO cases' ``--zeta`` and
    ``--method``. A bad name or value raises a :class:`~vsdrake.errors.VsdrakeError` (``ConfigError`` for names
    and options) that lists the valid ones. ``out`` must be new or empty, so ``Result.plots`` are this run's
    alone. ``quiet`` keeps the printed summary in ``Result.log`` instead of printing it (and the progress of a
    long run silent). ``video``: a ``.mp4`` / ``.avi`` path to film the run from a fixed viewpoint. ``svg``: write every plot
    as SVG too, beside its PNG (``vsdrake run --svg``); ``plots=False`` writes none (``--no-plots``).
    """
    scenario = get_scenario(name)  # an unknown name: ConfigError with the valid names
    if not isinstance(svg, bool):
        raise InvalidArgumentError(f"svg must be True or False (also write SVG plots); got {svg!r}")
    options = {k: v for k, v in options.items() if not (k in ("duration", "features") and v is None)}  # the defaults
    if zetas is not None:
        options["zetas"] = [zetas] if np.ndim(zetas) == 0 else list(zetas)
    if method is not None:
        options["methods"] = [method]
    scenario.configure(options)  # a bad option fails before a directory is made
    if video is not None:
        check_video(video, scenario)  # so does a video the scenario cannot give
    out = Path(tempfile.mkdtemp(prefix=f"vsdrake-{name}-")) if out is None else Path(out)
    if out.is_dir() and any(out.iterdir()):
        raise InvalidArgumentError(
            f"out={str(out)!r} is not empty: its files would mix with this run's; give a new or empty directory "
            "(or out=None for a temporary one)"
        )
    buffer = io.StringIO()
    with redirect_stdout(buffer) if quiet else nullcontext():
        result = run_scenario(
            name,
            out=out,
            meshcat=meshcat,
            options=options,
            progress_stream=None if quiet else sys.stderr,
            video=video,
            svg=svg,
            plots=plots,
        )
    result.log = buffer.getvalue()
    return result


def show(what, *, height: int = 480):
    """Meshcat inline in a notebook: a live ``Meshcat`` as an iframe of its server, or a run's (a
    :class:`Result` or a ``recording.html`` path) static recording, embedded so it replays offline."""
    import html

    from IPython.display import HTML, IFrame

    if hasattr(what, "web_url"):  # a live Meshcat server
        return IFrame(what.web_url(), width="100%", height=height)
    path = Path(what.out) / "recording.html" if isinstance(what, Result) else Path(what)
    if not path.is_file():
        raise InvalidArgumentError(f"{path} does not exist: run with meshcat=... to record the run")
    return HTML(
        f'<iframe srcdoc="{html.escape(path.read_text(), quote=True)}" style="width:100%;height:{height}px;border:0">'
        "</iframe>"
    )


def metrics_table(metrics: dict, keys, claims: dict | None = None):
    """A Markdown table of ``metrics[key]`` for ``keys`` (with the dissertation's ``claims`` beside them), for
    notebooks: numbers to 4 significant digits, nested values shown flat."""
    from IPython.display import Markdown

    def shown(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, dict):
            return ", ".join(f"{k}: {shown(x)}" for k, x in v.items())
        if isinstance(v, (list, tuple)):
            return ", ".join(shown(x) for x in v)
        return str(v)

    claims = claims or {}
    head = "| metric | vsdrake |" + (" dissertation |" if claims else "") + "\n|---|---|" + ("---|" if claims else "")
    rows = [f"| {k} | {shown(metrics.get(k))} |" + (f" {claims.get(k, '')} |" if claims else "") for k in keys]
    return Markdown(head + "\n" + "\n".join(rows))
