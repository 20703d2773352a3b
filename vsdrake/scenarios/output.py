"""What every ``vsdrake run`` writes to ``--out``: metrics.json, time series (CSV) and plots."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.plain import to_plain

__all__ = ["write_metrics", "write_timeseries", "save_figure", "save_recording", "json_safe"]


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


def save_figure(out, fig, name: str) -> Path:
    """Save a matplotlib figure as PNG in ``out`` and close it."""
    import matplotlib.pyplot as plt

    path = Path(out) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
