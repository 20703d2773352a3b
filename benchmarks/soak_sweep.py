"""Soak test of the sweep runner: worker kills, a Ctrl-C of the client and resumes, then every row checked.

Run: .venv/bin/python benchmarks/soak_sweep.py [--tasks 500] [--kills 6] [--sleep 0.05] [--json soak.json]

A sweep of ``--tasks`` cheap tasks (``python:vsdrake_sweep_fixtures:flaky`` from tests/sweeps: y = x^2 after a short
sleep; every 7th x raises, a modelling failure) runs as ``vsdrake sweep --workers 2`` in its own process group.
While it runs, this script

- SIGKILLs a random worker process ``--kills`` times, at random points of the sweep's progress (the embedded
  cluster's nanny restarts each; the scheduler reschedules what ran there);
- sends the process group a SIGINT (Ctrl-C) once, about half-way; the command must exit with 130;
- re-runs the same command until it exits 0 with nothing left, then once more with ``--retry-failed`` if a task
  got a KilledWorker row (a task whose worker was killed more times than ``retries`` allows: a real failure).

Then it compares the rows with the manifest and reports (goal: 0 of each)

- **lost**: a task of the manifest without a row;
- **duplicated**: a row file whose task_key is not its name, two rows of one task, or a row of no manifest task;
- **mislabelled**: a row whose status or value is not the task's (ok with y = x^2, or failed with the
  ArithmeticError of every 7th x); a failure without an error type (issue 14's "NoneType") counts here.

It prints a table of the runs and of these counts; ``--json`` writes them too. Exit status 1 if any count is not 0.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "tests" / "sweeps"
FAIL_EVERY = 7


def sweep_file(tasks: int, sleep_s: float) -> dict:
    return {
        "name": "soak",
        "scenario": "python:vsdrake_sweep_fixtures:flaky",
        "retries": 2,
        "base": {"sleep_s": sleep_s, "fail_every": FAIL_EVERY},
        "parameters": {"x": {"grid": {"start": 0, "stop": tasks - 1, "step": 1}}},
        "metrics": ["y"],
    }


def children(pid: int) -> list[int]:
    """Live child processes of ``pid`` (the embedded cluster's workers are the client's spawned children)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
            ppid = int(text.rsplit(")", 1)[1].split()[1])
            state = text.rsplit(")", 1)[1].split()[0]
            cmdline = (stat.parent / "cmdline").read_bytes()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid and state != "Z" and b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            out.append(int(stat.parent.name))
    return out


def rows_done(out: Path) -> int:
    rows = out / "rows"
    return sum(1 for p in rows.glob("*.parquet") if not p.name.startswith(".")) if rows.is_dir() else 0


def run_once(cmd, env, out: Path, total: int, kill_at: list[int], interrupt_at: int | None, rng, log) -> dict:
    """One invocation; kills workers when ``rows_done`` passes each of ``kill_at``, SIGINTs at ``interrupt_at``."""
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, cwd=out.parent)
    kills, interrupted = 0, False
    pending_kills = sorted(kill_at)
    try:
        while proc.poll() is None:
            done = rows_done(out)
            if pending_kills and done >= pending_kills[0]:
                workers = children(proc.pid)
                if workers:
                    os.kill(rng.choice(workers), signal.SIGKILL)
                    kills += 1
                    pending_kills.pop(0)
            if interrupt_at is not None and not interrupted and done >= interrupt_at:
                os.killpg(proc.pid, signal.SIGINT)
                interrupted = True
            time.sleep(0.02)
        proc.wait(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return {
        "exit": proc.returncode,
        "kills": kills,
        "sigint": interrupted,
        "rows_after": rows_done(out),
        "wall_s": round(time.monotonic() - t0, 1),
        "unused_kills": len(pending_kills),
    }


def check(out: Path) -> dict:
    import pyarrow.parquet as pq

    from vsdrake.sweeps import store

    manifest = store.read_manifest(out)
    tasks = {t["key"]: t for t in manifest["tasks"]}
    seen: dict[str, int] = {}
    duplicated = mislabelled = killed = 0
    for path in sorted((out / "rows").glob("*.parquet")):
        row = pq.read_table(path).to_pylist()[0]
        key = row["task_key"]
        seen[key] = seen.get(key, 0) + 1
        if key != path.stem or key not in tasks:
            duplicated += 1
            continue
        x = tasks[key]["params"]["x"]
        should_fail = int(x) % FAIL_EVERY == 0
        if row["status"] == "failed" and row["error_type"] == "KilledWorker":
            killed += 1
            continue
        if should_fail:
            good = row["status"] == "failed" and row["error_type"] == "ArithmeticError"
        else:
            good = row["status"] == "ok" and row.get("metric.y") == x * x
        mislabelled += not good
    duplicated += sum(n - 1 for n in seen.values() if n > 1)
    return {
        "tasks": len(tasks),
        "rows": sum(seen.values()),
        "lost": sum(1 for k in tasks if k not in seen),
        "duplicated": duplicated,
        "mislabelled": mislabelled,
        "killed_worker_rows": killed,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", type=int, default=500)
    p.add_argument("--kills", type=int, default=6, help="worker SIGKILLs, spread over the first run and the resume")
    p.add_argument("--sleep", type=float, default=0.05, help="seconds each task sleeps")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="sweep directory (default: a temporary one)")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    if args.tasks < 10:
        p.error("--tasks must be >= 10")
    rng = random.Random(args.seed)

    scratch = Path(tempfile.mkdtemp(prefix="vsdrake-soak-"))
    out = args.out or scratch / "out"
    path = scratch / "soak.yaml"
    path.write_text(yaml.safe_dump(sweep_file(args.tasks, args.sleep), sort_keys=False))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(FIXTURES), str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, "-m", "vsdrake", "sweep", str(path), "--out", str(out), "--workers", str(args.workers)]
    cmd += ["--progress", "log", "--allow-python"]

    n = args.tasks
    first = sorted(rng.randint(n // 20, n // 2 - 1) for _ in range((args.kills + 1) // 2))
    later = sorted(rng.randint(n // 2 + n // 10, n - n // 10) for _ in range(args.kills // 2))
    runs = []
    with open(scratch / "soak.log", "w") as log:
        runs.append(run_once(cmd, env, out, n, first, n // 2, rng, log))
        for _ in range(5):  # resume until finished (kills in the first resume)
            r = run_once(cmd, env, out, n, later if len(runs) == 1 else [], None, rng, log)
            runs.append(r)
            if r["exit"] == 0 and rows_done(out) >= n:
                break
        before = check(out)
        if before["killed_worker_rows"]:
            runs.append(run_once(cmd + ["--retry-failed"], env, out, n, [], None, rng, log))
    result = {"tasks": n, "workers": args.workers, "sleep_s": args.sleep, "runs": runs, "before_retry": before}
    result.update(check(out))
    result["out"] = str(out)
    result["log"] = str(scratch / "soak.log")

    print(f"soak: {n} tasks, {args.workers} workers, {args.sleep} s each, every {FAIL_EVERY}th raises")
    print("| run | exit | worker kills | SIGINT | rows after | wall s |")
    print("| --- | --- | --- | --- | --- | --- |")
    for i, r in enumerate(runs, 1):
        print(
            f"| {i} | {r['exit']} | {r['kills']} | {'yes' if r['sigint'] else ''} | {r['rows_after']} | {r['wall_s']} |"
        )
    print()
    print("| tasks | rows | lost | duplicated | mislabelled | KilledWorker rows (before --retry-failed) |")
    print("| --- | --- | --- | --- | --- | --- |")
    print(
        f"| {result['tasks']} | {result['rows']} | {result['lost']} | {result['duplicated']} | "
        f"{result['mislabelled']} | {result['killed_worker_rows']} ({before['killed_worker_rows']}) |"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    bad = result["lost"] or result["duplicated"] or result["mislabelled"] or result["killed_worker_rows"]
    first_run = runs[0]
    if first_run["sigint"] and first_run["exit"] != 130:
        print(f"the interrupted run exited with {first_run['exit']}, not 130")
        bad = True
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
