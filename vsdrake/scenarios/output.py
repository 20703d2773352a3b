"""What every ``vsdrake run`` writes to ``--out``: metrics.json, time series (CSV and its schema) and plots.

Every file is written to a temporary name beside it and renamed into place, so a failed write leaves neither
a half-written file nor a ``*.tmp``. ``timeseries.csv`` has a sidecar ``timeseries.schema.json``: each
column's unit and meaning (:data:`SERIES_UNITS`). :func:`prepare_out` checks ``--out`` before a run
simulates anything, and :func:`record_outputs` lists what the run wrote in ``outputs.json`` (what the
summary prints, and what a later run of the same scenario into the same folder removes first).

Plots are written as PNG, and also as SVG (or PDF) inside ``with plot_formats(("png", "svg")):``
(``vsdrake run --svg``, ``vsdrake.run(..., svg=True)``).
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from vsdrake.errors import InvalidArgumentError
from vsdrake.plain import to_plain

__all__ = [
    "OUTPUTS",
    "PLOT_DPI",
    "PLOT_FORMATS",
    "SERIES_UNITS",
    "current_plot_formats",
    "json_safe",
    "no_plots",
    "plot_formats",
    "prepare_out",
    "record_outputs",
    "save_figure",
    "save_figures",
    "save_recording",
    "snapshot",
    "timeseries_schema",
    "write_metrics",
    "write_timeseries",
]

#: The formats a plot can be written in; PNG is always one of them (``Result.plots`` lists the PNGs).
PLOT_FORMATS = ("png", "svg", "pdf")
#: Resolution of the PNG plots (dots per inch).
PLOT_DPI = 150
_PLOTS_OFF: contextvars.ContextVar[bool] = contextvars.ContextVar("vsdrake_no_plots", default=False)
_FORMATS: contextvars.ContextVar[tuple[str, ...]] = contextvars.ContextVar("vsdrake_plot_formats", default=("png",))


def json_safe(value):
    """``value`` for ``json.dumps``: :func:`vsdrake.plain.to_plain` with NaN -> null and +-inf -> "inf" / "-inf"."""
    return to_plain(value, json=True)


@contextlib.contextmanager
def _replacing(path: Path):
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on failure it is removed (a
    failed write leaves neither a half-written file nor a ``*.tmp``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _atomic_write(path: Path, text: str) -> None:
    with _replacing(path) as tmp:
        tmp.write_text(text)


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
    with _replacing(path) as tmp:
        np.savetxt(tmp, np.hstack(data), delimiter=",", header=",".join(header), comments="", fmt="%.10g")
    _atomic_write(path.with_suffix(".schema.json"), json.dumps(timeseries_schema(header), indent=1) + "\n")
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


@contextlib.contextmanager
def no_plots():
    """Within the block, :func:`save_figure` writes nothing (``vsdrake run --no-plots``: a batch of runs whose
    metrics and series are wanted, not their figures; each figure costs about 0.6 s to lay out and write)."""
    token = _PLOTS_OFF.set(True)
    try:
        yield
    finally:
        _PLOTS_OFF.reset(token)


def save_figure(out, fig, name: str, formats=None) -> Path | None:
    """Save a matplotlib figure in ``out`` as ``name`` (PNG at :data:`PLOT_DPI`) and in the other ``formats``
    (default: :func:`current_plot_formats`) beside it; close it; return the PNG's path (None inside
    :func:`no_plots`)."""
    import matplotlib.pyplot as plt

    if _PLOTS_OFF.get():
        plt.close(fig)
        return None
    fmts = current_plot_formats() if formats is None else _checked_formats(formats)
    path = Path(out) / name
    if path.suffix.lower() != ".png":
        raise InvalidArgumentError(
            f"a plot's name ends in .png (the other formats are written beside it); got {name!r}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        for fmt in fmts:
            with _replacing(path.with_suffix(f".{fmt}")) as tmp:
                # constrained layout (every plot function's Figure) already fits the labels: no second "tight" draw
                fig.savefig(tmp, dpi=PLOT_DPI, format=fmt)
    finally:
        plt.close(fig)
    return path


def save_figures(out, figures: dict, formats=None) -> list[Path]:
    """Save every ``{name: figure}`` with :func:`save_figure`; return the PNG paths in order."""
    return [save_figure(out, fig, name, formats) for name, fig in figures.items()]


# -- the time series' units ---------------------------------------------------------------------------------
#: Series name (the column's name without ``[i]`` and without a SISO run's ``method/zeta=.../`` prefix) ->
#: (unit, meaning). A robot's ``.state`` is positions then velocities: its unit is per element (see
#: :func:`timeseries_schema`).
SERIES_UNITS: dict[str, tuple[str, str]] = {
    "t": ("s", "simulated time"),
    "q": ("rad", "joint angles of both arms (inner-loop step)"),
    "q_T_inner": ("rad", "the inner loops' joint references"),
    "actuation": ("N m", "joint torques applied to the plant"),
    "electrical_power": ("W", "motor electrical power per joint (eq. 3.108)"),
    "voltage": ("V", "motor terminal voltage per joint"),
    "current": ("A", "motor current per joint"),
    "peak_voltage": ("V", "the drives' largest armature |V| so far per joint, L di/dt included (eq. 3.100)"),
    "tool_robot.q_ref": ("rad", "the tool robot's joint reference (feedforward plus feedback)"),
    "camera_robot.q_ref": ("rad", "the camera robot's joint reference (feedforward plus feedback)"),
    "q_feedback": ("rad", "the outer (Youla) controller's joint correction"),
    "q_estimate": ("rad", "the joints estimated from the image features (h-bar / phi)"),
    "q_reference": ("rad", "the drive-limited joint reference"),
    "reference_correction": ("rad", "the conditioning signal (v_applied - v) / D_in of the anti-windup"),
    "governor_deviation": ("rad", "the reference governor's deviation from the step reference"),
    "saturated": ("1", "1 where a drive limit binds"),
    "image_features": ("px", "measured image features (u_l, u_r, v per marker)"),
    "desired_features": ("px", "desired image features"),
    "image_feature": ("px", "the measured image feature"),
    "reference_rms_px": ("px", "rms residual of the reference markers' pose fit"),
    "reference_frames": ("frames", "frames averaged for the reference pose"),
    "sigma_min": ("1", "smallest singular value of the feature Jacobian, normalised by sigma_1"),
    "damping": ("1", "the DLS damping lambda of eq. 6.34 (normalised scale)"),
    "singularity_measure": ("1", "the sigma eq. 6.34 is evaluated at (the arm's singularity measure)"),
    "features_lost": ("1", "1 while the features are lost"),
    "features_valid": ("1", "1 where the features are valid"),
    "active_source": ("index", "the bumpless switch's active source (section 2.x: 0 model, 1 measured)"),
    "view_margin": ("px", "distance of the nearest marker to the image border (negative: out of view)"),
    "y_deg": ("deg", "the SISO output angle"),
    "X_VI_m": ("m", "the SISO tool position"),
}
_STATE_UNITS = ("rad", "rad/s")


def timeseries_schema(header: list[str]) -> dict:
    """{"columns": [{name, unit, description}]} for a ``timeseries.csv`` header (unknown series: unit "")."""
    columns = []
    for column in header:
        base = column.rsplit("/", 1)[-1]
        index = None
        m = re.fullmatch(r"(.*)\[(\d+)\]", base)
        if m:
            base, index = m.group(1), int(m.group(2))
        if base.endswith(".state"):
            n = sum(1 for c in header if c.startswith(column[: column.rindex("[")] + "["))
            unit = _STATE_UNITS[int(index is not None and index >= n // 2)]
            meaning = f"{base[: -len('.state')]} joint {'velocities' if unit == 'rad/s' else 'angles'}"
        else:
            unit, meaning = SERIES_UNITS.get(base, ("", "undocumented"))
        columns.append({"name": column, "unit": unit, "description": meaning})
    return {"columns": columns}


# -- the output folder ----------------------------------------------------------------------------------------
#: The list of files a run wrote (relative to ``--out``), with the scenario's name.
OUTPUTS = "outputs.json"


def _previous_run(out: Path) -> tuple[str | None, list[str]]:
    """(scenario, files) of the run recorded in ``out`` (None: no vsdrake run there)."""
    listed = out / OUTPUTS
    if listed.is_file():
        try:
            data = json.loads(listed.read_text())
            return str(data["scenario"]), [str(f) for f in data.get("files", [])]
        except (ValueError, KeyError, TypeError):
            raise InvalidArgumentError(
                f"--out {out}: {OUTPUTS} is damaged; remove the folder or give another --out"
            ) from None
    metrics = out / "metrics.json"
    if metrics.is_file():  # a run of an older vsdrake: no list of its files
        try:
            scenario = json.loads(metrics.read_text()).get("scenario")
        except (ValueError, AttributeError):
            scenario = None
        return (scenario if isinstance(scenario, str) else None), []  # unnamed: cannot tell, so not refused
    return None, []


def prepare_out(out, scenario: str, stream=None) -> Path:
    """Make ``out`` ready for a run of ``scenario`` before it simulates anything.

    Refuses (InvalidArgumentError) a path that is a file or cannot be written, and a folder that holds
    another scenario's run; removes the files a previous run of the same scenario wrote there (they would
    mix with this run's) and says so on ``stream``. Files vsdrake did not write are left alone.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InvalidArgumentError(f"--out {out} is a file; give a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".vsdrake-write-check-"):
            pass
    except OSError as e:
        raise InvalidArgumentError(
            f"--out {out} cannot be written ({e.strerror or e}); give a writable directory"
        ) from None
    previous, files = _previous_run(out)
    if previous is not None and previous != scenario:
        raise InvalidArgumentError(
            f"--out {out} holds a run of {previous}, not {scenario}; give another directory (or remove that one)"
        )
    removed = 0
    for name in files:
        path = (out / name).resolve()
        if out.resolve() in path.parents and path.is_file():
            path.unlink()
            removed += 1
    if removed and stream is not None:
        print(f"removed {removed} file(s) of the previous {scenario} run in {out}", file=stream)
    return out


def snapshot(out) -> dict:
    """{relative path: (mtime_ns, size)} of the files in ``out`` (what was there before a run)."""
    out = Path(out)
    return {
        p.relative_to(out).as_posix(): (p.stat().st_mtime_ns, p.stat().st_size) for p in out.rglob("*") if p.is_file()
    }


def record_outputs(out, scenario: str, before: dict) -> list[Path]:
    """List the files the run wrote in ``out`` (new or changed since the :func:`snapshot` ``before``) in
    ``outputs.json``; return them."""
    out = Path(out)
    now = snapshot(out)
    relative = sorted(name for name, stat in now.items() if before.get(name) != stat and name != OUTPUTS)
    _atomic_write(out / OUTPUTS, json.dumps({"scenario": scenario, "files": relative}, indent=1) + "\n")
    return [out / name for name in relative]
