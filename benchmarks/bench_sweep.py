"""Sweep scaling on Dask: runs per minute with 1 and 2 workers, measured side by side in one run.

Run: .venv/bin/python benchmarks/bench_sweep.py [--tasks 32] [--duration 0.5] [--repeat 1] [--json out.json]
     .venv/bin/python benchmarks/bench_sweep.py --sweep sweeps/robustness-tool.yaml --study L2 --workers-list 2

Each configuration gets its own LocalCluster (one single-threaded worker process per worker),
warmed up (imports, first diagram) before the clock starts; then the same sweep runs into a
fresh directory through :func:`vsdrake.sweeps.runner.run_sweep` (planning, Dask scheduling,
the runs and the Parquet writes all inside the timing). With ``--repeat`` the configurations
alternate (1, 2, 1, 2, ...) so that load from other processes hits both alike.

Reported:

- runs/min = tasks / wall time;
- parallel efficiency = (runs/min with 2 workers) / (2 x runs/min with 1 worker); goal >= 80 %;
- per-task overhead = 1 - (sum of the tasks' own run time) / (workers x wall time): the share of
  worker time not spent inside the scenario's run() (Dask, serialisation, row writes, and the
  idle tail while the last tasks finish); and the dispatch overhead alone: each worker's gap
  between the end of one task and the start of its next, per task; goal < 2 % of a task;
- the cluster size for 10,000 runs in one hour at the measured per-worker rate.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def default_sweep(tasks: int, duration: float) -> dict:
    scales = [round(0.7 + 0.6 * i / max(1, tasks - 1), 6) for i in range(tasks)]
    return {
        "name": "bench-sweep",
        "scenario": "tool-scenario-1",
        "base": {"duration": duration, "features": "model"},
        "parameters": {"plant_tool_robot_scale.L2": scales},
        "metrics": ["steady_state_error_x_pct", "final_position_error_mm", "stable"],
    }


def measure(
    sweep_path: Path, workers: int, studies, limit: int | None, scratch: Path, keep: Path | None = None
) -> dict:
    """One LocalCluster of ``workers``: warm up, then time the sweep (or its first ``limit`` tasks)."""
    from distributed import Client, LocalCluster

    from vsdrake.sweeps import store
    from vsdrake.sweeps.runner import _warm_up, plan, run_sweep

    _, tasks = plan(sweep_path, studies=studies)
    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    quiet = open(os.devnull, "w")
    try:
        client.run(_warm_up, sorted({t.scenario for t in tasks}))
        # one throw-away run per worker: the first diagram build in a process is slower
        run_sweep(
            sweep_path,
            scratch / f"warm-{workers}-{time.monotonic_ns()}",
            client=client,
            progress="none",
            studies=studies,
            limit=workers,
            stream=quiet,
        )
        startup = time.perf_counter() - t0
        out = scratch / f"run-{workers}-{time.monotonic_ns()}"
        t1 = time.perf_counter()
        result = run_sweep(sweep_path, out, client=client, progress="none", studies=studies, limit=limit, stream=quiet)
        wall = time.perf_counter() - t1
        df = store.read_rows(out)
        if keep is not None:
            shutil.rmtree(keep, ignore_errors=True)
            shutil.copytree(out, keep)
    finally:
        quiet.close()
        client.close()
        cluster.close()
    task_time = float(df["wall_time_s"].sum())
    n = len(df)
    # dispatch overhead: each worker's idle gaps between the end of one task and the start of its
    # next (scheduler round trip, serialisation, the worker's bookkeeping), per task
    import pandas as pd

    gaps = 0.0
    for _, w in df.assign(s=pd.to_datetime(df["started_at"]), e=pd.to_datetime(df["ended_at"])).groupby("worker"):
        w = w.sort_values("s")
        gaps += (
            float(
                (w["s"].iloc[1:].to_numpy() - w["e"].iloc[:-1].to_numpy()).astype("timedelta64[us]").astype(float).sum()
            )
            * 1e-6
        )
    per_worker_tasks = n - df["worker"].nunique()
    dispatch = gaps / per_worker_tasks if per_worker_tasks else float("nan")
    return {
        "task_cpu_mean_s": float(df["cpu_time_s"].mean()),
        "dispatch_overhead_per_task_s": dispatch,
        "dispatch_overhead_fraction": dispatch / (task_time / n),
        "workers": workers,
        "tasks": n,
        "ok": int((df["status"] == "ok").sum()),
        "wall_s": wall,
        "runs_per_min": n / wall * 60.0,
        "task_time_mean_s": task_time / n,
        "overhead_fraction": 1.0 - task_time / (workers * wall),
        "overhead_per_task_s": (workers * wall - task_time) / n,
        "cluster_startup_s": startup,
        "failed": int(result.failed),
    }


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", type=int, default=32, help="tasks of the default sweep (tool-scenario-1, L2 grid)")
    p.add_argument("--duration", type=float, default=0.5, help="simulated seconds per task of the default sweep")
    p.add_argument("--sweep", type=Path, default=None, help="benchmark this sweep file instead (e.g. sweeps/*.yaml)")
    p.add_argument("--study", action="append", default=None, help="with --sweep: only these studies")
    p.add_argument("--limit", type=int, default=None, help="with --sweep: only the first N tasks")
    p.add_argument("--workers-list", default="1,2", help="worker counts to compare (default 1,2)")
    p.add_argument("--repeat", type=int, default=1, help="alternate the configurations this many times")
    p.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    p.add_argument("--keep", type=Path, default=None, help="copy the last run's sweep directory here (vsdrake report)")
    args = p.parse_args(argv)
    workers_list = [int(w) for w in args.workers_list.split(",")]
    scratch = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    try:
        if args.sweep is None:
            sweep_path = scratch / "bench-sweep.yaml"
            sweep_path.write_text(yaml.safe_dump(default_sweep(args.tasks, args.duration), sort_keys=False))
            label = f"tool-scenario-1, {args.duration:g} s simulated, {args.tasks} tasks"
            studies = None
        else:
            sweep_path = args.sweep.resolve()
            studies = args.study
            label = f"{args.sweep} {'studies ' + ','.join(studies) if studies else ''}"
        load0 = os.getloadavg()
        runs = {w: [] for w in workers_list}
        for _ in range(args.repeat):
            for w in workers_list:
                runs[w].append(measure(sweep_path, w, studies, args.limit, scratch, args.keep))
        load1 = os.getloadavg()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    result = {"sweep": label, "cores": os.cpu_count(), "loadavg_before": load0, "loadavg_after": load1, "runs": runs}
    print(f"sweep: {label}; {os.cpu_count()} cores; load average {load0[0]:.2f} before, {load1[0]:.2f} after")
    summary = {}
    for w, ms in runs.items():
        rate = statistics.median(m["runs_per_min"] for m in ms)
        over = statistics.median(m["overhead_fraction"] for m in ms)
        per = statistics.median(m["overhead_per_task_s"] for m in ms)
        task = statistics.median(m["task_time_mean_s"] for m in ms)
        disp = statistics.median(m["dispatch_overhead_per_task_s"] for m in ms)
        cpu = statistics.median(m["task_cpu_mean_s"] for m in ms)
        summary[w] = {
            "runs_per_min": rate,
            "overhead_fraction": over,
            "overhead_per_task_s": per,
            "dispatch_overhead_per_task_s": disp,
            "dispatch_overhead_fraction": disp / task,
            "task_cpu_mean_s": cpu,
            "task_time_mean_s": task,
            "cluster_startup_s": statistics.median(m["cluster_startup_s"] for m in ms),
        }
        print(
            f"  {w} worker(s): {rate:7.1f} runs/min  (task {task:.3f} s wall, {cpu:.3f} s CPU; overhead {over * 100:5.2f} % of worker time "
            f"= {per * 1e3:.1f} ms/task incl. the idle tail, dispatch {disp * 1e3:.1f} ms/task = "
            f"{disp / task * 100:.2f} %; cluster start + warm-up {summary[w]['cluster_startup_s']:.1f} s; "
            f"{sum(m['tasks'] for m in ms)} runs, {sum(m['failed'] for m in ms)} failed)"
        )
    result["summary"] = summary
    if 1 in summary and 2 in summary:
        eff = summary[2]["runs_per_min"] / (2 * summary[1]["runs_per_min"])
        result["parallel_efficiency_2"] = eff
        slow = summary[2]["task_time_mean_s"] / summary[1]["task_time_mean_s"]
        cpu_ratio = summary[2]["task_cpu_mean_s"] / summary[1]["task_cpu_mean_s"]
        result["task_time_ratio_2_vs_1"] = slow
        result["task_cpu_ratio_2_vs_1"] = cpu_ratio
        busy = 1.0 - summary[2]["overhead_fraction"]
        result["worker_busy_fraction_2"] = busy
        print(
            f"  parallel efficiency 1 -> 2 workers: {eff * 100:.1f} % (goal >= 80 %); with 2 workers a task takes "
            f"{slow:.2f}x the wall time and {cpu_ratio:.2f}x the CPU time of 1 worker (wall/CPU > 1: the worker "
            f"waits for a core); the workers were busy {busy * 100:.1f} % of the time"
        )
    top = max(summary)
    per_worker = summary[top]["runs_per_min"] / top
    need = math.ceil(10_000 / (per_worker * 60.0))
    result["per_worker_runs_per_min"] = per_worker
    result["workers_for_10000_runs_per_hour"] = need
    print(
        f"  per worker (at {top}): {per_worker:.2f} runs/min -> 10,000 runs in 1 h need {need} workers (cores), "
        "at the measured rate"
    )
    cpu = summary[top]["task_cpu_mean_s"] + summary[top]["dispatch_overhead_per_task_s"]
    need_cpu = math.ceil(10_000 * cpu / 3600.0)
    result["workers_for_10000_runs_per_hour_cpu_bound"] = need_cpu
    print(
        f"  with a core per worker (task CPU {summary[top]['task_cpu_mean_s']:.3f} s + dispatch): {need_cpu} workers "
        "for 10,000 runs in 1 h"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
