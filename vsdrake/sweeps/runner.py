"""Run a sweep on Dask: an embedded LocalCluster by default, or an existing cluster.

Each task is one Dask task (:func:`vsdrake.sweeps.task.run_task`) that builds its diagram on
the worker, simulates, and returns its metrics row; the client writes each row to
``DIR/rows/<task key>.parquet`` as soon as it arrives.

Nothing is lost:

- one writer per directory: ``DIR/.lock`` is flock-ed for the whole run; a second run into it is
  refused at once (:class:`vsdrake.sweeps.store.OutLock`);
- re-running skips every task whose row file exists and reads back as its row (``retry_failed``
  re-runs failed ones); a damaged row file is moved to ``rows/.damaged/`` and its task redone;
- a worker that dies mid-task has the task rescheduled by the Dask scheduler, at most
  ``distributed.scheduler.allowed-failures`` times (the sweep's ``retries`` on the embedded
  cluster; the scheduler's own setting on an existing one). After that the task gets a
  ``KilledWorker`` failure row and the sweep goes on;
- a worker that dies after its task finished, before the row was fetched, loses the result: the
  task is submitted again (a lost future is never written as a failure);
- a task that runs longer than the task timeout gets a ``TaskTimeout`` failure row, and its worker
  process is restarted;
- a modelling failure is a failure row (:mod:`vsdrake.sweeps.task`);
- Ctrl-C (SIGINT) or SIGTERM stops cleanly: pending tasks are cancelled, every finished
  row stays, and the next run does the rest.

Bad input (a sweep that does not validate, an unreachable scheduler or an endpoint that is not a
Dask scheduler, a directory that holds another sweep or is in use, a metric the scenario does not
produce) is reported before anything is written.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import logging
import os
import signal
import socket
import struct
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from vsdrake.errors import InvalidArgumentError
from vsdrake.plain import to_plain
from vsdrake.sweeps import store
from vsdrake.sweeps.progress import Progress
from vsdrake.sweeps.spec import (
    MAX_TASK_TIMEOUT_S,
    SweepError,
    SweepFile,
    Task,
    canonical_json,
    check_timeout,
    expand,
    load_sweep,
)
from vsdrake.sweeps.targets import get_target
from vsdrake.sweeps.task import FAILED, OK, TASK_TIMEOUT, CodeVersionMismatch, run_task, running_tasks
from vsdrake.sweeps.version import git_describe, hashed_version

__all__ = ["SweepResult", "plan", "run_sweep", "default_workers", "CONNECT_TIMEOUT_S"]

CONNECT_TIMEOUT_S = 10.0
#: The longest --connect-timeout, in seconds (an hour: a scheduler that does not answer in that time is not up).
MAX_CONNECT_TIMEOUT_S = 3600.0
_WORKER_WAIT_S = 120.0
#: Seconds a task timeout waits for the hung task's worker process to be restarted before saying it is pending.
_RESTART_WAIT_S = 120.0
#: Seconds a LocalCluster of this process waits for a lost worker (one killed, or restarted for a task timeout) to
#: come back before closing its nanny for good (``distributed.deploy.lost-worker-timeout``, default 15 s), while a
#: sweep runs: a restart on a loaded machine can take longer than 15 s, and a closed nanny never brings the worker
#: back (the cluster would shrink for good; with one worker, the sweep would wait forever).
_LOST_WORKER_TIMEOUT_S = 3600.0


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
        if self.remaining:
            text += "; re-run the same command to finish"
        return text


# -- planning ---------------------------------------------------------------------------------
def _sweep_text(sweep, sweep_text):
    if sweep_text is not None:
        return sweep_text
    if isinstance(sweep, (str, Path)):
        return Path(sweep).read_text()
    return None


def plan(
    sweep, *, studies=None, code_version: str | None = None, allow_python: bool = False
) -> tuple[SweepFile, list[Task]]:
    """Load (if a path) and expand ``sweep``; raise SweepError if it does not validate.

    A sweep file (a path) naming a ``python:module:function`` scenario is refused unless ``allow_python`` or
    ``VSDRAKE_ALLOW_PYTHON`` allows it (:func:`vsdrake.sweeps.spec.check_python_target`); a :class:`SweepFile`
    built in Python is trusted as it is.
    """
    if isinstance(sweep, (str, Path)):
        sweep = load_sweep(sweep, allow_python=allow_python)
    tasks = expand(sweep, code_version=code_version, studies=studies)
    if not tasks:
        raise SweepError(f"sweep {sweep.name!r} has no tasks")
    return sweep, tasks


#: What a sweep directory holds (store.py), the lock aside.
_SWEEP_ENTRIES = frozenset({store.ROWS, store.SWEEP_COPY, "report"})


def _check_out_dir(out: Path, sweep: SweepFile) -> dict | None:
    """The manifest of the sweep ``out`` holds (None for a new or empty directory); SweepError for another's."""
    if not out.exists():
        return None
    manifest = store.read_manifest(out)
    if manifest is None:
        entries = {p.name for p in out.iterdir()} - {store.LOCK}
        if entries and entries <= _SWEEP_ENTRIES and (out / store.ROWS).is_dir():
            # a sweep directory whose manifest was deleted (it was damaged): rows are keyed by what they computed,
            # so this sweep reuses those of its tasks, and the manifest is written again
            return None
        if entries:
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


_HTTP_PROBE = b"HEAD / HTTP/1.0\r\n\r\n"
_MAX_HANDSHAKE_BYTES = 1 << 20


def _handshake_problem(data: bytes) -> str | None:
    """Why ``data`` (what an endpoint sent first) is not the start of a Dask TCP handshake (None when it is one).

    distributed's TCP comm (distributed/comm/tcp.py) sends each message as an 8-byte length of the rest, then
    ``pack_frames``: the frame count and each frame's length (8 bytes each), then the frames; on accept, a
    scheduler at once sends its handshake (comm/core.py, ``on_connection``): one msgpack frame with
    ``compression``, ``python`` and ``pickle-protocol``.
    """
    if data.startswith(b"HTTP/"):
        first = data.split(b"\r\n", 1)[0][:60].decode("latin-1")
        return f"it answered like an HTTP server ({first!r})"
    if len(data) < 16:
        return f"it sent {len(data)} byte(s) ({data[:16]!r}), not a Dask message"
    total, nframes = struct.unpack("<QQ", data[:16])
    if not (16 <= total + 8 <= _MAX_HANDSHAKE_BYTES and 1 <= nframes <= 64 and 8 * (1 + nframes) <= total):
        return f"its first bytes {data[:24]!r} are not a Dask message header"
    if len(data) < 8 + total:
        return f"it sent {len(data)} of the {8 + total} bytes its first message announces"
    sizes = struct.unpack(f"<{nframes}Q", data[16 : 16 + 8 * nframes])
    if sum(sizes) + 8 * (1 + nframes) != total or b"pickle-protocol" not in data[: 8 + total]:
        return f"its first message ({data[:40]!r}...) is not a Dask handshake"
    return None


def _first_message_complete(data: bytes) -> bool:
    if data.startswith(b"HTTP/") or len(data) > _MAX_HANDSHAKE_BYTES:
        return True
    return len(data) >= 8 and len(data) >= 8 + min(struct.unpack("<Q", data[:8])[0], _MAX_HANDSHAKE_BYTES)


def _probe_scheduler(address: str, timeout: float) -> None:
    """Refuse, within ``timeout`` seconds, a ``tcp://`` address that is not a Dask scheduler, by name.

    ``distributed.Client`` would send its handshake and wait for one: a silent endpoint then hangs it well past
    its timeout, and an HTTP server's ``HTTP/1.1`` is read as a 64-bit frame length (an exabyte allocation). So a
    raw socket connects first (retrying a refused connection until the timeout, as Client does), waits up to half
    the time for the handshake a scheduler sends unasked, then sends an HTTP ``HEAD /`` (what an HTTP server
    answers) and reads the rest of the time. Other schemes (tls://, ...) are left to Client and its deadline.
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    deadline = time.monotonic() + timeout
    try:
        scheme, location = parse_address(address)
        if scheme != "tcp":
            return
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as e:
        raise SweepError(
            f"cannot connect to the Dask scheduler at {address!r}: {type(e).__name__}: {e} (expected tcp://HOST:PORT)"
        ) from None
    sock = None
    while sock is None:
        left = deadline - time.monotonic()
        try:
            sock = socket.create_connection((host, port), timeout=max(left, 0.01))
        except (ConnectionRefusedError, ConnectionResetError) as e:
            if time.monotonic() + 0.2 >= deadline:
                raise SweepError(
                    f"cannot connect to the Dask scheduler at {address!r}: {type(e).__name__}: {e} "
                    f"(kept trying for {timeout:g} s)"
                ) from None
            time.sleep(0.2)
        except OSError as e:  # timeout, unknown host, unreachable network
            raise SweepError(
                f"cannot connect to the Dask scheduler at {address!r} within {timeout:g} s: {type(e).__name__}: {e}"
            ) from None
    data, closed, asked = b"", False, False
    halfway = time.monotonic() + (deadline - time.monotonic()) / 2
    with sock:
        while not (data and _first_message_complete(data)):
            now = time.monotonic()
            if now >= deadline:
                break
            if not data and not asked and now >= halfway:
                with contextlib.suppress(OSError):
                    sock.sendall(_HTTP_PROBE)
                asked = True
            until = deadline if (data or asked) else halfway
            sock.settimeout(max(until - now, 0.01))
            try:
                chunk = sock.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                chunk = b""
            if not chunk:
                closed = True
                break
            data += chunk
    if data and _handshake_problem(data) is None:
        return  # a Dask scheduler (it logs the closed probe connection at info level)
    if not data:
        how = "closed the connection" if closed else f"sent nothing within {timeout:g} s"
        raise SweepError(
            f"{address} is not a Dask scheduler: it accepted the connection but {how} (a Dask scheduler sends its "
            "handshake at once; check the host and port, e.g. 8786, not the dashboard's 8787)"
        )
    problem = _handshake_problem(data) or "its first message did not arrive whole"
    raise SweepError(
        f"{address} is not a Dask scheduler: {problem}; check the host and port (e.g. tcp://HOST:8786, not the "
        "dashboard's http port 8787)"
    )


def _client_within(address: str, timeout: float):
    """``distributed.Client(address)``, or SweepError when it has not connected within ``timeout`` seconds."""
    from distributed import Client

    box: dict = {}
    abandoned = threading.Event()

    def connect():
        try:
            client = Client(address, timeout=timeout)
        except BaseException as e:  # noqa: BLE001 - reported by the caller
            box["error"] = e
            return
        if abandoned.is_set():  # too late: the caller has given up
            with contextlib.suppress(Exception):
                client.close(timeout=5)
            return
        box["client"] = client

    thread = threading.Thread(target=connect, name="vsdrake-connect", daemon=True)
    thread.start()
    thread.join(timeout + 5.0)  # Client's own timeout, and a margin for its thread and loop to start
    if thread.is_alive():
        abandoned.set()
        raise SweepError(
            f"cannot connect to the Dask scheduler at {address!r}: no Dask handshake within {timeout:g} s "
            "(--connect-timeout)"
        )
    if "error" in box:
        e = box["error"]
        if isinstance(e, KeyboardInterrupt):
            raise e
        raise SweepError(f"cannot connect to the Dask scheduler at {address!r}: {type(e).__name__}: {e}") from None
    return box["client"]


def _connect(scheduler, workers, retries, timeout):
    """(client, cluster or None)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        t0 = time.monotonic()
        _probe_scheduler(scheduler, timeout)
        client = _client_within(scheduler, max(timeout - (time.monotonic() - t0), 1.0))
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
    # worker-saturation 1.0: a single-threaded worker holds only the task it runs, so a worker that dies is blamed
    # (allowed-failures) for that task alone, not also for the next one queued on it (issue 14: good tasks queued
    # behind one that killed its worker got KilledWorker rows).
    settings = {"distributed.scheduler.allowed-failures": int(retries), "distributed.scheduler.worker-saturation": 1.0}
    with dask.config.set(settings):
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", silence_logs=logging.ERROR
        )
    client = Client(cluster)
    return client, cluster


_LOST_WORKER_KEY = "distributed.deploy.lost-worker-timeout"
_lost_worker_lock = threading.Lock()
_lost_worker_users: list = []  # one entry per sweep running in this process; the first holds the value to restore


@contextlib.contextmanager
def _keep_lost_workers():
    """While the block runs, a LocalCluster in this process waits at least ``_LOST_WORKER_TIMEOUT_S`` for a lost
    worker to come back before closing its nanny (the embedded cluster, or the caller's ``client=`` one).

    ``SpecCluster`` reads ``distributed.deploy.lost-worker-timeout`` when the scheduler reports a worker removed, and
    closes that worker's nanny if no worker of that name is back by then; with the default 15 s, a nanny restarting a
    worker (after a task timeout, or a worker that died) on a loaded machine is closed before its new process
    registers, and the cluster stays a worker short. The setting is process-wide: concurrent sweeps share it, and
    the last one to finish restores the value before the first began (a larger one is left as it is).
    """
    import dask
    from dask.utils import parse_timedelta

    with _lost_worker_lock:
        if not _lost_worker_users:
            before = dask.config.get(_LOST_WORKER_KEY, "15s")
            _lost_worker_users.append(before)
            if parse_timedelta(before, "s") < _LOST_WORKER_TIMEOUT_S:
                dask.config.set({_LOST_WORKER_KEY: f"{_LOST_WORKER_TIMEOUT_S:g}s"})
        else:
            _lost_worker_users.append(None)
    try:
        yield
    finally:
        with _lost_worker_lock:
            saved = _lost_worker_users.pop()  # the last one out pops the first one's entry
            if not _lost_worker_users:
                dask.config.set({_LOST_WORKER_KEY: saved})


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
    def hold(self):
        """Defer a stop request while the block runs (it is acted on later, or it already is being)."""
        critical, self.critical = self.critical, True
        try:
            yield
        finally:
            self.critical = critical

    @contextlib.contextmanager
    def protect(self):
        with self.hold():
            yield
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


def _pending(out: Path, tasks: list[Task], retry_failed: bool, damaged=()) -> list[Task]:
    """Tasks without a valid row (``damaged``: keys whose row file is not one), and failed ones if asked."""
    done = (store.finished_keys(out) & {t.key for t in tasks}) - set(damaged)
    if retry_failed:
        done -= store.failed_keys(out, done)
    return [t for t in tasks if t.key not in done]


class _SweepFiles:
    """Writes ``sweep.yaml`` and ``manifest.json`` (and sets damaged rows aside) once, when first needed."""

    def __init__(self, out: Path, sweep: SweepFile, tasks: list[Task], versions: dict, previous, text, damaged, stream):
        self.out, self.sweep, self.tasks, self.versions = out, sweep, tasks, versions
        self.previous, self.text, self.damaged, self.stream = previous, text, damaged, stream
        self.written = False

    def write(self) -> None:
        if self.written:
            return
        out = self.out
        out.mkdir(parents=True, exist_ok=True)
        store.clean_temporaries(out)
        if self.damaged:
            folder = store.set_aside(out, self.damaged)
            detail = "; ".join(f"{k}: {why}" for k, why in list(self.damaged.items())[:5])
            print(
                f"warning: {len(self.damaged)} damaged row file(s) moved to {folder} and their tasks run again "
                f"({detail}{'; ...' if len(self.damaged) > 5 else ''})",
                file=self.stream,
                flush=True,
            )
        text = self.text
        if text is None:
            text = yaml.safe_dump(to_plain(self.sweep), sort_keys=False)
        (out / store.SWEEP_COPY).write_text(text)
        store.write_manifest(out, _manifest(self.sweep, self.tasks, self.versions, self.previous))
        self.written = True


def _failure_row(task: Task, version: str, error_type: str, message: str) -> dict:
    if not error_type:  # pragma: no cover - every caller names the error
        raise InvalidArgumentError("a failure row needs an error type (an exception's class name)")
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


def _check_seconds(option: str, seconds, maximum: float) -> float:
    try:
        return check_timeout(option, seconds, maximum)
    except SweepError as e:
        raise SweepError(str(e)) from None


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
    allow_python: bool = False,
    task_timeout: float | None = None,
) -> SweepResult:
    """Run (or resume) ``sweep`` into directory ``out``.

    Parameters
    ----------
    sweep : path or SweepFile
    out : path
        The sweep directory (created; reused by a re-run of the same sweep). It is locked for the whole run: a
        second ``run_sweep`` into it is refused while this one runs.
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
        Also re-run tasks whose row records a failure (a timeout included).
    progress : {"auto", "bar", "log", "none"}
    connect_timeout : float
        Seconds (> 0, <= 3600) within which ``scheduler`` must accept the connection and answer as a Dask
        scheduler.
    limit : int, optional
        Run at most this many of the pending tasks (in sweep order); a later run does the rest.
    allow_python : bool
        Accept a sweep *file* naming ``python:module:function`` scenarios: code execution
        (:func:`vsdrake.sweeps.spec.check_python_target`; ``VSDRAKE_ALLOW_PYTHON`` allows listed modules).
    task_timeout : float, optional
        Seconds (> 0, <= 86400) one task may run; overrides the sweep's ``task_timeout_s`` (default: none). A task
        that runs longer gets a ``TaskTimeout`` failure row and its worker process is restarted.

    Raises
    ------
    SweepError
        Invalid sweep, unreachable scheduler or one that is not a Dask scheduler, workers running other code, a
        metric the scenario does not produce, ``out`` holding another sweep or in use by another run. Nothing is
        written to ``out`` for the checks made before the first row is written (a new ``out`` is removed again).
    """
    stream = sys.stderr if stream is None else stream
    connect_timeout = _check_seconds("--connect-timeout", connect_timeout, MAX_CONNECT_TIMEOUT_S)
    if task_timeout is not None:
        task_timeout = _check_seconds("--task-timeout", task_timeout, MAX_TASK_TIMEOUT_S)
    if limit is not None and limit < 1:
        raise SweepError(f"--limit must be >= 1; got {limit}")
    sweep_path = sweep
    sweep, tasks = plan(
        sweep, studies=studies, code_version=code_version, allow_python=allow_python
    )  # a bad file fails here, by name
    text = _sweep_text(sweep_path, sweep_text)
    if task_timeout is None:
        task_timeout = sweep.task_timeout_s
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SweepError(f"--out {out} exists and is not a directory")
    t_start = time.monotonic()
    with store.OutLock(out):
        previous = _check_out_dir(out, sweep)
        scenarios = sorted({t.scenario for t in tasks})
        versions = {s: code_version or get_target(s).code_version() for s in scenarios}
        result = SweepResult(out=out, total=len(tasks))
        damaged = store.damaged_rows(out, [t.key for t in tasks])
        pending = _pending(out, tasks, retry_failed, damaged)
        files = _SweepFiles(out, sweep, tasks, versions, previous, text, damaged, stream)
        if not pending:  # nothing to run: no cluster needed
            files.write()
            result.skipped = len(tasks)
            print(f"all {len(tasks)} task(s) already done in {out}", file=stream, flush=True)
            result.elapsed_s = time.monotonic() - t_start
            return result
        with _keep_lost_workers():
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
                            damaged = store.damaged_rows(out, [t.key for t in tasks])
                            pending = _pending(out, tasks, retry_failed, damaged)
                            files = _SweepFiles(out, sweep, tasks, versions, previous, text, damaged, stream)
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
                result.skipped = len(tasks) - len(pending)
                pending = pending[:limit]
                if result.skipped:
                    print(
                        f"{result.skipped} of {len(tasks)} task(s) already done in {out}; running {len(pending)}",
                        file=stream,
                        flush=True,
                    )
                _Run(client, pending, versions, out, result, progress, stream, files, task_timeout).run()
            finally:
                result.elapsed_s = time.monotonic() - t_start
                if own_client:
                    with contextlib.suppress(Exception):
                        client.close(timeout=10)
                    if cluster is not None:
                        with contextlib.suppress(Exception):
                            cluster.close(timeout=10)
    return result


#: How often one task may be submitted again in one run after its result was lost (its worker died after it
#: finished) or its worker was restarted for another task's timeout, before it is left for the next run.
_MAX_RESUBMITS = 10
_IDLE_S = 0.05
_RESUBMIT = object()


class _Run:
    """The pending tasks of one invocation on ``client``: submit, collect, write, retry lost results, time out.

    - A row is written as each task finishes; the sweep files (manifest, sweep.yaml) are written before the first
      row, but only once every (scenario, metrics list) has returned an ``ok`` row (or has no task left): a metric
      the scenario does not produce stops the sweep with nothing written.
    - A future whose result was lost (its worker died after the task finished: status ``lost``, or an error
      without an exception) is submitted again under a new key, never written as a failure; so is a task that
      Dask gave up on (KilledWorker) on a worker this run restarted for a timeout.
    - With a task timeout, the workers' running tasks are polled (:func:`~vsdrake.sweeps.task.running_tasks`);
      one running longer gets a ``TaskTimeout`` failure row and its worker process is restarted (a thread
      cannot be stopped; the other workers keep their processes).
    """

    def __init__(self, client, pending, versions, out, result, progress_mode, stream, files, task_timeout):
        self.client, self.pending, self.versions, self.out = client, pending, versions, out
        self.result, self.progress_mode, self.stream, self.files = result, progress_mode, stream, files
        self.task_timeout = task_timeout
        self.run_id = uuid.uuid4().hex[:8]
        self.inflight: dict = {}  # dask key -> (future, task, attempt)
        self.buffer: list[dict] = []  # rows waiting for the sweep files
        groups = {(t.scenario, tuple(t.metrics)) for t in pending if t.metrics is not None}
        self.unchecked = {g: sum(1 for t in pending if _group(t) == g) for g in groups}  # group -> tasks left
        self.restarted: set[str] = set()
        self.stop = _StopRequest()
        self.metric_error = False

    # -- submitting -------------------------------------------------------------------------
    def submit(self, tasks, attempt: int = 0):
        if not tasks:
            return
        keys = [f"vsdrake-{t.key}-{self.run_id}" + (f"-r{attempt}" if attempt else "") for t in tasks]
        payloads = []
        for t, key in zip(tasks, keys):
            payload = t.payload(self.versions[t.scenario])
            payload["run_key"] = key
            payloads.append(payload)
        futures = self.client.map(run_task, payloads, key=keys, pure=False)
        for fut, task in zip(futures, tasks):
            self.inflight[fut.key] = (fut, task, attempt)
        self.completed.update(futures)

    def resubmit(self, fut, task, attempt, why: str):
        with contextlib.suppress(Exception):
            self.client.cancel([fut], force=True)
        if attempt >= _MAX_RESUBMITS:
            print(
                f"warning: task {task.key} {task.params}: {why} {attempt + 1} times; it is left for the next run",
                file=self.stream,
                flush=True,
            )
            self.settle(task)
            return
        self.submit([task], attempt + 1)

    # -- rows -------------------------------------------------------------------------------
    def settle(self, task, row=None):
        """One task is done with in this run (with ``row``, or left pending): update the metric check."""
        group = _group(task)
        if group in self.unchecked:
            if row is not None and row["status"] == OK:
                del self.unchecked[group]
            else:
                self.unchecked[group] -= 1
                if not self.unchecked[group]:
                    del self.unchecked[group]

    def record(self, task, row):
        row["finished_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")
        result = self.result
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
        self.buffer.append(row)
        self.settle(task, row)
        if not self.unchecked:
            self.flush()
        self.bar.update(failed=row["status"] != OK)

    def flush(self):
        with self.stop.protect():
            self.write_buffer()

    def write_buffer(self):
        if not self.buffer:
            return
        self.files.write()
        while self.buffer:
            store.write_row(self.out, self.buffer[0])
            self.buffer.pop(0)

    # -- the loop ---------------------------------------------------------------------------
    def run(self) -> None:
        from distributed import as_completed

        if not self.pending:
            return
        self.bar = Progress(len(self.pending), mode=self.progress_mode, stream=self.stream)
        self.completed = as_completed()
        poll_every = None if self.task_timeout is None else min(1.0, max(self.task_timeout / 4, 0.1))
        next_poll = time.monotonic()
        try:
            with self.stop:
                try:
                    self.submit(self.pending)  # one batch; the scheduler starts them roughly in sweep order
                    while self.inflight:
                        batch = self.completed.next_batch(block=False)
                        for fut in batch:
                            self.completed_one(fut)
                        if poll_every is not None and time.monotonic() >= next_poll:
                            self.check_timeouts()
                            next_poll = time.monotonic() + poll_every
                        if not batch:
                            time.sleep(_IDLE_S)
                    self.flush_rest()
                except KeyboardInterrupt:
                    self.result.interrupted = True
                    self.flush_rest()
                except BaseException:
                    if not self.metric_error:
                        self.flush_rest()
                    raise
        finally:
            remaining = [f for f, _, _ in self.inflight.values()]
            if remaining:
                with contextlib.suppress(Exception):
                    self.client.cancel(remaining, force=True)
            self.bar.close()

    def flush_rest(self):
        """Write the rows held back for the metric check (the run ends: they are results)."""
        with self.stop.hold():
            self.write_buffer()

    def completed_one(self, fut):
        from distributed.scheduler import KilledWorker

        entry = self.inflight.pop(fut.key, None)
        if entry is None:  # cancelled by this run (a timeout) or already handled
            return
        _, task, attempt = entry
        outcome = _collect(fut, task, self.versions, KilledWorker, self.restarted)
        if outcome is _RESUBMIT:
            self.resubmit(fut, task, attempt, "its result was lost with its worker")
            return
        if outcome["status"] == FAILED and outcome["error_type"] == "MissingMetricError":
            self.metric_error = True
            raise SweepError(f"{task.scenario}: {outcome['error_message']}; fix the sweep's metrics list")
        fut.release()
        self.record(task, outcome)

    def check_timeouts(self):
        try:
            running = self.client.run(running_tasks, on_error="return")
        except Exception:  # noqa: BLE001 - a worker leaving mid-call: try again at the next poll
            return
        for address, keys in running.items():
            if not isinstance(keys, dict):
                continue
            for key, elapsed in keys.items():
                entry = self.inflight.get(key)
                if entry is None or elapsed <= self.task_timeout or entry[0].done():
                    continue
                self.time_out(key, entry, address, elapsed)

    def time_out(self, key, entry, address, elapsed):
        fut, task, _ = entry
        del self.inflight[key]
        with contextlib.suppress(Exception):
            self.client.cancel([fut], force=True)
        restarted = _restart_worker(self.client, address, _RESTART_WAIT_S)
        self.restarted.add(address)
        message = (
            f"the task ran longer than the task timeout of {self.task_timeout:g} s (still running after "
            f"{elapsed:.1f} s on worker {address}); {restarted}"
        )
        print(f"warning: task {task.key} {task.params}: {message}", file=self.stream, flush=True)
        self.record(task, _failure_row(task, self.versions[task.scenario], TASK_TIMEOUT, message))


def _workers(client) -> dict:
    """Worker address -> the scheduler's identity of it, fetched now."""
    return dict(client.scheduler_info(n_workers=-1).get("workers", {}))


def _restart_worker(client, address: str, wait_s: float) -> str:
    """Restart the worker process at ``address`` (a hung task's thread cannot be stopped) and say what happened.

    ``Client.restart_workers`` asks the worker's nanny to kill its process and start a new one, and waits (up to
    ``wait_s``) until the scheduler has as many workers as before; that count may be reached before the new process
    registers (the old worker not yet removed, or another joining), so the claim that the process was restarted is
    made only once a worker from the same nanny, under a new address, is running and the old address is gone. A
    restart that has not got there within ``wait_s`` is reported as still pending (the nanny goes on starting the
    process, and the run keeps its workers, :func:`_keep_lost_workers`), never as done.
    """
    t0 = time.monotonic()
    try:
        info = _workers(client).get(address)
    except Exception as e:  # noqa: BLE001 - the scheduler does not answer
        return f"its worker could not be restarted ({type(e).__name__}: {e})"
    if info is None:
        return "its worker could not be restarted (it had left the cluster)"
    nanny = info.get("nanny")
    try:
        status = client.restart_workers([address], timeout=wait_s, raise_for_error=False).get(address)
    except Exception as e:  # noqa: BLE001 - the worker is gone already, or the scheduler refuses (no nanny)
        return f"its worker could not be restarted ({type(e).__name__}: {e})"
    if nanny is None:
        return f"its worker runs without a nanny and cannot be restarted (restart: {status})"
    while True:
        try:
            workers = _workers(client)
        except Exception:  # noqa: BLE001 - the scheduler busy: look again
            workers = None
        if workers is not None:
            new = sorted(
                a
                for a, w in workers.items()
                if a != address and w.get("nanny") == nanny and w.get("status") == "running"
            )
            if new and address not in workers:
                return f"its worker process was restarted (now {new[0]})"
        if time.monotonic() - t0 >= wait_s:
            break
        time.sleep(0.2)
    waited = time.monotonic() - t0
    if workers is not None and address in workers:
        return f"its worker could not be restarted (still registered after {waited:.0f} s; restart: {status})"
    return (
        f"the restart of its worker process is still pending: its nanny {nanny} had not brought up a new worker "
        f"after {waited:.0f} s (restart: {status}); the sweep goes on with the other workers"
    )


def _group(task: Task):
    return (task.scenario, tuple(task.metrics)) if task.metrics is not None else None


def _collect(fut, task: Task, versions: dict, killed_worker, restarted=frozenset()):
    """The row of a finished future, a failure row for a task Dask gave up on, or ``_RESUBMIT``.

    ``_RESUBMIT`` when the result is gone: the future was finished and then its worker died (status ``lost``,
    or pending again), or it reports an error without an exception, or Dask gave up on it (KilledWorker) on a
    worker in ``restarted`` (a worker this run restarted for another task's timeout). Only a real exception or a
    KilledWorker makes a failure row; a row never has error_type None.
    """
    status = fut.status
    if status == "finished":
        try:
            row = fut.result(timeout=_FETCH_TIMEOUT_S)
        except Exception:  # noqa: BLE001 - lost between the status check and the fetch, or failed on a recompute
            if fut.status != "error":
                return _RESUBMIT
            status = "error"
        else:
            if not (isinstance(row, dict) and row.get("task_key") == task.key and row.get("status") in (OK, FAILED)):
                return _RESUBMIT  # pragma: no cover - run_task returns nothing else
            return row
    if status == "cancelled":
        raise SweepError(
            "the Dask scheduler cancelled the sweep's tasks (scheduler restarted or lost?); "
            "finished rows are kept: re-run the same command"
        )
    if status != "error":
        return _RESUBMIT  # "lost" (or "pending" again): the result went with its worker
    try:
        exc = fut.exception(timeout=_FETCH_TIMEOUT_S)
    except Exception:  # noqa: BLE001 - lost while asking
        return _RESUBMIT
    if exc is None:
        return _RESUBMIT
    if isinstance(exc, CodeVersionMismatch):
        raise SweepError(str(exc))
    if isinstance(exc, killed_worker):
        last = getattr(getattr(exc, "last_worker", None), "address", None)
        if last in restarted:
            return _RESUBMIT
        message = f"the task's worker died each time it ran ({exc}); the scheduler's allowed-failures bound was reached"
        return _failure_row(task, versions[task.scenario], "KilledWorker", message)
    return _failure_row(task, versions[task.scenario], type(exc).__name__ or "Exception", str(exc) or repr(exc))


#: Seconds to fetch a finished row before taking it for lost.
_FETCH_TIMEOUT_S = 60.0
