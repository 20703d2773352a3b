"""One sweep task, as it runs on a Dask worker: build, simulate, return a metrics row.

:func:`run_task` never raises for a modelling failure (a diverging simulation, an
unreachable IK target, markers out of view, ...): it returns a row with ``status = "failed"``
and the error's type and message, so the sweep goes on. It raises only when the worker cannot
run the task faithfully (:class:`CodeVersionMismatch`).
"""

from __future__ import annotations

import datetime
import os
import re
import socket
import time
import traceback

from vsdrake.errors import VsdrakeError
from vsdrake.sweeps.spec import canonical_json
from vsdrake.sweeps.targets import get_target

__all__ = [
    "run_task",
    "CodeVersionMismatch",
    "MissingMetricError",
    "select_metrics",
    "flatten_scalars",
    "RUN_INFO_COLUMNS",
    "OK",
    "FAILED",
    "TASK_TIMEOUT",
    "running_tasks",
]

OK = "ok"
FAILED = "failed"

#: Row columns that describe how a run went, not what it computed (they differ between runs).
RUN_INFO_COLUMNS = ("wall_time_s", "cpu_time_s", "worker", "started_at", "ended_at", "finished_at")

#: The error_type of a failure row for a task that ran longer than the sweep's task timeout.
TASK_TIMEOUT = "TaskTimeout"

_MAX_TRACEBACK = 4000

#: run key -> time.monotonic() at its start, for the tasks running in this process (read by the client's
#: task-timeout watch through ``Client.run(running_tasks)``).
_RUNNING: dict[str, float] = {}


def running_tasks() -> dict[str, float]:
    """Run key -> seconds it has been running, for the sweep tasks running in this worker process now."""
    now = time.monotonic()
    return {key: now - t0 for key, t0 in list(_RUNNING.items())}


class CodeVersionMismatch(VsdrakeError, RuntimeError):
    """The worker's vsdrake code differs from the client's: its rows would be mislabelled."""


class MissingMetricError(VsdrakeError, KeyError):
    """A requested metric is not in the scenario's results."""

    def __str__(self):
        return str(self.args[0]) if self.args else "missing metric"


def _is_scalar(v) -> bool:
    return v is None or isinstance(v, (bool, int, float, str))


def _scalar(v):
    """numpy scalars -> Python; anything else unchanged."""
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        return v
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


def flatten_scalars(metrics: dict, prefix: str = "") -> dict:
    """Every scalar leaf of nested dicts, keyed ``a.b.c`` (lists are left out; ask for ``name[i]``)."""
    out = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        v = _scalar(v)
        if isinstance(v, dict):
            out.update(flatten_scalars(v, key + "."))
        elif _is_scalar(v):
            out[key] = v
    return out


def _lookup(metrics: dict, path: str):
    """``metrics`` at ``path``: ``key(.key | [index])*`` as :func:`flatten_scalars` names it. A key may hold digits
    and dots (a SISO family's ``runs.fl.0.5``): at each mapping the longest key that the rest starts with wins."""
    node, rest = metrics, "." + path
    while rest:
        if rest.startswith("["):
            m = re.match(r"\[(\d+)\]", rest)
            if m is None or not isinstance(node, (list, tuple)) or not int(m.group(1)) < len(node):
                raise KeyError(path)
            node, rest = node[int(m.group(1))], rest[m.end() :]
            continue
        if not (rest.startswith(".") and isinstance(node, dict)):
            raise KeyError(path)
        keys = [k for k in node if isinstance(k, str) and re.match(re.escape(k) + r"(?=$|[.\[])", rest[1:])]
        if not keys:
            raise KeyError(path)
        key = max(keys, key=len)
        node, rest = node[key], rest[1 + len(key) :]
    return _scalar(node)


def select_metrics(metrics: dict, names: list[str] | None) -> dict:
    """The requested scalar metrics (every scalar metric when ``names`` is None)."""
    if names is None:
        return flatten_scalars(metrics)
    out = {}
    for name in names:
        try:
            value = _lookup(metrics, name)
        except (KeyError, ValueError):
            available = sorted(flatten_scalars(metrics))
            raise MissingMetricError(f"metric {name!r} is not in the results; scalar metrics are {available}") from None
        if not _is_scalar(value):
            raise MissingMetricError(
                f"metric {name!r} is a {type(value).__name__}, not a scalar; "
                f"pick an element with {name}[i] or a key with {name}.key"
            )
        out[name] = value
    return out


def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="microseconds")


def worker_label() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_task(payload: dict) -> dict:
    """Run one task (``Task.payload``) and return its row (column name -> scalar or list).

    Raises
    ------
    CodeVersionMismatch
        This worker's :func:`~vsdrake.sweeps.version.code_version` is not the client's.
    """

    target = get_target(payload["scenario"])
    mine = target.code_version()
    if payload["code_version"] != mine:
        raise CodeVersionMismatch(
            f"worker {worker_label()} runs vsdrake code version {mine}, the client "
            f"{payload['code_version']}: install the same vsdrake on every worker"
        )
    row = {
        "task_key": payload["key"],
        "scenario": payload["scenario"],
        "code_version": mine,
        "status": OK,
        "error_type": None,
        "error_message": None,
        "error_traceback": None,
        "sample": int(payload["sample"]),
        "seed": payload["seed"],
        "kwargs_json": canonical_json(payload["kwargs"]),
    }
    row.update({f"param.{k}": v for k, v in payload["params"].items()})
    started = _utc_now()
    wall0, cpu0 = time.perf_counter(), time.process_time()
    run_key = payload.get("run_key", payload["key"])
    _RUNNING[run_key] = time.monotonic()
    try:
        metrics = target.run(payload["kwargs"])
        kept = select_metrics(metrics, payload["metrics"])
    except MissingMetricError as e:
        row.update(status=FAILED, error_type="MissingMetricError", error_message=str(e))
        kept = {}
    except Exception as e:  # noqa: BLE001 - a modelling failure becomes a row, not a crashed sweep
        row.update(
            status=FAILED,
            error_type=type(e).__name__,
            error_message=str(e) or repr(e),
            error_traceback=traceback.format_exc()[-_MAX_TRACEBACK:],
        )
        kept = {}
    finally:
        _RUNNING.pop(run_key, None)
    row.update({f"metric.{k}": v for k, v in kept.items()})
    row["wall_time_s"] = time.perf_counter() - wall0
    row["cpu_time_s"] = time.process_time() - cpu0  # < wall time when the worker waits for a core
    row["worker"] = worker_label()
    row["started_at"] = started
    row["ended_at"] = _utc_now()
    return row
