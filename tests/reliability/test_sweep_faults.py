"""Faults during a sweep (issue 14) on one real two-worker LocalCluster: a result lost with its worker, a hung task,
damaged row files, a wrong metrics list, two writers into one directory."""

import io
import logging
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import dask
import pyarrow.parquet as pq
import pytest

from vsdrake.sweeps import runner, store
from vsdrake.sweeps.report import write_report
from vsdrake.sweeps.runner import _RESUBMIT, _collect, _pending, _probe_scheduler, run_sweep
from vsdrake.sweeps.spec import SweepError, Task, load_sweep
from vsdrake.sweeps.task import TASK_TIMEOUT

SWEEP_TESTS = Path(__file__).resolve().parents[1] / "sweeps"
if str(SWEEP_TESTS) not in sys.path:
    sys.path.insert(0, str(SWEEP_TESTS))  # vsdrake_sweep_fixtures, for this process and the cluster's workers

from sweep_helpers import local_cluster, write  # noqa: E402

pytestmark = pytest.mark.slow

QUADRATIC = "python:vsdrake_sweep_fixtures:quadratic"


@pytest.fixture(scope="module")
def client():
    with local_cluster(allowed_failures=1, silence=logging.CRITICAL) as c:  # the issue's `retries: 1`
        yield c


def in_thread(fn, cap_s=240):
    """fn() in a thread, joined with a generous hang cap; its result or exception."""
    box = {}

    def target():
        try:
            box["result"] = fn()
        except BaseException as e:  # noqa: BLE001
            box["error"] = e

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(cap_s)
    assert not thread.is_alive(), "the sweep hangs"
    if "error" in box:
        raise box["error"]
    return box["result"]


def check_rows(out, tasks):
    """Every task has exactly one valid row, and no failure row lacks its error."""
    df = store.read_rows(out)
    assert sorted(df["task_key"]) == sorted(t.key for t in tasks)
    for path in (out / store.ROWS).glob("*.parquet"):
        assert pq.read_table(path).column("task_key")[0].as_py() == path.stem
    failed = df[df["status"] != "ok"]
    assert failed["error_type"].notna().all() and not (failed["error_type"] == "NoneType").any()
    return df


# -- 1. a good task recorded as a failure ---------------------------------------------------------------------
class FakeFuture:
    def __init__(self, status, row=None, exc=None, then=None):
        self.status, self.row, self.exc, self.then = status, row, exc, then

    def result(self, timeout=None):
        if self.then is not None:  # lost while being fetched
            self.status = self.then
            raise RuntimeError("gone")
        return self.row

    def exception(self, timeout=None):
        return self.exc


def test_lost_future_is_retried_not_failed_unit():
    from distributed.scheduler import KilledWorker

    task = Task(key="k" * 24, scenario=QUADRATIC, kwargs={}, params={"x": 1.0}, metrics=None, sample=0, seed=None,
                studies=["main"])  # fmt: skip
    versions = {QUADRATIC: "v"}
    ok_row = {"task_key": task.key, "status": "ok"}
    assert _collect(FakeFuture("lost"), task, versions, KilledWorker) is _RESUBMIT
    assert _collect(FakeFuture("pending"), task, versions, KilledWorker) is _RESUBMIT
    assert _collect(FakeFuture("error", exc=None), task, versions, KilledWorker) is _RESUBMIT  # the NoneType
    assert _collect(FakeFuture("finished", then="lost"), task, versions, KilledWorker) is _RESUBMIT
    assert _collect(FakeFuture("finished", row=ok_row), task, versions, KilledWorker) is ok_row
    row = _collect(FakeFuture("error", exc=ArithmeticError("diverged")), task, versions, KilledWorker)
    assert (row["status"], row["error_type"], row["error_message"]) == ("failed", "ArithmeticError", "diverged")
    killed = KilledWorker("vsdrake-x", SimpleNamespace(address="tcp://127.0.0.1:1"), 1)
    row = _collect(FakeFuture("error", exc=killed), task, versions, KilledWorker)
    assert row["error_type"] == "KilledWorker" and "allowed-failures" in row["error_message"]
    # a KilledWorker on a worker this run restarted for a timeout is the restart's doing: run it again
    restarted = {"tcp://127.0.0.1:1"}
    assert _collect(FakeFuture("error", exc=killed), task, versions, KilledWorker, restarted) is _RESUBMIT


def test_lost_future_is_retried_not_failed(tmp_path, client, monkeypatch):
    """A worker dies after its task finished and before the client fetched the row: the task runs again."""
    marker = tmp_path / "pid"
    data = {
        "scenario": "python:vsdrake_sweep_fixtures:lost_once",
        "base": {"lose_at": 2.0, "marker": str(marker)},
        "parameters": {"x": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]},
        "metrics": ["y"],
    }
    sweep = write(tmp_path, "lost", data)
    seen = []
    real = runner._collect

    def slow_collect(fut, task, *args):
        if task.params["x"] == 2.0 and not seen:
            # a slow client: the row is finished on its worker, and that worker dies before it is fetched
            assert fut.status == "finished"
            os.kill(int(marker.read_text()), signal.SIGKILL)
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and fut.status == "finished":
                time.sleep(0.02)
            seen.append(fut.status)
        return real(fut, task, *args)

    monkeypatch.setattr(runner, "_collect", slow_collect)
    result = in_thread(lambda: run_sweep(sweep, tmp_path / "out", client=client, progress="none"))
    assert seen and seen[0] in ("lost", "pending"), seen  # the row was gone when the client came for it
    assert (result.ran, result.ok, result.failed, result.remaining) == (6, 6, 0, 0)
    df = check_rows(tmp_path / "out", load_and_expand(sweep))
    assert (df["status"] == "ok").all()
    assert df.loc[df["param.x"] == 2.0, "metric.y"].iloc[0] == 4.0
    client.wait_for_workers(2, timeout=60)


def load_and_expand(path):
    from vsdrake.sweeps.spec import expand

    return expand(load_sweep(path))


# -- 8. no per-task timeout -----------------------------------------------------------------------------------
def test_hung_task_times_out(tmp_path, client):
    data = {
        "scenario": QUADRATIC,
        "combine": "zip",
        "parameters": {"x": [0.0, 0.5, 1.0, 1.5, 2.0, 2.5], "sleep_s": [0.3, 0.3, 600.0, 0.3, 0.3, 0.3]},
        "metrics": ["y"],
        "task_timeout_s": 3,
    }
    sweep = write(tmp_path, "hung", data)
    client.wait_for_workers(2, timeout=600)  # a hang cap: returns as soon as both are up
    pids = set(client.run(os.getpid).values())
    stream = io.StringIO()
    # The hung worker's restart takes over 4 s after the scheduler drops it (the nanny waits 4 s for the hung
    # process to close, then kills it and starts a new one). A LocalCluster closes the nanny of a worker that is not
    # back within distributed.deploy.lost-worker-timeout (15 s; on a loaded machine the restart took longer, and the
    # worker never came back): with 1 s here, that happens on every run unless the sweep keeps lost workers.
    with dask.config.set({"distributed.deploy.lost-worker-timeout": "1s"}):
        result = in_thread(
            lambda: run_sweep(sweep, tmp_path / "out", client=client, progress="none", stream=stream), cap_s=600
        )
    assert (result.ran, result.ok, result.failed) == (6, 5, 1), stream.getvalue()
    (failure,) = result.failures
    assert failure["params"]["x"] == 1.0 and failure["error_type"] == TASK_TIMEOUT
    message = failure["error_message"]
    assert "the task ran longer than the task timeout of 3 s" in message
    if "its worker process was restarted" not in message:
        # a machine so loaded that the new process did not register within the runner's restart wait: the row
        # says the restart is pending (never that it is done), and the nanny still brings the worker back
        assert "the restart of its worker process is still pending" in message, message
        client.wait_for_workers(2, timeout=600)
    tasks = load_and_expand(sweep)
    df = check_rows(tmp_path / "out", tasks)
    assert (df["status"] == "ok").sum() == 5  # the tasks queued on the restarted worker ran elsewhere, not failed
    # no waiting: a row that says restarted was written once the new process was up
    now = set(client.run(os.getpid).values())
    assert len(now) == 2 and len(pids & now) == 1, (pids, now)  # that one worker process was replaced
    # a timeout is a failure: the report counts it, --retry-failed runs it again
    assert write_report(tmp_path / "out").failed == 1
    (again,) = _pending(tmp_path / "out", tasks, retry_failed=True)
    assert again.params["x"] == 1.0
    assert _pending(tmp_path / "out", tasks, retry_failed=False) == []


class FakeRestartClient:
    """scheduler_info answers from ``views`` in turn (the last one repeats); restart_workers returns ``status``."""

    def __init__(self, views, status="OK", error=None):
        self.views, self.status, self.error, self.asked = list(views), status, error, []

    def scheduler_info(self, n_workers=-1):
        view = self.views.pop(0) if len(self.views) > 1 else self.views[0]
        return {"workers": {a: {"nanny": n, "status": s} for a, (n, s) in view.items()}}

    def restart_workers(self, workers, timeout=None, raise_for_error=True):
        self.asked.append((workers, timeout, raise_for_error))
        if self.error is not None:
            raise self.error
        return {w: self.status for w in workers}


def test_restart_is_claimed_only_once_the_new_process_is_up_unit():
    old, other, new = "tcp://h:1", "tcp://h:2", "tcp://h:3"
    before = {old: ("tcp://n:1", "running"), other: ("tcp://n:2", "running")}
    # the scheduler said OK while the old worker was still listed (and then gone before the new one registered)
    views = [before, before, {other: before[other]}, {other: before[other], new: ("tcp://n:1", "running")}]
    fake = FakeRestartClient(views)
    assert runner._restart_worker(fake, old, 30.0) == f"its worker process was restarted (now {new})"
    assert fake.asked == [([old], 30.0, False)]
    # not back within the wait: pending, with the nanny named; never "was restarted"
    fake = FakeRestartClient([before, {other: before[other]}], status="timed out")
    message = runner._restart_worker(fake, old, 0.3)
    assert message.startswith("the restart of its worker process is still pending: its nanny tcp://n:1 had not")
    assert "(restart: timed out)" in message and "was restarted" not in message
    # a worker from another nanny joining does not count
    fake = FakeRestartClient([before, {other: before[other], new: ("tcp://n:9", "running")}])
    assert "still pending" in runner._restart_worker(fake, old, 0.3)
    # the old process still registered, a worker that left already, a scheduler that refuses
    fake = FakeRestartClient([before], status="timed out")
    assert runner._restart_worker(fake, old, 0.3).startswith("its worker could not be restarted (still registered")
    fake = FakeRestartClient([{other: before[other]}])
    assert runner._restart_worker(fake, old, 0.3) == "its worker could not be restarted (it had left the cluster)"
    assert fake.asked == []
    fake = FakeRestartClient([{old: (None, "running")}], status="removed")  # an older distributed removes it
    assert runner._restart_worker(fake, old, 0.3) == (
        "its worker runs without a nanny and cannot be restarted (restart: removed)"
    )
    fake = FakeRestartClient([before], error=ValueError("Restarting workers requires a nanny"))
    assert runner._restart_worker(fake, old, 0.3) == (
        "its worker could not be restarted (ValueError: Restarting workers requires a nanny)"
    )


def test_sweeps_keep_lost_workers_unit():
    key = "distributed.deploy.lost-worker-timeout"
    with dask.config.set({key: "2s"}):
        with runner._keep_lost_workers():
            assert dask.config.get(key) == f"{runner._LOST_WORKER_TIMEOUT_S:g}s"
            with runner._keep_lost_workers():  # a second sweep in this process
                pass
            assert dask.config.get(key) == f"{runner._LOST_WORKER_TIMEOUT_S:g}s"  # the first one still runs
        assert dask.config.get(key) == "2s"
        with dask.config.set({key: "2h"}), runner._keep_lost_workers():
            assert dask.config.get(key) == "2h"  # a longer one is kept


# -- 7. damaged output ----------------------------------------------------------------------------------------
def test_truncated_row_is_redone(tmp_path, client):
    data = {"scenario": QUADRATIC, "parameters": {"x": [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]}, "metrics": ["y"]}
    sweep = write(tmp_path, "rows", data)
    out = tmp_path / "out"
    assert run_sweep(sweep, out, client=client, progress="none").ok == 6
    tasks = load_and_expand(sweep)
    truncated, foreign, legacy = (store.row_path(out, t.key) for t in tasks[:3])
    truncated.write_bytes(truncated.read_bytes()[: truncated.stat().st_size // 2])  # a copy cut short
    shutil.copyfile(store.row_path(out, tasks[5].key), foreign)  # another task's row under this name
    row = pq.read_table(legacy).to_pylist()[0]  # the failure row of issue 14's bug: error_type NoneType
    store.write_row(out, dict(row, status="failed", error_type="NoneType", error_message="None"))
    # the report still works (the unreadable row is left out, with a warning) ...
    with pytest.warns(
        UserWarning, match=r"2 row file\(s\) in .* cannot be read \(or hold another task.s row\) and are left out"
    ):
        assert write_report(out).finished == 4  # the truncated and the foreign one are left out
    # ... and so does --retry-failed; the resume moves all three aside and runs their tasks again
    stream = io.StringIO()
    again = run_sweep(sweep, out, client=client, progress="none", stream=stream, retry_failed=True)
    assert (again.skipped, again.ran, again.ok) == (3, 3, 3), stream.getvalue()
    warning = stream.getvalue()
    assert "warning: 3 damaged row file(s) moved to" in warning and "cannot be read as a row (ArrowInvalid" in warning
    assert f"holds task_key {tasks[5].key!r}" in warning and "records a failure without an error" in warning
    damaged = sorted(p.name.split(".")[0] for p in (out / store.ROWS / store.DAMAGED).iterdir())
    assert damaged == sorted(t.key for t in tasks[:3])
    df = check_rows(out, tasks)
    assert (df["status"] == "ok").all()
    report = write_report(out)
    assert (report.finished, report.failed) == (6, 0)
    assert run_sweep(sweep, out, client=client, progress="none").skipped == 6


def test_bad_metric_writes_nothing(tmp_path, client):
    bad = {"name": "metric", "scenario": QUADRATIC, "parameters": {"x": [0.0, 1.0, 2.0]}, "metrics": ["y", "nope"]}
    new = tmp_path / "new"
    with pytest.raises(SweepError, match=r"metric 'nope' is not in the results; .*fix the sweep's metrics list"):
        in_thread(lambda: run_sweep(write(tmp_path, "bad", bad), new, client=client, progress="none"))
    assert not new.exists()  # no manifest, no sweep.yaml, no rows, not even the directory
    # a directory holding this sweep's earlier run is left as it was
    old = tmp_path / "old"
    good = dict(bad, metrics=["y"])
    assert run_sweep(write(tmp_path, "good", good), old, client=client, progress="none").ok == 3
    before = {p.relative_to(old): p.read_bytes() for p in old.rglob("*") if p.is_file()}
    with pytest.raises(SweepError, match=r"metric 'nope' is not in the results"):
        in_thread(lambda: run_sweep(write(tmp_path, "bad", bad), old, client=client, progress="none"))
    assert {p.relative_to(old): p.read_bytes() for p in old.rglob("*") if p.is_file()} == before


# -- 2. two sweeps into one --out -----------------------------------------------------------------------------
def test_second_writer_is_refused_while_a_sweep_runs(tmp_path, client):
    out = tmp_path / "out"
    a = write(tmp_path, "a", {"scenario": QUADRATIC, "parameters": {"x": [0.0, 1.0, 2.0, 3.0], "sleep_s": [0.3]}})
    b = write(tmp_path, "b", {"scenario": QUADRATIC, "parameters": {"x": [5.0, 6.0]}})
    box = {}
    thread = threading.Thread(target=lambda: box.update(a=run_sweep(a, out, client=client, progress="none")))
    thread.start()
    deadline = time.monotonic() + 60
    while not (out / store.LOCK).is_file() and time.monotonic() < deadline:
        time.sleep(0.01)
    try:
        with pytest.raises(SweepError, match=rf"--out {out} is in use by another sweep \(pid {os.getpid()} holds"):
            run_sweep(b, out, client=client, progress="none")
    finally:
        thread.join(240)
    assert box["a"].ok == 4
    assert store.read_manifest(out)["sweep"] == "a"
    check_rows(out, load_and_expand(a))  # all of a's rows, none of b's
    assert not (out / store.LOCK).exists()
    with pytest.raises(SweepError, match=r"holds sweep 'a', not 'b'"):
        run_sweep(b, out, client=client, progress="none")


# -- 4. the probe lets a Dask scheduler through ---------------------------------------------------------------
def test_probe_accepts_a_dask_scheduler(client):
    _probe_scheduler(client.scheduler.address, 5.0)  # no exception
    c, cluster = runner._connect(client.scheduler.address, None, 1, 5.0)
    try:
        assert cluster is None and c.scheduler.address == client.scheduler.address
    finally:
        c.close()
