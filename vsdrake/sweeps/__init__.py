"""Batch robustness sweeps on Dask (docs/sweeps.md).

::

    from vsdrake.sweeps import load_sweep, run_sweep, write_report, read_results

    result = run_sweep("sweeps/robustness-tool.yaml", "results/robustness-tool")   # LocalCluster
    report = write_report("results/robustness-tool")                                # report/index.html
    df = read_results("results/robustness-tool")                                    # pandas, one line per task

The pieces: :mod:`~vsdrake.sweeps.spec` (the typed sweep file and its expansion into tasks),
:mod:`~vsdrake.sweeps.targets` (what each scenario accepts), :mod:`~vsdrake.sweeps.task`
(one run on a worker), :mod:`~vsdrake.sweeps.runner` (Dask), :mod:`~vsdrake.sweeps.store`
(the Parquet dataset), :mod:`~vsdrake.sweeps.report` and :mod:`~vsdrake.sweeps.commands`
(``vsdrake sweep`` / ``vsdrake report``).
"""

from vsdrake.sweeps.report import load_results
from vsdrake.sweeps.report import write_report as _write
from vsdrake.sweeps.runner import run_sweep as _run
from vsdrake.sweeps.spec import SweepError, SweepFile, Task, expand, load_sweep, sweep_from_dict
from vsdrake.sweeps.version import code_version


def run_sweep(*args, **kwargs):
    """:func:`vsdrake.sweeps.runner.run_sweep` (imports Dask on first use)."""

    return _run(*args, **kwargs)


def write_report(*args, **kwargs):
    """:func:`vsdrake.sweeps.report.write_report`."""

    return _write(*args, **kwargs)


def read_results(directory):
    """The sweep's tasks joined with their rows (pandas): :func:`vsdrake.sweeps.report.load_results`."""

    return load_results(directory)[0]


__all__ = [
    "SweepError",
    "SweepFile",
    "Task",
    "expand",
    "load_sweep",
    "sweep_from_dict",
    "code_version",
    "run_sweep",
    "write_report",
    "read_results",
]
