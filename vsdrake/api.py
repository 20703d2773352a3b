"""The notebook API: run a registered scenario and get its metrics, series and plots back.

::

    import vsdrake
    r = vsdrake.run("tool-scenario-1", features="rendered")
    r.metrics, r.series, r.plot()

:func:`run` is ``vsdrake run`` as a function: the same registry, option checks and outputs
(``metrics.json``, ``timeseries.csv``, PNG plots in ``out``; a temporary directory by default).
Keyword options are the scenario's ``--set`` fields (``d_q_deg=[...]``, ``camera_mount_error=[...]``, ...)
plus the command's own options (``features``, ``duration``, ``zetas``, ``method``).
"""

from __future__ import annotations

import io
import tempfile
from contextlib import nullcontext, redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsdrake.cli import run_scenario
from vsdrake.errors import InvalidArgumentError
from vsdrake.scenarios.registry import get_scenario
from vsdrake.scenarios.registry import scenarios as registered_scenarios

__all__ = ["Result", "run", "list_scenarios", "read_timeseries"]


def list_scenarios() -> dict[str, str]:
    """Registered scenario name -> one-line description (what ``vsdrake list`` shows)."""
    return {name: entry.description for name, entry in registered_scenarios().items()}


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


@dataclass
class Result:
    """One run: its ``metrics`` (``metrics.json``), ``series`` and the directory ``out`` holding both.

    ``series``: {column: array} of the run's ``timeseries.csv``; a run with sub-runs (``full-sequence``'s
    stages, ...) has one entry per sub-directory instead, e.g. ``series["stage3_tool"]["t"]``.
    ``claims``: the dissertation / issue claims recorded for this run ({claim, text, value, passed}; none for
    options no claim is stated for); ``claims_passed``: all of them held (None: no claim).
    """

    name: str
    metrics: dict = field(repr=False)
    out: Path
    series: dict = field(repr=False)
    claims: list = field(default_factory=list, repr=False)
    claims_passed: bool | None = None
    log: str = field(default="", repr=False)

    @property
    def plots(self) -> list[Path]:
        """The PNG plots the run wrote (sorted)."""
        return sorted(self.out.rglob("*.png"))

    def plot(self, *, width: float = 12.0):
        """A matplotlib figure of the run's plots (one panel per PNG, as written to ``out``)."""
        import matplotlib.image as mpimg
        import matplotlib.pyplot as plt

        paths = self.plots
        if not paths:
            raise InvalidArgumentError(f"{self.name} wrote no plots in {self.out}")
        images = [mpimg.imread(p) for p in paths]
        heights = [width * im.shape[0] / im.shape[1] for im in images]
        fig, axs = plt.subplots(len(images), 1, figsize=(width, sum(heights)), squeeze=False)
        for ax, im, p in zip(axs[:, 0], images, paths):
            ax.imshow(im)
            ax.set_title(p.relative_to(self.out).as_posix(), fontsize=8)
            ax.axis("off")
        fig.tight_layout()
        return fig


def _series(out: Path) -> dict:
    files = sorted(out.rglob("timeseries.csv"))
    if len(files) == 1 and files[0].parent == out:
        return read_timeseries(files[0])
    return {f.parent.relative_to(out).as_posix() or ".": read_timeseries(f) for f in files}


def run(
    name: str,
    *,
    out=None,
    meshcat=None,
    features: str | None = None,
    duration: float | None = None,
    zetas=None,
    method: str | None = None,
    quiet: bool = True,
    **options,
) -> Result:
    """Run scenario ``name`` (see :func:`list_scenarios`) and return its :class:`Result`.

    ``options`` are the scenario's fields (``vsdrake run NAME --set KEY=VALUE``); a bad name or value raises
    a :class:`~vsdrake.errors.VsdrakeError` (``ConfigError`` for names and options) that lists the valid ones.
    ``out`` must be new or empty, so ``Result.series`` and ``Result.plots`` are this run's alone. ``quiet`` keeps the printed summary
    in ``Result.log`` instead of printing it.
    """
    get_scenario(name)  # an unknown name: ConfigError with the valid names
    if zetas is not None and np.ndim(zetas) == 0:
        zetas = [zetas]
    out = Path(tempfile.mkdtemp(prefix=f"vsdrake-{name}-")) if out is None else Path(out)
    if out.is_dir() and any(out.iterdir()):
        raise InvalidArgumentError(
            f"out={str(out)!r} is not empty: its files would mix with this run's; give a new or empty directory "
            "(or out=None for a temporary one)"
        )
    buffer = io.StringIO()
    with redirect_stdout(buffer) if quiet else nullcontext():
        metrics = run_scenario(
            name,
            out=out,
            meshcat=meshcat,
            zetas=zetas,
            method=method,
            duration=duration,
            overrides=options or None,
            features=features,
        )
    metrics = dict(metrics)
    metrics.pop("_claims_passed", None)
    claims = metrics.pop("_claims", [])
    passed = all(c["passed"] for c in claims) if claims else None
    return Result(name, metrics, out, _series(out), claims, passed, buffer.getvalue())
