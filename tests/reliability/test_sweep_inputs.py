"""Hostile sweep input (issue 14): python targets, huge grids, timeouts out of bounds, non-Dask endpoints, a damaged
manifest, a second writer. None of these needs a Dask cluster: each is refused before one would start."""

import http.server
import json
import os
import socket
import sys
import threading
import time
import tracemalloc
from pathlib import Path

import pytest
import yaml

from vsdrake import cli
from vsdrake.sweeps import store
from vsdrake.sweeps.report import write_report
from vsdrake.sweeps.runner import _manifest, run_sweep
from vsdrake.sweeps.spec import ALLOW_PYTHON_ENV, SweepError, expand, load_sweep, sweep_from_dict
from vsdrake.sweeps.targets import get_target
from vsdrake.sweeps.task import run_task

SWEEP_TESTS = Path(__file__).resolve().parents[1] / "sweeps"
if str(SWEEP_TESTS) not in sys.path:
    sys.path.insert(0, str(SWEEP_TESTS))  # vsdrake_sweep_fixtures

from sweep_helpers import free_port, write  # noqa: E402

QUADRATIC = "python:vsdrake_sweep_fixtures:quadratic"


@pytest.fixture
def allow_fixtures(monkeypatch):
    monkeypatch.setenv(ALLOW_PYTHON_ENV, "vsdrake_sweep_fixtures")


# -- 3. a sweep file can run arbitrary code --------------------------------------------------------------------
def test_python_target_needs_allow_list(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(ALLOW_PYTHON_ENV, raising=False)
    # a module that would announce its import by creating a file: the check happens before any import
    marker = tmp_path / "imported"
    (tmp_path / "vsdrake_probe_module.py").write_text(
        f"from pathlib import Path\nPath({str(marker)!r}).write_text('imported')\n\ndef f(x: float = 0.0):\n"
        "    return {'y': x}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    probe = {"scenario": "python:vsdrake_probe_module:f", "parameters": {"x": [1.0]}}
    with pytest.raises(SweepError, match=r"is code execution: a python: target imports module 'vsdrake_probe_module'"):
        sweep_from_dict(probe)
    with pytest.raises(SweepError, match=rf"pass --allow-python .* or list the module in {ALLOW_PYTHON_ENV}"):
        load_sweep(write(tmp_path, "probe", probe))
    studies = {"scenario": "camera-search", "studies": [{"name": "a", "scenario": probe["scenario"]}]}
    with pytest.raises(SweepError, match=r"code execution"):
        sweep_from_dict(studies)  # a study's scenario is checked too
    assert not marker.exists() and "vsdrake_probe_module" not in sys.modules

    # python:os:system with a shell command: refused by the CLI (exit 2), the command never runs
    touched = tmp_path / "touched"
    evil = write(
        tmp_path,
        "evil",
        {"scenario": "python:os:system", "parameters": {"command": [f"touch {touched}"]}},
    )
    out = tmp_path / "out"
    for argv in (["sweep", str(evil), "--out", str(out)], ["sweep", str(evil), "--out", str(out), "--dry-run"]):
        with pytest.raises(SystemExit) as exc:
            cli.main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "scenario 'python:os:system' is code execution" in err and "--allow-python" in err, err
    assert not touched.exists() and not out.exists()
    with pytest.raises(SweepError, match=r"code execution"):
        run_sweep(evil, out, progress="none")
    assert not touched.exists() and not out.exists()

    # allowed: by the flag (the API's allow_python), or by the module's name in the environment variable
    assert sweep_from_dict(probe, allow_python=True).scenario == probe["scenario"]
    assert marker.exists()  # now it was imported
    monkeypatch.setenv(ALLOW_PYTHON_ENV, "json, vsdrake_sweep_fixtures")
    assert (
        load_sweep(write(tmp_path, "quad", {"scenario": QUADRATIC, "parameters": {"x": [1.0]}})).scenario == QUADRATIC
    )
    with pytest.raises(SweepError, match=r"code execution"):  # a listed name allows that module only
        sweep_from_dict({"scenario": "python:os:system", "parameters": {"command": ["true"]}})
    q = write(tmp_path, "q", {"scenario": QUADRATIC, "parameters": {"x": [1.0]}})
    assert cli.main(["sweep", str(q), "--out", str(out), "--dry-run"]) == 0
    monkeypatch.delenv(ALLOW_PYTHON_ENV)
    q = write(tmp_path, "q2", {"scenario": QUADRATIC, "parameters": {"x": [1.0, 2.0]}})
    assert cli.main(["sweep", str(q), "--out", str(out), "--dry-run", "--allow-python"]) == 0
    assert "q2: 2 task(s) of python:vsdrake_sweep_fixtures:quadratic" in capsys.readouterr().out
    with pytest.raises(SweepError, match=r"expected python:package\.module:function"):  # malformed: never imported
        sweep_from_dict({"scenario": "python:os:system:extra"}, allow_python=True)


# -- 6. huge grids -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "parameters, samples, match",
    [
        (
            {n: {"grid": {"start": 0.0, "stop": 1.0, "num": 1000}} for n in ("k_est", "k_sd", "energy_threshold")},
            1,
            r"the sweep expands to 1000000000 tasks \(parameters: 1000000000\), more than the limit of 1000000",
        ),
        (
            {"k_est": {"grid": {"start": 0.0, "stop": 1e12, "step": 1.0}}},
            1,
            r"parameters\.k_est\.grid: step 1\.0 from 0\.0 to 1000000000000\.0 makes a grid of 1000000000001 points, "
            r"more than the limit of 1000000 tasks",
        ),
        (
            {"k_est": {"grid": {"start": 0.0, "stop": 1.0, "num": 10**9}}},
            1,
            r"num = 1000000000 makes a grid of 1000000000 points, more than the limit of 1000000",
        ),
        ({"k_est": [1.0, 2.0]}, 10**12, r"samples must be between 1 and 1000000 \(the task limit\); got 1000000000000"),
        (
            {"k_est": {"grid": {"start": 0.0, "stop": 1.0, "num": 1000}}, "k_sd": {"uniform": [1.0, 2.0]}},
            10_000,
            r"the sweep expands to 10000000 tasks .*more than the limit of 1000000",
        ),
    ],
)
def test_huge_grid_refused_before_expansion(parameters, samples, match):
    tracemalloc.start()
    try:
        with pytest.raises(SweepError, match=match):
            expand(sweep_from_dict({"scenario": "camera-search", "samples": samples, "parameters": parameters}), "v")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20e6, peak  # refused from the axis lengths: no grid or task list was built (10^9 floats = 8 GB)


def test_grid_count_needs_no_array():
    from vsdrake.sweeps.spec import GridSpec

    for grid in (GridSpec(0.5, 1.3, step=0.1), GridSpec(1.0, 0.0, step=-0.25), GridSpec(1.0, 100.0, num=3, log=True)):
        assert grid.count() == len(grid.points())
    assert GridSpec(0.0, 999_999.0, step=1.0).count() == 1_000_000  # at the limit: allowed


# -- 4 and 8. bounded timeouts ---------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [-1, 0, float("nan"), float("inf"), 3601, "1-1.0"])
def test_connect_timeout_bounds(tmp_path, capsys, value, allow_fixtures):
    sweep = write(tmp_path, "ok", {"scenario": QUADRATIC, "parameters": {"x": [1.0]}})
    with pytest.raises(SweepError, match=r"--connect-timeout must be a number of seconds > 0 and <= 3600; got "):
        run_sweep(sweep, tmp_path / "out", scheduler="tcp://127.0.0.1:1", connect_timeout=value)
    if not isinstance(value, str):
        with pytest.raises(SystemExit) as exc:
            cli.main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--connect-timeout", str(value)])
        assert exc.value.code == 2
        assert "--connect-timeout must be a number of seconds > 0 and <= 3600" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", [-5, 0, 86401, float("nan")])
def test_task_timeout_bounds(tmp_path, capsys, value, allow_fixtures):
    sweep = write(tmp_path, "ok", {"scenario": QUADRATIC, "parameters": {"x": [1.0]}})
    with pytest.raises(SystemExit) as exc:
        cli.main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--task-timeout", str(value)])
    assert exc.value.code == 2
    assert "--task-timeout must be a number of seconds > 0 and <= 86400" in capsys.readouterr().err
    # NaN is refused by the loader's finite-number check first (vsdrake.config), the rest by the bound
    match = (
        r"task_timeout_s: expected a finite number"
        if value != value
        else r"task_timeout_s must be a number of seconds > 0 and <= 86400"
    )
    with pytest.raises(SweepError, match=match):
        sweep_from_dict({"scenario": QUADRATIC, "task_timeout_s": value})
    assert not (tmp_path / "out").exists()


# -- 4. a non-Dask endpoint ------------------------------------------------------------------------------------
class _Silent:
    """Accepts TCP connections and never sends a byte."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.conns = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)

    def close(self):
        self.sock.close()
        for c in self.conns:
            c.close()


class _Http(http.server.BaseHTTPRequestHandler):
    def do_GET(self):
        self.send_response(200)
        self.end_headers()
        self.wfile.write(b"hello")

    do_HEAD = do_GET

    def log_message(self, *args):
        pass


def _refused_within(tmp_path, address, timeout):
    sweep = write(tmp_path, "ok", {"scenario": QUADRATIC, "parameters": {"x": [1.0]}})
    box = {}

    def attempt():
        try:
            run_sweep(sweep, tmp_path / "out", scheduler=address, connect_timeout=timeout, progress="none")
        except BaseException as e:  # noqa: BLE001
            box["error"] = e

    thread = threading.Thread(target=attempt, daemon=True)
    thread.start()
    thread.join(120)  # a hang cap only: the refusal comes within the timeout
    assert not thread.is_alive(), f"run_sweep still waits on {address}"
    assert not (tmp_path / "out").exists()
    return box.get("error")


def test_non_dask_endpoint_refused_by_name(tmp_path, allow_fixtures):
    silent = _Silent()
    try:
        error = _refused_within(tmp_path, silent.address, 1.5)
    finally:
        silent.close()
    assert isinstance(error, SweepError), error
    assert str(error).startswith(
        f"{silent.address} is not a Dask scheduler: it accepted the connection but sent nothing within 1.5 s"
    ), error

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Http)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    address = f"tcp://127.0.0.1:{server.server_address[1]}"
    try:
        error = _refused_within(tmp_path, address, 2.0)
    finally:
        server.shutdown()
        server.server_close()
    assert isinstance(error, SweepError), error
    assert str(error).startswith(f"{address} is not a Dask scheduler: it answered like an HTTP server ('HTTP/1.")

    # one that speaks first, as a banner: HTTP/1.1 200 OK at once (the endpoint); read no further
    banner = socket.create_server(("127.0.0.1", 0))

    def answer():
        conn, _ = banner.accept()
        conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 0\r\n\r\n")
        time.sleep(5)
        conn.close()

    threading.Thread(target=answer, daemon=True).start()
    address = f"tcp://127.0.0.1:{banner.getsockname()[1]}"
    try:
        error = _refused_within(tmp_path, address, 2.0)
    finally:
        banner.close()
    assert isinstance(error, SweepError)
    assert "is not a Dask scheduler: it answered like an HTTP server ('HTTP/1.1 200 OK')" in str(error)

    # nothing listening, and no address at all, are still "cannot connect"
    error = _refused_within(tmp_path, f"tcp://127.0.0.1:{free_port()}", 0.5)
    assert isinstance(error, SweepError) and "cannot connect to the Dask scheduler at 'tcp://127.0.0.1:" in str(error)
    error = _refused_within(tmp_path, "not-an-address", 0.5)
    assert isinstance(error, SweepError) and "cannot connect to the Dask scheduler at 'not-an-address'" in str(error)


def test_handshake_check_accepts_dask_frames_only():
    import struct

    from distributed.protocol.utils import pack_frames

    from vsdrake.sweeps.runner import _handshake_problem

    body = pack_frames([b"\x83\xabcompression\xc0\xa6python\x93\x03\x0b\x07\xafpickle-protocol\x05"])
    assert _handshake_problem(struct.pack("<Q", len(body)) + body) is None
    assert "HTTP server" in _handshake_problem(b"HTTP/1.1 400 Bad Request\r\n\r\n")
    assert "not a Dask message header" in _handshake_problem(b"-ERR unknown command 'x'\r\n")
    assert "announces" in _handshake_problem((struct.pack("<Q", len(body)) + body)[:30])


# -- 7. a damaged manifest -------------------------------------------------------------------------------------
def _finished_sweep_dir(out, data):
    """A sweep directory with every row written (tasks run in this process, as test_sweep_report does)."""
    sweep = sweep_from_dict(data, allow_python=True)
    tasks = expand(sweep)
    version = get_target(data["scenario"]).code_version()
    out.mkdir(parents=True)
    (out / store.SWEEP_COPY).write_text(yaml.safe_dump(data))
    store.write_manifest(out, _manifest(sweep, tasks, {data["scenario"]: version}, None))
    for t in tasks:
        row = run_task(t.payload(version))
        row["finished_at"] = "2026-01-01T00:00:00"
        store.write_row(out, row)
    return tasks


def test_truncated_manifest_names_file(tmp_path, allow_fixtures):
    data = {"name": "quad", "scenario": QUADRATIC, "parameters": {"x": [0.0, 0.5, 1.0]}, "metrics": ["y"]}
    out = tmp_path / "quad"
    tasks = _finished_sweep_dir(out, data)
    manifest = out / store.MANIFEST
    text = manifest.read_text()
    manifest.write_text(text[: len(text) // 2])
    sweep = write(tmp_path, "quad", data)
    message = rf"{manifest} is damaged \(JSONDecodeError: .*\): delete it and re-run the sweep command"
    with pytest.raises(SweepError, match=message):
        run_sweep(sweep, out, progress="none")
    with pytest.raises(SweepError, match=message):
        write_report(out)
    manifest.write_text(json.dumps(["not", "a", "manifest"]))
    with pytest.raises(SweepError, match=rf"{manifest} is damaged \(a JSON list without a task list"):
        write_report(out)
    # as the message says: delete it and re-run; every row is reused (no cluster: nothing is left to run)
    manifest.unlink()
    result = run_sweep(sweep, out, progress="none")
    assert (result.total, result.skipped, result.ran) == (3, 3, 0)
    assert [t["key"] for t in store.read_manifest(out)["tasks"]] == [t.key for t in tasks]
    assert write_report(out).finished == 3


# -- 2. two writers into one directory -------------------------------------------------------------------------
def test_second_writer_is_refused(tmp_path, allow_fixtures):
    sweep = write(tmp_path, "mine", {"scenario": QUADRATIC, "parameters": {"x": [1.0]}})
    out = tmp_path / "out"
    with store.OutLock(out):
        assert (out / store.LOCK).read_text().strip() == str(os.getpid())
        t0 = time.monotonic()
        # refused at once: before the scheduler (which would take the whole connect timeout to fail) is tried
        with pytest.raises(
            SweepError,
            match=rf"--out {out} is in use by another sweep \(pid {os.getpid()} holds {out / store.LOCK}\); "
            "wait until it finishes or choose another directory",
        ):
            run_sweep(sweep, out, scheduler=f"tcp://127.0.0.1:{free_port()}", connect_timeout=60, progress="none")
        assert time.monotonic() - t0 < 50  # a hang cap: it did not wait for the connect timeout
        with pytest.raises(SweepError, match=r"is in use by another sweep"):
            with store.OutLock(out):
                pass
    assert not out.exists()  # the lock made the directory; nothing else was written, so it is gone again
    # a directory that holds another sweep's files is left exactly as it was by a refused run
    other = tmp_path / "other"
    store.write_manifest(other, {"sweep": "theirs", "tasks": [], "n_tasks": 0})
    with pytest.raises(SweepError, match=r"holds sweep 'theirs'"):
        run_sweep(sweep, other, progress="none")
    assert sorted(p.name for p in other.iterdir()) == [store.MANIFEST]
