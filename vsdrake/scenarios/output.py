"""What every ``vsdrake run`` writes to ``--out``: metrics.json, time series (CSV) and plots.

Plots are written as PNG, and also as SVG (or PDF) inside ``with plot_formats(("png", "svg")):``
(``vsdrake run --svg``, ``vsdrake.run(..., svg=True)``).
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
from pathlib import Path

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.plain import to_plain

__all__ = [
    "write_metrics",
    "write_timeseries",
    "save_figure",
    "save_figures",
    "save_recording",
    "json_safe",
    "plot_formats",
    "current_plot_formats",
    "PLOT_FORMATS",
    "PLOT_DPI",
]

#: The formats a plot can be written in; PNG is always one of them (``Result.plots`` lists the PNGs).
PLOT_FORMATS = ("png", "svg", "pdf")
#: Resolution of the PNG plots (dots per inch).
PLOT_DPI = 150
_FORMATS: contextvars.ContextVar[tuple[str, ...]] = contextvars.ContextVar("vsdrake_plot_formats", default=("png",))


def json_safe(value):
    """``value`` for ``json.dumps``: :func:`vsdrake.plain.to_plain` with NaN -> null and +-inf -> "inf" / "-inf"."""
    return to_plain(value, json=True)


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_metrics(out, metrics: dict, name: str = "metrics.json") -> Path:
    """Write ``metrics`` as JSON (atomically) to ``out/name``."""
    path = Path(out) / name
    _atomic_write(path, json.dumps(json_safe(metrics), indent=2, sort_keys=True) + "\n")
    return path


def write_timeseries(out, t, columns: dict, name: str = "timeseries.csv") -> Path:
    """Write a CSV with a ``t`` column and one column per entry of ``columns`` (1-D or 2-D arrays)."""
    t = np.asarray(t, float)
    header, data = ["t"], [t[:, None]]
    for key, arr in columns.items():
        a = np.asarray(arr, float)
        if a.ndim == 1:
            a = a[:, None]
        if a.shape[0] != t.shape[0]:
            raise InvalidArgumentError(f"column {key!r} has {a.shape[0]} rows, t has {t.shape[0]}")
        header += [key] if a.shape[1] == 1 else [f"{key}[{i}]" for i in range(a.shape[1])]
        data.append(a)
    path = Path(out) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    np.savetxt(tmp, np.hstack(data), delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    os.replace(tmp, path)
    return path


def save_recording(path, meshcat) -> Path:
    """Write ``meshcat``'s published recording as a static HTML page at ``path`` (a file, or a directory:
    ``path/recording.html``)."""
    path = Path(path)
    if path.suffix != ".html":
        path = path / "recording.html"
    _atomic_write(path, meshcat.StaticHtml())
    return path


def _checked_formats(formats) -> tuple[str, ...]:
    if isinstance(formats, str):
        formats = (formats,)
    try:
        fmts = tuple(dict.fromkeys(str(f).lower().lstrip(".") for f in formats))
    except TypeError:
        fmts = ()
    if "png" not in fmts or not set(fmts) <= set(PLOT_FORMATS):
        raise InvalidArgumentError(
            f"plot formats must include 'png' and be among {list(PLOT_FORMATS)}, e.g. ('png', 'svg'); got {formats!r}"
        )
    return fmts


def current_plot_formats() -> tuple[str, ...]:
    """The formats :func:`save_figure` writes now (``("png",)`` unless inside :func:`plot_formats`)."""
    return _FORMATS.get()


@contextlib.contextmanager
def plot_formats(formats=("png", "svg")):
    """Within the block, :func:`save_figure` writes every plot in each of ``formats`` (e.g. ``("png", "svg")``;
    PNG is required, the valid ones are :data:`PLOT_FORMATS`)."""
    token = _FORMATS.set(_checked_formats(formats))
    try:
        yield _FORMATS.get()
    finally:
        _FORMATS.reset(token)


def save_figure(out, fig, name: str, formats=None) -> Path:
    """Save a matplotlib figure in ``out`` as ``name`` (PNG at :data:`PLOT_DPI`) and in the other ``formats``
    (default: :func:`current_plot_formats`) beside it; close it; return the PNG's path."""
    import matplotlib.pyplot as plt

    fmts = current_plot_formats() if formats is None else _checked_formats(formats)
    path = Path(out) / name
    if path.suffix.lower() != ".png":
        raise InvalidArgumentError(
            f"a plot's name ends in .png (the other formats are written beside it); got {name!r}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    for fmt in fmts:
        fig.savefig(path.with_suffix(f".{fmt}"), dpi=PLOT_DPI, bbox_inches="tight", format=fmt)
    plt.close(fig)
    return path


def save_figures(out, figures: dict, formats=None) -> list[Path]:
    """Save every ``{name: figure}`` with :func:`save_figure`; return the PNG paths in order."""
    return [save_figure(out, fig, name, formats) for name, fig in figures.items()]
