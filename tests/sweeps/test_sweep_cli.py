"""`vsdrake sweep` / `vsdrake report` as commands: Ctrl-C and resume, --scheduler, bad input."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from sweep_helpers import free_port, write

from vsdrake import cli
from vsdrake.sweeps import store

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def env():
    from vsdrake.sweeps.version import ENV_OVERRIDE, hashed_version

    e = dict(os.environ)
    e.setdefault(ENV_OVERRIDE, f"{hashed_version()}-pinned")  # the tree may be edited while the tests run
    e["PYTHONPATH"] = os.pathsep.join([str(HERE), e.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return e


def vsdrake(*args):
    return [sys.executable, "-m", "vsdrake", *map(str, args)]


SEARCH_40 = {
    "scenario": "camera-search",
    "seed": 9,
    "samples": 20,
    "base": {"field": "random", "energy_bound": 20.0, "energy_threshold": 2.0},
    "parameters": {"k_est": [5, 50]},
    "metrics": ["reached_global_minimum", "iterations"],
}


@pytest.mark.slow
def test_ctrl_c_keeps_finished_rows_and_the_same_command_resumes(tmp_path):
    sweep = write(tmp_path, "search", SEARCH_40)
    out = tmp_path / "out"
    cmd = vsdrake("sweep", sweep, "--out", out, "--workers", 2, "--progress", "log")
    # its own session: SIGINT to the process group, as a terminal's Ctrl-C (the cluster's workers get it too)
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        text=True,
    )
    try:
        deadline = time.monotonic() + 180
        while len(store.finished_keys(out)) < 4 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        output, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, output
    assert "sweep interrupted" in output and "re-run the same command to finish" in output
    kept = {p.stem: pq.read_table(p).column("finished_at")[0].as_py() for p in (out / "rows").glob("*.parquet")}
    assert 4 <= len(kept) < 40, output
    assert not [p for p in (out / "rows").iterdir() if not p.name.endswith(".parquet")]  # no half-written files

    done = subprocess.run(cmd, cwd=tmp_path, env=env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{len(kept)} of 40 task(s) already done" in done.stderr
    assert f"sweep finished: {40 - len(kept)} run now" in done.stdout
    keys = [t["key"] for t in store.read_manifest(out)["tasks"]]
    df = store.read_rows(out)
    assert len(df) == 40 and df["task_key"].is_unique and set(df["task_key"]) == set(keys)  # none missing, none twice
    for path in (out / "rows").glob("*.parquet"):
        assert pq.read_table(path).column("task_key")[0].as_py() == path.stem
    for key, stamp in kept.items():  # finished rows were kept, not recomputed
        assert df.loc[df["task_key"] == key, "finished_at"].iloc[0] == stamp
    assert (df["status"] == "ok").all()


@pytest.mark.slow
def test_scheduler_option_runs_on_a_separately_started_dask_cluster(tmp_path):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        cwd=tmp_path,
        env=env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "dask",
            "worker",
            address,
            "--nthreads",
            "1",
            "--nworkers",
            "1",
            "--no-dashboard",
            "--death-timeout",
            "60",
        ],
        cwd=tmp_path,
        env=env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        sweep = write(
            tmp_path,
            "remote",
            {
                "scenario": "python:vsdrake_sweep_fixtures:quadratic",
                "parameters": {"x": [0.0, 0.5, 1.0, 1.5]},
                "metrics": ["y"],
            },
        )
        out = tmp_path / "out"
        r = subprocess.run(
            vsdrake("sweep", sweep, "--out", out, "--scheduler", address, "--workers", 1, "--connect-timeout", 60),
            cwd=tmp_path,
            env=env(),
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stdout + r.stderr
        assert f"1 worker(s) ready (scheduler {address})" in r.stderr
        df = store.read_rows(out)
        assert len(df) == 4 and (df["status"] == "ok").all()
        from distributed import Client

        with Client(address, timeout=30) as c:
            worker_pids = set(c.run(os.getpid).values())
        assert {int(w.rsplit(":", 1)[1]) for w in df["worker"]} <= worker_pids  # ran on the dask worker
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()


@pytest.mark.parametrize(
    "data, match",
    [
        ("scenario: [unclosed\n", r"not valid YAML"),
        (
            {"scenario": "tool-scenario-1", "parameter": {"zeta": [1.0]}},
            r"unknown key\(s\) \['parameter'\]; valid keys are",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta_typo": [1.0]}},
            r"unknown parameter\(s\) \['zeta_typo'\] for tool-scenario-1; valid names are \['X_TTe_target', ",
        ),
        (
            {"scenario": "tool-scenario-1", "parameters": {"zeta": {"grid": {"start": 1.0, "stop": 2.0, "num": 0}}}},
            r"parameters\.zeta\.grid: empty grid: num must be >= 1; got 0",
        ),
        ({"scenario": "tool-scenario-1", "parameters": {"zeta": []}}, r"parameters\.zeta: empty grid"),
    ],
)
def test_bad_sweep_files_exit_2_with_a_message_and_write_nothing(tmp_path, capsys, data, match):
    path = tmp_path / "bad.yaml"
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        cli.main(["sweep", str(path), "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("vsdrake sweep: error: ")
    import re

    assert re.search(match, err), err
    assert not out.exists()


def test_unreachable_scheduler_exits_2_and_writes_nothing(tmp_path, capsys):
    sweep = write(tmp_path, "ok", {"scenario": "python:vsdrake_sweep_fixtures:quadratic", "parameters": {"x": [1.0]}})
    out = tmp_path / "out"
    address = f"tcp://127.0.0.1:{free_port()}"  # nothing listens there
    with pytest.raises(SystemExit) as exc:
        cli.main(["sweep", str(sweep), "--out", str(out), "--scheduler", address, "--connect-timeout", "1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"vsdrake sweep: error: cannot connect to the Dask scheduler at '{address}'" in err
    assert not out.exists()
    with pytest.raises(SystemExit):
        cli.main(["sweep", str(sweep), "--out", str(out), "--scheduler", "not-an-address", "--connect-timeout", "1"])
    assert "cannot connect to the Dask scheduler at 'not-an-address'" in capsys.readouterr().err
    assert not out.exists()


def test_a_directory_of_another_sweep_or_of_other_files_is_refused(tmp_path, capsys):
    sweep = write(tmp_path, "mine", {"scenario": "python:vsdrake_sweep_fixtures:quadratic", "parameters": {"x": [1.0]}})
    other = tmp_path / "other"
    store.write_manifest(other, {"sweep": "theirs", "tasks": [], "n_tasks": 0})
    before = sorted(p.name for p in other.iterdir())
    with pytest.raises(SystemExit):
        cli.main(["sweep", str(sweep), "--out", str(other)])
    assert "holds sweep 'theirs', not 'mine'; choose another directory" in capsys.readouterr().err
    assert sorted(p.name for p in other.iterdir()) == before
    stuff = tmp_path / "stuff"
    stuff.mkdir()
    (stuff / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit):
        cli.main(["sweep", str(sweep), "--out", str(stuff)])
    assert "is not empty and holds no sweep (manifest.json is missing)" in capsys.readouterr().err
    assert [p.name for p in stuff.iterdir()] == ["notes.txt"]


def test_dry_run_lists_tasks_and_writes_nothing(tmp_path, capsys):
    sweep = write(tmp_path, "dry", {"scenario": "camera-search", "samples": 2, "parameters": {"k_est": [1, 5]}})
    assert cli.main(["sweep", str(sweep), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("dry: 4 task(s) of camera-search") and out.count("seed=") == 4
    assert not (tmp_path / "out").exists()


def test_commands_are_listed():
    assert {"sweep", "report"} <= set(cli.SUBCOMMANDS)
