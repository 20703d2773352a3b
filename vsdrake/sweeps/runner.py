"""Run a sweep on Dask: an embedded LocalCluster by default, or an existing cluster.

Each task is one Dask task (:func:`vsdrake.sweeps.task.run_task`) that builds its diagram on
the worker, simulates, and returns its metrics row; the client writes each row to
``DIR/rows/<task key>.parquet`` as soon as it arrives.

Nothing is lost:

- re-running skips every task whose row file exists (``retry_failed`` re-runs failed ones);
- a worker that dies mid-task has the task rescheduled by the Dask scheduler, at most
  ``distributed.scheduler.allowed-failures`` times (the sweep's ``retries`` on the embedded
  cluster; the scheduler's own setting on an existing one). After that the task gets a
  ``KilledWorker`` failure row and the sweep goes on;
- a modelling failure is a failure row (:mod:`vsdrake.sweeps.task`);
- Ctrl-C (SIGINT) or SIGTERM stops cleanly: pending tasks are cancelled, every finished
  row stays, and the next run does the rest.

Bad input (a sweep that does not validate, an unreachable scheduler, a directory that holds
another sweep) is reported before anything is written.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import logging
import os
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from vsdrake.plain import to_plain
from vsdrake.sweeps import store
from vsdrake.sweeps.progress import Progress
from vsdrake.sweeps.spec import SweepError, SweepFile, Task, canonical_json, expand, load_sweep
from vsdrake.sweeps.targets import get_target
from vsdrake.sweeps.task import FAILED, OK, CodeVersionMismatch, run_task
from vsdrake.sweeps.version import git_describe, hashed_version

__all__ = ["SweepResult", "plan", "run_sweep", "default_workers", "CONNECT_TIMEOUT_S"]

CONNECT_TIMEOUT_S = 10.0
_WORKER_WAIT_S = 120.0


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class SweepResult:
    """What one invocation did. ``ran`` counts rows written now; ``skipped`` rows found on disk."""

    out: Path
    total: int
    skipped: int = 0
    ran: int = 0
    ok: int = 0
    failed: int = 0
    interrupted: bool = False
    elapsed_s: float = 0.0
    workers: int = 0
    dashboard: str | None = None
    scheduler: str | None = None
    failures: list[dict] = field(default_factory=list)

    @property
    def remaining(self) -> int:
        return self.total - self.skipped - self.ran

    def summary(self) -> str:
        state = "interrupted" if self.interrupted else "finished"
        text = (
            f"sweep {state}: {self.ran} run now ({self.ok} ok, {self.failed} failed), {self.skipped} already "
            f"done, {self.remaining} remaining of {self.total}; {self.elapsed_s:.1f} s on {self.workers} worker(s)"
        )
        if self.interrupted and self.remaining:
            text += "; re-run the same command to finish"
        return text


# -- planning ---------------------------------------------------------------------------------
def _sweep_text(sweep, sweep_text):
    if sweep_text is not None:
        return sweep_text
    if isinstance(sweep, (str, Path)):
        return Path(sweep).read_text()
    return None


def plan(sweep, *, studies=None, code_version: str | None = None) -> tuple[SweepFile, list[Task]]:
    """Load (if a path) and expand ``sweep``; raise SweepError if it does not validate."""
    if isinstance(sweep, (str, Path)):
        sweep = load_sweep(sweep)
    tasks = expand(sweep, code_version=code_version, studies=studies)
    if not tasks:
        raise SweepError(f"sweep {sweep.name!r} has no tasks")
    return sweep, tasks


def _check_out_dir(out: Path, sweep: SweepFile) -> dict | None:
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a directory")
    if not out.exists():
        return None
    manifest = store.read_manifest(out)
    if manifest is None:
        if any(out.iterdir()):
            raise SweepError(
                f"--out {out} is not empty and holds no sweep ({store.MANIFEST} is missing); "
                "choose a new or empty directory"
            )
        return None
    if manifest.get("sweep") != sweep.name:
        raise SweepError(
            f"--out {out} holds sweep {manifest.get('sweep')!r}, not {sweep.name!r}; choose another directory"
        )
    return manifest


# -- the cluster ----------------------------------------------------------------------------
def _worker_plugin():
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        """Ctrl-C in a terminal reaches the whole process group: the client stops the sweep, the
        embedded cluster's workers must not die first (also set on workers the nanny restarts)."""

        name = "vsdrake-ignore-sigint"

        def setup(self, worker):
            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreSigint()


def _worker_versions(scenarios):
    return {s: get_target(s).code_version() for s in scenarios}


def _warm_up(scenarios):
    t0 = time.perf_counter()
    for s in scenarios:
        get_target(s).warm_up()
    return time.perf_counter() - t0


def _connect(scheduler, workers, retries, timeout):
    """(client, cluster or None, dashboard link or None)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout)
        except Exception as e:  # noqa: BLE001 - OSError, TimeoutError, ValueError for a bad address, ...
            raise SweepError(
                f"cannot connect to the Dask scheduler at {scheduler!r}: {type(e).__name__}: {e}"
            ) from None
        if workers:
            try:
                client.wait_for_workers(workers, timeout=_WORKER_WAIT_S)
            except Exception as e:  # noqa: BLE001
                n = len(client.scheduler_info(n_workers=-1).get("workers", {}))
                client.close()
                raise SweepError(
                    f"the scheduler at {scheduler} has {n} worker(s), fewer than --workers {workers}, "
                    f"after {_WORKER_WAIT_S:.0f} s ({type(e).__name__})"
                ) from None
        return client, None
    n = workers or default_workers()
    if n < 1:
        raise SweepError(f"--workers must be >= 1; got {n}")
    with dask.config.set({"distributed.scheduler.allowed-failures": int(retries)}):
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", silence_logs=logging.ERROR
        )
    client = Client(cluster)
    return client, cluster


def _dashboard(client) -> str | None:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return None
    try:
        if "dashboard" not in client.scheduler_info(n_workers=0).get("services", {}):
            return None
        return client.dashboard_link
    except Exception:  # noqa: BLE001 - no dashboard on this scheduler
        return None


class _StopRequest:
    """SIGINT/SIGTERM -> KeyboardInterrupt, deferred while a row file is being written."""

    def __init__(self):
        self.requested = False
        self.critical = False
        self._previous = {}

    def _handler(self, signum, frame):
        self.requested = True
        if not self.critical:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        return False

    @contextlib.contextmanager
    def protect(self):
        self.critical = True
        try:
            yield
        finally:
            self.critical = False
        if self.requested:
            raise KeyboardInterrupt


# -- running --------------------------------------------------------------------------------
def _manifest(sweep: SweepFile, tasks: list[Task], versions: dict, previous: dict | None) -> dict:
    created = (previous or {}).get("created") or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return {
        "format": 1,
        "sweep": sweep.name,
        "scenario": sweep.scenario,
        "created": created,
        "code_versions": versions,
        "git_describe": git_describe(),
        "n_tasks": len(tasks),
        "tasks": [
            {
                "key": t.key,
                "scenario": t.scenario,
                "studies": t.studies,
                "params": t.params,
                "sample": t.sample,
                "seed": t.seed,
            }
            for t in tasks
        ],
    }


def _pending(out: Path, tasks: list[Task], retry_failed: bool) -> list[Task]:
    done = store.finished_keys(out) & {t.key for t in tasks}
    if retry_failed:
        done -= store.failed_keys(out, done)
    return [t for t in tasks if t.key not in done]


def _write_sweep_files(out: Path, sweep: SweepFile, tasks: list[Task], versions: dict, previous, text) -> None:
    out.mkdir(parents=True, exist_ok=True)
    store.clean_temporaries(out)
    if text is None:
        text = yaml.safe_dump(to_plain(sweep), sort_keys=False)
    (out / store.SWEEP_COPY).write_text(text)
    store.write_manifest(out, _manifest(sweep, tasks, versions, previous))


def _failure_row(task: Task, version: str, error_type: str, message: str) -> dict:
    row = {
        "task_key": task.key,
        "scenario": task.scenario,
        "code_version": version,
        "status": FAILED,
        "error_type": error_type,
        "error_message": message,
        "error_traceback": None,
        "sample": task.sample,
        "seed": task.seed,
        "kwargs_json": canonical_json(task.kwargs),
    }
    row.update({f"param.{k}": v for k, v in task.params.items()})
    row.update(wall_time_s=None, cpu_time_s=None, worker=None, started_at=None, ended_at=None)
    return row


def run_sweep(
    sweep,
    out,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client=None,
    studies: list[str] | None = None,
    retry_failed: bool = False,
    progress: str = "auto",
    stream=None,
    sweep_text: str | None = None,
    code_version: str | None = None,
    connect_timeout: float = CONNECT_TIMEOUT_S,
    limit: int | None = None,
) -> SweepResult:
    """Run (or resume) ``sweep`` into directory ``out``.

    Parameters
    ----------
    sweep : path or SweepFile
    out : path
        The sweep directory (created; reused by a re-run of the same sweep).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); default: an embedded
        LocalCluster of ``workers`` single-threaded worker processes (default: one per core).
    workers : int, optional
        LocalCluster size; with ``scheduler``, wait until the cluster has this many workers.
    client : distributed.Client, optional
        Use this client (and its cluster) instead; it is left open.
    studies : list of str, optional
        Run only these studies of the sweep file.
    retry_failed : bool
        Also re-run tasks whose row records a failure.
    progress : {"auto", "bar", "log", "none"}
    connect_timeout : float
        Seconds to keep trying to reach ``scheduler``.
    limit : int, optional
        Run at most this many of the pending tasks (in sweep order); a later run does the rest.

    Raises
    ------
    SweepError
        Invalid sweep, unreachable scheduler, workers running other code, a metric the
        scenario does not produce, or ``out`` holding another sweep. Nothing is written
        to ``out`` for the checks made before the first task runs.
    """
    stream = sys.stderr if stream is None else stream
    sweep_path = sweep
    sweep, tasks = plan(sweep, studies=studies, code_version=code_version)  # a bad file fails here, by name
    text = _sweep_text(sweep_path, sweep_text)
    out = Path(out)
    previous = _check_out_dir(out, sweep)
    scenarios = sorted({t.scenario for t in tasks})
    versions = {s: code_version or get_target(s).code_version() for s in scenarios}
    t_start = time.monotonic()
    result = SweepResult(out=out, total=len(tasks))
    if limit is not None and limit < 1:
        raise SweepError(f"--limit must be >= 1; got {limit}")
    pending = _pending(out, tasks, retry_failed)[:limit]
    if not pending:  # nothing to run: no cluster needed
        _write_sweep_files(out, sweep, tasks, versions, previous, text)
        result.skipped = len(tasks)
        print(f"all {len(tasks)} task(s) already done in {out}", file=stream, flush=True)
        result.elapsed_s = time.monotonic() - t_start
        return result
    own_client = client is None
    cluster = None
    if own_client:
        client, cluster = _connect(scheduler, workers, sweep.retries, connect_timeout)
    result.scheduler = client.scheduler.address if client.scheduler else None
    try:
        result.dashboard = _dashboard(client)
        if result.dashboard:
            print(f"Dask dashboard: {result.dashboard}", file=stream, flush=True)
        if cluster is not None:
            client.register_plugin(_worker_plugin())
        if code_version is None:
            mismatched = {w: v for w, v in client.run(_worker_versions, scenarios).items() if v != versions}
            if mismatched:
                # The sources may have changed while the cluster started: hash them again, and
                # re-plan if this client now agrees with the workers (nothing has run yet).
                hashed_version.cache_clear()
                fresh = {s: get_target(s).code_version() for s in scenarios}
                if fresh != versions:
                    versions = fresh
                    sweep, tasks = plan(sweep, studies=studies)
                    pending = _pending(out, tasks, retry_failed)[:limit]
                    result.total = len(tasks)
                    mismatched = {w: v for w, v in mismatched.items() if v != versions}
            if mismatched:
                raise SweepError(
                    f"worker(s) run other vsdrake code than this client ({versions}): {mismatched}; "
                    "install the same vsdrake (and models/) on every worker (docs/sweeps.md)"
                )
        warm = client.run(_warm_up, scenarios)
        result.workers = len(warm)
        print(f"{len(warm)} worker(s) ready (scheduler {result.scheduler})", file=stream, flush=True)
        # -- from here on, out is written ----------------------------------------------------
        _write_sweep_files(out, sweep, tasks, versions, previous, text)
        result.skipped = len(tasks) - len(_pending(out, tasks, retry_failed))
        if result.skipped:
            print(
                f"{result.skipped} of {len(tasks)} task(s) already done in {out}; running {len(pending)}",
                file=stream,
                flush=True,
            )
        _run_pending(client, pending, versions, out, result, progress, stream)
    finally:
        result.elapsed_s = time.monotonic() - t_start
        if own_client:
            with contextlib.suppress(Exception):
                client.close(timeout=10)
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close(timeout=10)
    return result


def _run_pending(
    client, pending: list[Task], versions: dict, out: Path, result: SweepResult, progress_mode: str, stream
) -> None:
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    if not pending:
        return
    run_id = uuid.uuid4().hex[:8]
    bar = Progress(len(pending), mode=progress_mode, stream=stream)
    futures = {}
    stop = _StopRequest()
    try:
        with stop:
            # one batch (client.map); the scheduler starts them roughly in sweep order
            submitted = client.map(
                run_task,
                [t.payload(versions[t.scenario]) for t in pending],
                key=[f"vsdrake-{t.key}-{run_id}" for t in pending],
                pure=False,
            )
            futures = {fut.key: (fut, task) for fut, task in zip(submitted, pending)}
            for fut in as_completed([f for f, _ in futures.values()]):
                _, task = futures.pop(fut.key)
                row = _collect(fut, task, versions, KilledWorker)
                row["finished_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")
                with stop.protect():
                    store.write_row(out, row)
                fut.release()
                result.ran += 1
                if row["status"] == OK:
                    result.ok += 1
                else:
                    result.failed += 1
                    result.failures.append(
                        {
                            "task_key": task.key,
                            "params": task.params,
                            "error_type": row["error_type"],
                            "error_message": row["error_message"],
                        }
                    )
                bar.update(failed=row["status"] != OK)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        remaining = [f for f, _ in futures.values()]
        if remaining:
            with contextlib.suppress(Exception):
                client.cancel(remaining, force=True)
        bar.close()


def _collect(fut, task: Task, versions: dict, killed_worker) -> dict:
    """The row of a finished future: its result, or a failure row for a task Dask gave up on."""
    if fut.status == "finished":
        row = fut.result()
        if row["status"] == FAILED and row["error_type"] == "MissingMetricError":
            raise SweepError(f"{task.scenario}: {row['error_message']}; fix the sweep's metrics list")
        return row
    if fut.status == "cancelled":
        raise SweepError(
            "the Dask scheduler cancelled the sweep's tasks (scheduler restarted or lost?); "
            "finished rows are kept: re-run the same command"
        )
    exc = fut.exception()
    if isinstance(exc, CodeVersionMismatch):
        raise SweepError(str(exc))
    if isinstance(exc, killed_worker):
        message = f"the task's worker died each time it ran ({exc}); the scheduler's allowed-failures bound was reached"
        return _failure_row(task, versions[task.scenario], "KilledWorker", message)
    return _failure_row(task, versions[task.scenario], type(exc).__name__, str(exc) or repr(exc))
