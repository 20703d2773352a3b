"""Sweep scaling on Dask: runs per minute with 1 and 2 workers, measured side by side in one run.

Run: .venv/bin/python benchmarks/bench_sweep.py [--tasks 32] [--duration 0.5] [--repeat 1] [--json out.json]
     .venv/bin/python benchmarks/bench_sweep.py --sweep sweeps/robustness-tool.yaml --study L2 --workers-list 2
     .venv/bin/python benchmarks/bench_sweep.py --sweep sweeps/robustness-tool.yaml --study L2 --study L4 \
         --reuse both --phases 6 [--duration 1.0] --json tool.json    # built-diagram reuse vs fresh builds
     .venv/bin/python benchmarks/bench_sweep.py --scaling 100,1000,10000 --json scaling.json   # cheap tasks
     .venv/bin/python benchmarks/bench_sweep.py --plot docs/sweeps_scaling.png scaling.json tool.json visual.json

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

``--reuse on|off|both``: the workers reuse built diagrams across tasks that differ only in the true plant
(:mod:`vsdrake.diagrams.reuse`; ``VSDRAKE_SWEEP_REUSE=0`` is "off", every task builds afresh); ``both`` alternates
the two as peers. ``--phases N``: in this process, the first N tasks of the sweep run fresh and reused alternately,
their CPU time split by phase (configuration, diagram build, simulation, metrics, the rest), the fixed part
(a 2 ms run) measured with them. ``--duration`` also overrides a ``--sweep`` file's ``base.duration``.

``--scaling N1,N2,...``: sweeps of N cheap tasks (``python:vsdrake_sweep_fixtures:flaky``, y = x^2, no sleep)
on 1 and 2 workers: wall time and runs/min, the per-task overhead (scheduler, serialisation, the client's row
writes: a cheap task is almost all overhead), the planning time, and the resume scan (the same command again:
every row read back, nothing to run, no cluster). ``--plot`` draws the scaling figure from the JSON files.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import shutil
import statistics
import sys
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


FIXTURES = ROOT / "tests" / "sweeps"  # vsdrake_sweep_fixtures: the cheap tasks of --scaling
CHEAP = "python:vsdrake_sweep_fixtures:flaky"
REUSE_ENV = "VSDRAKE_SWEEP_REUSE"
GOAL_PER_WORKER = 10_000 / 60.0 / 4  # issue 17: 10,000 runs in one hour on 4 workers (41.7 runs/min per worker)


def _reuse_counts():
    """On a worker: (diagram builds, reuses) of its BuiltSystems (None when reuse is off)."""
    from vsdrake.scenarios import mimo

    built = mimo.BUILT_SYSTEMS
    return (built.builds, built.reuses)


class _env:
    """Set environment variables for the block (a LocalCluster's workers inherit them when they start)."""

    def __init__(self, **values):
        self.values = {k: v for k, v in values.items() if v is not None}

    def __enter__(self):
        self.saved = {k: os.environ.get(k) for k in self.values}
        os.environ.update(self.values)

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _cluster(workers: int):
    from distributed import Client, LocalCluster

    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return cluster, Client(cluster)


def _dispatch_gaps(df) -> float:
    """Sum over workers of the idle gaps between the end of one task and the start of its next (s)."""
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
    return gaps


def measure(
    sweep_path: Path,
    workers: int,
    studies,
    limit: int | None,
    scratch: Path,
    keep: Path | None = None,
    reuse: bool = True,
    allow_python: bool = False,
) -> dict:
    """One LocalCluster of ``workers``: warm up, then time the sweep (or its first ``limit`` tasks)."""
    from vsdrake.sweeps import store
    from vsdrake.sweeps.runner import _warm_up, plan, run_sweep

    _, tasks = plan(sweep_path, studies=studies, allow_python=allow_python)
    t0 = time.perf_counter()
    with _env(**{REUSE_ENV: "1" if reuse else "0"}):
        cluster, client = _cluster(workers)
    quiet = open(os.devnull, "w")
    kw = dict(client=client, progress="none", studies=studies, stream=quiet, allow_python=allow_python)
    try:
        client.run(_warm_up, sorted({t.scenario for t in tasks}))
        # one throw-away run per worker: the first diagram build in a process is slower
        run_sweep(sweep_path, scratch / f"warm-{workers}-{time.monotonic_ns()}", limit=workers, **kw)
        startup = time.perf_counter() - t0
        before = client.run(_reuse_counts)
        out = scratch / f"run-{workers}-{time.monotonic_ns()}"
        t1 = time.perf_counter()
        result = run_sweep(sweep_path, out, limit=limit, **kw)
        wall = time.perf_counter() - t1
        after = client.run(_reuse_counts)
        df = store.read_rows(out)
        if keep is not None:
            shutil.rmtree(keep, ignore_errors=True)
            shutil.copytree(out, keep)
    finally:
        quiet.close()
        client.close()
        cluster.close()
    builds = sum(after[w][0] - before[w][0] for w in after if w in before) if reuse else None
    task_time = float(df["wall_time_s"].sum())
    n = len(df)
    per_worker_tasks = n - df["worker"].nunique()
    dispatch = _dispatch_gaps(df) / per_worker_tasks if per_worker_tasks else float("nan")
    metrics = sorted(c for c in df.columns if c.startswith("metric.") and "real_time_factor" not in c)
    return {
        # the metrics by swept values (not task key: the key holds the code version, which an edit changes)
        "rows": {
            json.dumps({c: repr(r[c]) for c in sorted(df.columns) if c.startswith("param.")}): [
                repr(r[c]) for c in metrics
            ]
            for r in df.to_dict("records")
        },
        "task_cpu_mean_s": float(df["cpu_time_s"].mean()),
        "dispatch_overhead_per_task_s": dispatch,
        "dispatch_overhead_fraction": dispatch / (task_time / n),
        "workers": workers,
        "reuse": reuse,
        "diagram_builds": builds,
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


def _summary(ms: list[dict]) -> dict:
    med = lambda key: statistics.median(m[key] for m in ms)  # noqa: E731
    task = med("task_time_mean_s")
    disp = med("dispatch_overhead_per_task_s")
    return {
        "runs_per_min": med("runs_per_min"),
        "runs_per_min_best": max(m["runs_per_min"] for m in ms),
        "overhead_fraction": med("overhead_fraction"),
        "overhead_per_task_s": med("overhead_per_task_s"),
        "dispatch_overhead_per_task_s": disp,
        "dispatch_overhead_fraction": disp / task,
        "task_cpu_mean_s": med("task_cpu_mean_s"),
        "task_time_mean_s": task,
        "cluster_startup_s": med("cluster_startup_s"),
        "workers": ms[0]["workers"],
        "reuse": ms[0]["reuse"],
    }


# -- where a task's time goes (in this process) ----------------------------------------------------------------
def phases(sweep_path: Path, studies, n: int) -> dict:
    """CPU time of the first ``n`` tasks of the sweep in this process, fresh builds and reuse alternating, by phase."""
    import vsdrake.scenarios.mimo as mimo
    from vsdrake.diagrams import reuse, simulation, tool_system, visual_system
    from vsdrake.sweeps import targets
    from vsdrake.sweeps.runner import plan

    _, tasks = plan(sweep_path, studies=studies)
    tasks = tasks[:n]
    clock = time.process_time  # this process's CPU time: what a task costs a core of its own, load aside
    timers: dict[str, float] = {}
    saved = []

    def wrap(owner, name, label):
        f = getattr(owner, name)
        saved.append((owner, name, f))

        def timed(*a, **k):
            t0 = clock()
            try:
                return f(*a, **k)
            finally:
                timers[label] = timers.get(label, 0.0) + clock() - t0

        setattr(owner, name, timed)

    for owner in (tool_system, reuse):
        wrap(owner, "build_tool_system", "build")
    for owner in (visual_system, reuse):
        wrap(owner, "build_visual_system", "build")
    wrap(targets.Target, "config", "configure")
    wrap(simulation, "advance_recorded", "simulation")
    wrap(mimo, "tool_metrics", "metrics")
    wrap(mimo, "visual_metrics", "metrics")
    wrap(reuse.BuiltSystems, "_robot_parameters", "plant parameters (reuse)")
    for name in ("true_tool_model", "true_visual_model"):
        wrap(reuse, name, "true model (reuse)")
    out = {"tasks": len(tasks), "clock": "cpu", "fresh": [], "reuse": []}
    try:
        built, mimo.BUILT_SYSTEMS = mimo.BUILT_SYSTEMS, reuse.BuiltSystems()
        for mode, flag in (("fresh", "0"), ("reuse", "1")):  # warm both paths (the reuse one builds once)
            with _env(**{REUSE_ENV: flag}):
                targets.get_target(tasks[0].scenario).run(tasks[0].kwargs)
        for task in tasks:
            for mode, flag in (("fresh", "0"), ("reuse", "1")):
                timers.clear()
                with _env(**{REUSE_ENV: flag}):
                    t0 = clock()
                    targets.get_target(task.scenario).run(task.kwargs)
                    total = clock() - t0
                out[mode].append({"total": total, **timers})
        floor = {}
        for mode, flag in (("fresh", "0"), ("reuse", "1")):  # the same task simulated for 2 ms: the fixed part
            with _env(**{REUSE_ENV: flag}):
                t0 = clock()
                targets.get_target(tasks[0].scenario).run({**tasks[0].kwargs, "duration": 0.002})
                floor[mode] = clock() - t0
        out["builds"], out["reuses"] = mimo.BUILT_SYSTEMS.builds, mimo.BUILT_SYSTEMS.reuses
    finally:
        for owner, name, f in reversed(saved):
            setattr(owner, name, f)
        mimo.BUILT_SYSTEMS = built
    summary = {}
    for mode in ("fresh", "reuse"):
        keys = sorted({k for r in out[mode] for k in r})
        mean = {k: statistics.mean(r.get(k, 0.0) for r in out[mode]) for k in keys}
        mean["rest"] = mean["total"] - sum(v for k, v in mean.items() if k != "total")
        mean["run_2ms_total"] = floor[mode]
        summary[mode] = mean
    out["summary"] = summary
    return out


def print_phases(result: dict) -> None:
    print(f"  phases (CPU time in this process, mean of {result['tasks']} tasks; fresh and reuse alternating):")
    for mode, m in result["summary"].items():
        parts = ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in m.items() if k not in ("total", "run_2ms_total"))
        print(
            f"    {mode:5s}: {m['total']:.3f} s per task = {parts}; the same task for 2 ms: {m['run_2ms_total'] * 1e3:.0f} ms"
        )


# -- cost against the sweep size (cheap tasks) -----------------------------------------------------------------
def cheap_sweep(n: int) -> dict:
    return {
        "name": f"bench-scaling-{n}",
        "scenario": CHEAP,
        "parameters": {"x": {"grid": {"start": 0, "stop": n - 1, "num": n}}},
        "metrics": ["y"],
    }


def measure_scaling(n: int, workers: int, scratch: Path) -> dict:
    """A sweep of ``n`` cheap tasks on ``workers``; then the resume scan (the same sweep again, all done)."""
    from vsdrake.sweeps import store
    from vsdrake.sweeps.runner import plan, run_sweep

    path = scratch / f"scaling-{n}.yaml"
    path.write_text(yaml.safe_dump(cheap_sweep(n), sort_keys=False))
    t0 = time.perf_counter()
    _, tasks = plan(path, allow_python=True)
    plan_s = time.perf_counter() - t0
    quiet = open(os.devnull, "w")
    kw = dict(progress="none", stream=quiet, allow_python=True)
    cluster, client = _cluster(workers)
    try:
        warm = scratch / f"scaling-warm-{workers}-{time.monotonic_ns()}"
        run_sweep(path, warm, client=client, limit=4 * workers, **kw)
        shutil.rmtree(warm, ignore_errors=True)
        out = scratch / f"scaling-{n}-{workers}-{time.monotonic_ns()}"
        write_row, writes = store.write_row, []

        def timed_write(*a, **k):  # the client's row writes (Parquet, fsync of the file and of the folder)
            t = time.perf_counter()
            try:
                return write_row(*a, **k)
            finally:
                writes.append(time.perf_counter() - t)

        store.write_row = timed_write
        t1 = time.perf_counter()
        try:
            result = run_sweep(path, out, client=client, **kw)
        finally:
            store.write_row = write_row
        wall = time.perf_counter() - t1
    finally:
        client.close()
        cluster.close()
    df = store.read_rows(out)
    keys = [t.key for t in tasks]
    t2 = time.perf_counter()
    again = run_sweep(path, out, **kw)  # resume: every row read back, nothing to run, no cluster started
    resume_s = time.perf_counter() - t2
    t3 = time.perf_counter()
    store.damaged_rows(out, keys)
    read_back_s = time.perf_counter() - t3
    quiet.close()
    shutil.rmtree(out, ignore_errors=True)
    task_time = float(df["wall_time_s"].sum())
    per_worker_tasks = len(df) - df["worker"].nunique()
    return {
        "tasks": n,
        "workers": workers,
        "rows": len(df),
        "ok": int((df["status"] == "ok").sum()),
        "failed": int(result.failed),
        "plan_s": plan_s,
        "wall_s": wall,
        "runs_per_min": n / wall * 60.0,
        "overhead_per_task_s": (workers * wall - task_time) / n,
        "wall_per_task_s": wall / n,
        "task_time_mean_s": task_time / n,
        "dispatch_per_task_s": _dispatch_gaps(df) / per_worker_tasks if per_worker_tasks else float("nan"),
        "row_write_per_task_s": sum(writes) / max(1, len(writes)),
        "resume_s": resume_s,
        "resume_skipped": again.skipped,
        "resume_row_check_s": read_back_s,
    }


def scaling(sizes: list[int], workers_list: list[int], scratch: Path, json_path: Path | None = None) -> dict:
    sys.path.insert(0, str(FIXTURES))
    path = os.pathsep.join([str(FIXTURES), str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    runs = []
    with _env(PYTHONPATH=path):
        for n in sizes:
            for w in workers_list:
                m = measure_scaling(n, w, scratch)
                runs.append(m)
                if json_path is not None:  # after each size: a long run interrupted keeps what it measured
                    json_path.write_text(json.dumps({"scaling": runs, "sweep": "cheap tasks"}, indent=1))
                print(
                    f"  {n:6d} cheap tasks, {w} worker(s): {m['wall_s']:7.2f} s = {m['wall_per_task_s'] * 1e3:.2f} ms "
                    f"per task ({m['runs_per_min']:.0f} runs/min; dispatch gap {m['dispatch_per_task_s'] * 1e3:.2f} ms "
                    f"per task and worker; the client's row write {m['row_write_per_task_s'] * 1e3:.1f} ms); planning "
                    f"{m['plan_s']:.2f} s; resume scan {m['resume_s']:.2f} s "
                    f"(row check {m['resume_row_check_s']:.2f} s, {m['resume_skipped']} done); "
                    f"{m['rows']} rows, {m['failed']} failed",
                    flush=True,
                )
    return {"scaling": runs}


# -- the figure ------------------------------------------------------------------------------------------------
def plot(path: Path, files: list[Path]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = [json.loads(Path(f).read_text()) for f in files]
    fig, axes = plt.subplots(1, 3, figsize=(16, 6.0), layout="constrained")
    ax = axes[0]
    for r in results:
        runs = r.get("scaling")
        if not runs:
            continue
        for w in sorted({m["workers"] for m in runs}):
            ms = sorted((m for m in runs if m["workers"] == w), key=lambda m: m["tasks"])
            n = [m["tasks"] for m in ms]
            ax.plot(n, [m["wall_s"] for m in ms], "o-", label=f"sweep wall time, {w} worker(s)")
        ms = sorted((m for m in runs if m["workers"] == min(m["workers"] for m in runs)), key=lambda m: m["tasks"])
        n = [m["tasks"] for m in ms]
        ax.plot(n, [m["resume_s"] for m in ms], "s--", label="resume scan (all done)")
        ax.plot(n, [m["plan_s"] for m in ms], "^:", label="planning")
    ax.set(xscale="log", yscale="log", xlabel="tasks in the sweep (cheap tasks)", ylabel="s")
    ax.set_title("cost against the sweep size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)

    ax = axes[1]
    labels, values, colours, per_core = [], [], [], []
    for r in results:
        for key, s in r.get("summary", {}).items():
            name = r.get("short", r["sweep"])
            labels.append(f"{name}, {s['workers']} w, {'reuse' if s['reuse'] else 'fresh'}")
            values.append(s["runs_per_min"] / s["workers"])
            per_core.append(60.0 / (s["task_cpu_mean_s"] + s["dispatch_overhead_per_task_s"]))
            colours.append("tab:green" if s["reuse"] else "tab:grey")
    if values:
        ax.bar(range(len(values)), values, color=colours, label="measured (wall time; shared machine)")
        ax.plot(range(len(values)), per_core, "kD", label="with a core each: 60 / (task CPU + dispatch)")
        ax.set_xticks(range(len(values)), labels, fontsize=6, rotation=90)
    ax.axhline(GOAL_PER_WORKER, color="tab:red", ls="--", label=f"goal {GOAL_PER_WORKER:.1f} runs/min per worker")
    ax.set(ylabel="runs/min per worker")
    ax.set_title("robustness tasks: runs/min per worker")
    ax.legend(fontsize=8)

    ax = axes[2]
    names = ["configure", "build", "plant parameters (reuse)", "true model (reuse)", "simulation", "metrics", "rest"]
    bars = []
    for r in results:
        ph = r.get("phases")
        if ph and ph.get("clock") == "cpu":
            for mode in ("fresh", "reuse"):
                bars.append((f"{r.get('short', r['sweep'])}\n{mode}", ph["summary"][mode]))
    bottom = [0.0] * len(bars)
    for name in names:
        v = [b[1].get(name, 0.0) for b in bars]
        if any(v):
            ax.bar(range(len(bars)), v, bottom=bottom, label=name)
            bottom = [a + b for a, b in zip(bottom, v)]
    if bars:
        ax.set_xticks(range(len(bars)), [b[0] for b in bars], fontsize=7)
    ax.set(ylabel="CPU s per task (one process)")
    ax.set_title("where a task's time goes")
    ax.legend(fontsize=7, loc="center right")
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", type=int, default=32, help="tasks of the default sweep (tool-scenario-1, L2 grid)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds per task (default sweep: 0.5)")
    p.add_argument("--sweep", type=Path, default=None, help="benchmark this sweep file instead (e.g. sweeps/*.yaml)")
    p.add_argument("--study", action="append", default=None, help="with --sweep: only these studies")
    p.add_argument("--limit", type=int, default=None, help="with --sweep: only the first N tasks")
    p.add_argument("--workers-list", default="1,2", help="worker counts to compare (default 1,2)")
    p.add_argument("--repeat", type=int, default=1, help="alternate the configurations this many times")
    p.add_argument("--reuse", choices=("on", "off", "both"), default="on", help="built-diagram reuse on the workers")
    p.add_argument("--phases", type=int, default=0, help="also time the first N tasks by phase in this process")
    p.add_argument("--phases-only", action="store_true", help="only the --phases timing (no cluster)")
    p.add_argument("--scaling", default=None, help="comma-separated sweep sizes of cheap tasks, e.g. 100,1000,10000")
    p.add_argument("--plot", type=Path, default=None, help="draw the scaling figure here from the JSON files given")
    p.add_argument("files", nargs="*", type=Path, help="with --plot: JSON results of earlier runs")
    p.add_argument("--short", default=None, help="a short name of this benchmark in the figure")
    p.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    p.add_argument("--keep", type=Path, default=None, help="copy the last run's sweep directory here (vsdrake report)")
    args = p.parse_args(argv)
    if args.plot is not None:
        plot(args.plot, args.files)
        return None
    workers_list = [int(w) for w in args.workers_list.split(",")]
    scratch = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    load0 = os.getloadavg()
    try:
        if args.scaling is not None:
            sizes = [int(n) for n in args.scaling.split(",")]
            print(f"cost against the sweep size: {os.cpu_count()} cores; load average {load0[0]:.2f}")
            result = scaling(sizes, workers_list, scratch, args.json)
            result.update(
                sweep="cheap tasks", cores=os.cpu_count(), loadavg_before=load0, loadavg_after=os.getloadavg()
            )
            print(f"  load average {os.getloadavg()[0]:.2f} after")
            if args.json is not None:
                args.json.write_text(json.dumps(result, indent=1))
            return result
        if args.sweep is None:
            sweep_path = scratch / "bench-sweep.yaml"
            duration = 0.5 if args.duration is None else args.duration
            sweep_path.write_text(yaml.safe_dump(default_sweep(args.tasks, duration), sort_keys=False))
            label = f"tool-scenario-1, {duration:g} s simulated, {args.tasks} tasks"
            studies = None
        else:
            sweep_path = args.sweep.resolve()
            studies = args.study
            label = f"{args.sweep} {'studies ' + ','.join(studies) if studies else ''}".strip()
            if args.duration is not None:  # the same file with another base.duration
                data = yaml.safe_load(sweep_path.read_text())
                data.setdefault("base", {})["duration"] = args.duration
                data["name"] = data.get("name", sweep_path.stem)
                sweep_path = scratch / sweep_path.name
                sweep_path.write_text(yaml.safe_dump(data, sort_keys=False))
                label += f", duration {args.duration:g} s"
        if args.phases_only:
            result = {"sweep": label, "short": args.short or label, "cores": os.cpu_count(), "loadavg_before": load0}
            result["phases"] = phases(sweep_path, studies, args.phases or 3)
            result["loadavg_after"] = os.getloadavg()
            print(f"sweep: {label}; load average {load0[0]:.2f} before, {result['loadavg_after'][0]:.2f} after")
            print_phases(result["phases"])
            if args.json is not None:
                args.json.write_text(json.dumps(result, indent=1))
            return result
        modes = {"on": [True], "off": [False], "both": [False, True]}[args.reuse]
        runs = {}
        for _ in range(args.repeat):
            for w in workers_list:
                for reuse in modes:
                    key = str(w) if (reuse or args.reuse == "off") else f"{w}-fresh"
                    runs.setdefault(key, []).append(
                        measure(sweep_path, w, studies, args.limit, scratch, args.keep, reuse)
                    )
        phase_result = phases(sweep_path, studies, args.phases) if args.phases else None
        load1 = os.getloadavg()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    result = {
        "sweep": label,
        "short": args.short or label,
        "cores": os.cpu_count(),
        "loadavg_before": load0,
        "loadavg_after": load1,
        "runs": runs,
    }
    print(f"sweep: {label}; {os.cpu_count()} cores; load average {load0[0]:.2f} before, {load1[0]:.2f} after")
    summary = {key: _summary(ms) for key, ms in runs.items()}
    for key, s in summary.items():
        ms = runs[key]
        builds = [m["diagram_builds"] for m in ms]
        print(
            f"  {s['workers']} worker(s), {'reuse' if s['reuse'] else 'fresh builds'}: {s['runs_per_min']:7.1f} runs/min "
            f"= {s['runs_per_min'] / s['workers']:.1f} per worker (best {s['runs_per_min_best']:.1f}; task "
            f"{s['task_time_mean_s']:.3f} s wall, {s['task_cpu_mean_s']:.3f} s CPU; overhead "
            f"{s['overhead_fraction'] * 100:5.2f} % of worker time = {s['overhead_per_task_s'] * 1e3:.1f} ms/task incl. the "
            f"idle tail, dispatch {s['dispatch_overhead_per_task_s'] * 1e3:.1f} ms/task = "
            f"{s['dispatch_overhead_fraction'] * 100:.2f} %; cluster start + warm-up {s['cluster_startup_s']:.1f} s; "
            f"{sum(m['tasks'] for m in ms)} runs, {sum(m['failed'] for m in ms)} failed; diagram builds in the timed "
            f"runs {builds})"
        )
    result["summary"] = summary
    if "1" in summary and "2" in summary:
        eff = summary["2"]["runs_per_min"] / (2 * summary["1"]["runs_per_min"])
        result["parallel_efficiency_2"] = eff
        slow = summary["2"]["task_time_mean_s"] / summary["1"]["task_time_mean_s"]
        cpu_ratio = summary["2"]["task_cpu_mean_s"] / summary["1"]["task_cpu_mean_s"]
        result["task_time_ratio_2_vs_1"] = slow
        result["task_cpu_ratio_2_vs_1"] = cpu_ratio
        busy = 1.0 - summary["2"]["overhead_fraction"]
        result["worker_busy_fraction_2"] = busy
        print(
            f"  parallel efficiency 1 -> 2 workers: {eff * 100:.1f} % (goal >= 80 %); with 2 workers a task takes "
            f"{slow:.2f}x the wall time and {cpu_ratio:.2f}x the CPU time of 1 worker (wall/CPU > 1: the worker "
            f"waits for a core); the workers were busy {busy * 100:.1f} % of the time"
        )
    if any(not s["reuse"] for s in summary.values()) and any(s["reuse"] for s in summary.values()):
        rows = [m["rows"] for ms in runs.values() for m in ms]
        same = all(r == rows[0] for r in rows)
        result["rows_identical_reuse_vs_fresh"] = same
        print(
            f"  every run's metric rows identical (reuse and fresh builds, {len(rows)} runs of {len(rows[0])} tasks): {same}"
        )
    for w in workers_list:
        on, off = summary.get(str(w)), summary.get(f"{w}-fresh")
        if on and off and on["reuse"]:
            gain = on["runs_per_min"] / off["runs_per_min"]
            result.setdefault("reuse_speedup", {})[str(w)] = gain
            print(f"  reuse vs fresh builds, {w} worker(s): {gain:.3f}x the runs/min")
    top = max(summary.values(), key=lambda s: (s["workers"], s["reuse"]))
    per_worker = top["runs_per_min"] / top["workers"]
    need = math.ceil(10_000 / (per_worker * 60.0))
    result["per_worker_runs_per_min"] = per_worker
    result["workers_for_10000_runs_per_hour"] = need
    print(
        f"  per worker (at {top['workers']}): {per_worker:.2f} runs/min (goal {GOAL_PER_WORKER:.1f}) -> 10,000 runs in "
        f"1 h need {need} workers (cores), at the measured rate"
    )
    cpu = top["task_cpu_mean_s"] + top["dispatch_overhead_per_task_s"]
    need_cpu = math.ceil(10_000 * cpu / 3600.0)
    result["workers_for_10000_runs_per_hour_cpu_bound"] = need_cpu
    print(
        f"  with a core per worker (task CPU {top['task_cpu_mean_s']:.3f} s + dispatch): {need_cpu} workers "
        "for 10,000 runs in 1 h"
    )
    if phase_result is not None:
        result["phases"] = phase_result
        print_phases(phase_result)
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
