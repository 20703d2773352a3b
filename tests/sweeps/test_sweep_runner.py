"""Sweeps on a real two-worker LocalCluster: determinism, failure rows, a killed worker, resume."""

import os
import signal
import threading
import time

import pyarrow.parquet as pq
import pytest
from sweep_helpers import local_cluster, write

from vsdrake.sweeps import store
from vsdrake.sweeps.runner import run_sweep
from vsdrake.sweeps.spec import SweepError
from vsdrake.sweeps.task import RUN_INFO_COLUMNS

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def client():
    with local_cluster() as c:
        yield c


MIXED = {
    # 8 seeded camera searches (random noise fields) + 8 short tool runs with the true L2 varied
    "seed": 5,
    "scenario": "camera-search",
    "studies": [
        {
            "name": "search",
            "samples": 4,
            "base": {"field": "random", "energy_bound": 20.0, "energy_threshold": 2.0},
            "parameters": {"k_est": [5, 50]},
            "metrics": ["reached_global_minimum", "iterations", "energy_used_ws", "avg_dis_new_m"],
        },
        {
            "name": "tool",
            "scenario": "tool-scenario-1",
            "base": {"duration": 0.1},
            "parameters": {"plant_tool_robot_scale.L2": {"grid": {"start": 0.6, "stop": 1.3, "step": 0.1}}},
            "metrics": [
                "steady_state_error_x_pct",
                "final_position_error_mm",
                "final_orientation_error_deg",
                "overshoot_pct",
                "stable",
            ],
        },
    ],
}


def rows_without_run_info(out):
    tables = {}
    for path in sorted((out / store.ROWS).glob("*.parquet")):
        t = pq.read_table(path)
        tables[path.stem] = t.drop_columns([c for c in RUN_INFO_COLUMNS if c in t.column_names])
    return tables


def test_a_sweep_run_twice_gives_identical_parquet_content(tmp_path, client):
    sweep = write(tmp_path, "mixed", MIXED)
    a = run_sweep(sweep, tmp_path / "a", client=client, progress="none")
    b = run_sweep(sweep, tmp_path / "b", client=client, progress="none")
    assert (a.total, a.ran, a.ok, a.failed) == (16, 16, 16, 0)
    assert (b.ran, b.ok) == (16, 16)
    ta, tb = rows_without_run_info(tmp_path / "a"), rows_without_run_info(tmp_path / "b")
    assert sorted(ta) == sorted(tb) == sorted(t["key"] for t in store.read_manifest(tmp_path / "a")["tasks"])
    for key in ta:
        assert ta[key].equals(tb[key]), key  # every metric bit for bit, same seeds, same parameters
    # the rows vary (the comparison is not of constants): seeds, iterations and errors differ between tasks
    df = store.read_rows(tmp_path / "a")
    search = df[df["scenario"] == "camera-search"]
    assert search["seed"].nunique() == 4 and search["metric.iterations"].nunique() > 1
    tool = df[df["scenario"] == "tool-scenario-1"].sort_values("param.plant_tool_robot_scale.L2")
    assert tool["metric.steady_state_error_x_pct"].nunique() == 8
    assert tool["param.plant_tool_robot_scale.L2"].tolist() == [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]


def test_a_failing_task_is_a_row_and_the_others_finish(tmp_path, client):
    sweep = write(
        tmp_path,
        "camera",
        {
            "scenario": "visual-scenario-1",
            "base": {"duration": 0.1},
            "parameters": {
                "scene.camera.position": [[1.6, 0.0, 1.45], [1.6, 0.0, 1.40], [0.2, 0.0, 3.6], [1.55, 0.0, 1.45]]
            },
            "metrics": ["final_feature_error_px", "stable"],
        },
    )
    result = run_sweep(sweep, tmp_path / "out", client=client, progress="none")
    assert (result.ran, result.ok, result.failed) == (4, 3, 1)
    df = store.read_rows(tmp_path / "out")
    failed = df[df["status"] == "failed"]
    assert len(failed) == 1
    assert failed["param.scene.camera.position"].iloc[0].tolist() == [0.2, 0.0, 3.6]
    assert failed["error_type"].iloc[0] == "UnreachablePoseError"
    assert "beyond the maximum reach" in failed["error_message"].iloc[0]
    assert df.loc[df["status"] == "ok", "metric.final_feature_error_px"].notna().all()
    # a re-run keeps the failure (it is a result), --retry-failed runs it again
    again = run_sweep(sweep, tmp_path / "out", client=client, progress="none")
    assert (again.skipped, again.ran) == (4, 0)
    retried = run_sweep(sweep, tmp_path / "out", client=client, progress="none", retry_failed=True)
    assert (retried.skipped, retried.ran, retried.failed) == (3, 1, 1)


def test_a_worker_killed_mid_task_has_its_task_retried(tmp_path, client):
    sweep = write(
        tmp_path,
        "kill",
        {
            "scenario": "tool-scenario-1",
            "base": {"duration": 0.6},
            "parameters": {"plant_tool_robot_scale.L2": [0.8, 0.9, 1.0, 1.1, 1.2, 1.3]},
            "metrics": ["steady_state_error_x_pct", "stable"],
        },
    )
    pids = client.run(os.getpid)
    box = {}
    thread = threading.Thread(
        target=lambda: box.update(result=run_sweep(sweep, tmp_path / "out", client=client, progress="none"))
    )
    thread.start()

    def executing(dask_worker):
        return [str(ts.key) for ts in dask_worker.state.executing]

    victim = None
    deadline = time.monotonic() + 120
    while victim is None and time.monotonic() < deadline:
        for address, keys in client.run(executing).items():
            sweep_keys = [k for k in keys if k.startswith("vsdrake-")]
            if sweep_keys:
                victim = (address, sweep_keys[0])
                break
        time.sleep(0.05)
    assert victim is not None, "no sweep task started"
    time.sleep(0.3)  # well inside the task (a 0.6 s simulation takes > 1 s of wall time)
    os.kill(pids[victim[0]], signal.SIGKILL)
    thread.join(timeout=300)
    result = box["result"]
    assert (result.total, result.ran, result.ok, result.failed) == (6, 6, 6, 0)
    df = store.read_rows(tmp_path / "out")
    assert len(df) == 6 and df["task_key"].is_unique and (df["status"] == "ok").all()
    task_key = victim[1].split("-")[1]
    row = df[df["task_key"] == task_key]
    assert len(row) == 1
    assert not row["worker"].iloc[0].endswith(f":{pids[victim[0]]}")  # it finished on a live worker


def test_resume_runs_only_what_is_missing(tmp_path, client):
    data = {
        "scenario": "python:vsdrake_sweep_fixtures:quadratic",
        "samples": 2,
        "studies": [{"name": "a", "parameters": {"x": [0.0, 0.5]}}, {"name": "b", "parameters": {"x": [1.0, 1.5]}}],
        "metrics": ["y", "noise"],
    }
    sweep = write(tmp_path, "resume", data)
    first = run_sweep(sweep, tmp_path / "out", client=client, progress="none", studies=["a"])
    assert (first.total, first.ran) == (4, 4)
    stamps = {p.stem: pq.read_table(p).column("finished_at")[0].as_py() for p in (tmp_path / "out/rows").glob("*")}
    one = run_sweep(sweep, tmp_path / "out", client=client, progress="none", limit=1)
    assert (one.total, one.skipped, one.ran) == (8, 4, 1)
    full = run_sweep(sweep, tmp_path / "out", client=client, progress="none")
    assert (full.total, full.skipped, full.ran) == (8, 5, 3)
    df = store.read_rows(tmp_path / "out")
    assert len(df) == 8 and df["task_key"].is_unique
    for key, stamp in stamps.items():  # the first run's rows were not recomputed
        assert df.loc[df["task_key"] == key, "finished_at"].iloc[0] == stamp


def test_a_metric_the_scenario_does_not_produce_stops_the_sweep(tmp_path, client):
    sweep = write(
        tmp_path,
        "metric",
        {
            "scenario": "python:vsdrake_sweep_fixtures:quadratic",
            "parameters": {"x": [0.0, 1.0]},
            "metrics": ["y", "settling_time_s"],
        },
    )
    with pytest.raises(
        SweepError,
        match=r"metric 'settling_time_s' is not in the results; scalar metrics are "
        r"\['nested\.abs_x', 'noise', 'ok', 'y'\]; fix the sweep's metrics list",
    ):
        run_sweep(sweep, tmp_path / "out", client=client, progress="none")
    assert not list((tmp_path / "out/rows").glob("*"))
