"""``vsdrake sweep`` and ``vsdrake report``: their arguments and actions (:mod:`vsdrake.cli` registers them)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vsdrake.errors import InvalidArgumentError
from vsdrake.sweeps.report import write_report
from vsdrake.sweeps.runner import plan, run_sweep

__all__ = [
    "EXIT_INTERRUPTED",
    "SWEEP_HELP",
    "REPORT_HELP",
    "configure_sweep",
    "run_sweep_command",
    "configure_report",
    "run_report_command",
]

SWEEP_HELP = "run a batch sweep (sweeps/*.yaml) on Dask: a LocalCluster or --scheduler"
REPORT_HELP = "summarise a sweep directory: tables, curves (PNG) and an HTML page"

EXIT_INTERRUPTED = 130


def configure_sweep(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="sweep YAML (see sweeps/*.yaml and docs/sweeps.md)")
    p.add_argument("--out", type=Path, required=True, help="sweep directory: Parquet rows, manifest (re-run to resume)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="submit to this existing Dask scheduler instead of starting a LocalCluster",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds (> 0, <= 3600) within which --scheduler must accept the connection and answer as a Dask "
        "scheduler (default 10)",
    )
    p.add_argument(
        "--task-timeout",
        type=float,
        default=None,
        metavar="S",
        help="seconds (> 0, <= 86400) one task may run; a longer one gets a TaskTimeout failure row and its worker "
        "process is restarted (default: the sweep file's task_timeout_s, else none)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="LocalCluster workers (default: one single-threaded worker per core); with --scheduler, "
        "wait until the cluster has N workers",
    )
    p.add_argument(
        "--study",
        action="append",
        default=None,
        metavar="NAME",
        help="run only this study of the sweep file (repeatable)",
    )
    p.add_argument(
        "--limit",
        type=int,
        default=None,
        metavar="N",
        help="run at most N of the pending tasks (a first look at a large sweep); re-run for the rest",
    )
    p.add_argument("--retry-failed", action="store_true", help="also re-run tasks whose row records a failure")
    p.add_argument(
        "--allow-python",
        action="store_true",
        help="allow scenario: python:module:function (code execution: the sweep file then runs that module's code; "
        "or list the module in VSDRAKE_ALLOW_PYTHON)",
    )
    p.add_argument("--dry-run", action="store_true", help="validate and list the tasks; run nothing, write nothing")
    p.add_argument(
        "--progress",
        choices=("auto", "bar", "log", "none"),
        default="auto",
        help="progress display (default: a bar on a terminal, log lines otherwise)",
    )


def run_sweep_command(args) -> int:
    if args.workers is not None and args.workers < 1:
        raise InvalidArgumentError(f"--workers must be >= 1; got {args.workers}")
    if args.dry_run:
        sweep, tasks = plan(args.file, studies=args.study, allow_python=args.allow_python)
        print(f"{sweep.name}: {len(tasks)} task(s) of {sweep.scenario}")
        for t in tasks[:50]:
            print(f"  {t.key}  {','.join(t.studies)}  {t.params}" + (f"  seed={t.seed}" if t.seed is not None else ""))
        if len(tasks) > 50:
            print(f"  ... {len(tasks) - 50} more")
        return 0
    try:
        result = run_sweep(
            args.file,
            args.out,
            scheduler=args.scheduler,
            workers=args.workers,
            studies=args.study,
            retry_failed=args.retry_failed,
            progress=args.progress,
            connect_timeout=args.connect_timeout,
            limit=args.limit,
            allow_python=args.allow_python,
            task_timeout=args.task_timeout,
        )
    except KeyboardInterrupt:  # before the first task was submitted (cluster start, warm-up)
        print("sweep interrupted before any task ran; re-run the same command to start it", flush=True)
        return EXIT_INTERRUPTED
    print(result.summary(), flush=True)
    for f in result.failures[:10]:
        print(f"  failed {f['task_key']} {f['params']}: {f['error_type']}: {f['error_message'][:300]}")
    if len(result.failures) > 10:
        print(f"  ... {len(result.failures) - 10} more failures (see the rows' error_message)")
    print(f"rows in {args.out / 'rows'}; summary: vsdrake report {args.out}", flush=True)
    return EXIT_INTERRUPTED if result.interrupted else 0


def configure_report(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", type=Path, help="sweep directory written by `vsdrake sweep`")
    p.add_argument("--out", type=Path, default=None, help="report directory (default: DIR/report)")


def run_report_command(args) -> int:
    report = write_report(args.dir, args.out)
    print(f"{report.finished} of {report.total} task(s) finished ({report.failed} failed)", file=sys.stdout)
    for line in report.highlights:
        print(f"  {line}")
    print(f"wrote {report.html}")
    return 0
