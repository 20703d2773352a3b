"""benchmarks/bench_sweep.py runs (tiny sizes). Throughput itself is measured by running it, not in tests."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_bench_sweep_runs(tmp_path):
    from vsdrake.sweeps.version import ENV_OVERRIDE, hashed_version

    out = tmp_path / "bench.json"
    env = dict(os.environ, **{ENV_OVERRIDE: f"{hashed_version()}-pinned"})  # the tree may be edited meanwhile
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "bench_sweep.py"),
            "--tasks",
            "4",
            "--duration",
            "0.05",
            "--json",
            str(out),
        ],
        check=True,
        cwd=ROOT,
        capture_output=True,
        timeout=600,
        env=env,
    )
    result = json.loads(out.read_text())
    for workers in ("1", "2"):
        (run,) = result["runs"][workers]
        assert run["tasks"] == run["ok"] == 4 and run["failed"] == 0
        assert run["runs_per_min"] > 0 and 0 < run["task_time_mean_s"] < run["wall_s"]
        # overhead = 1 - task time / (workers x wall): a share of the worker time
        assert -0.05 < run["overhead_fraction"] < 1
    assert result["parallel_efficiency_2"] > 0 and result["workers_for_10000_runs_per_hour"] >= 1
