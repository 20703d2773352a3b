"""The benchmark scripts run (tiny sizes). Speed itself is measured by running them, not in tests."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_bench_ik_runs(tmp_path):
    out = tmp_path / "bench.json"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "bench_ik.py"),
            "--n",
            "200",
            "--n-single",
            "50",
            "--n-drake",
            "3",
            "--repeat",
            "1",
            "--json",
            str(out),
        ],
        check=True,
        cwd=ROOT,
        capture_output=True,
        timeout=300,
    )
    result = json.loads(out.read_text())
    assert result["drake_cold_us"] > 0
    # The accuracy rows are real checks: every branch reproduces its pose.
    residuals = {k: v for k, v in result.items() if "resid" in k and "vsdrake" in k}
    assert residuals and max(residuals.values()) < 1e-9
    # Independent check: py-opw-kinematics (Python >= 3.11 only) finds exactly the same in-limit branch sets.
    if importlib.util.find_spec("py_opw_kinematics") is not None:
        assert result["opw_vs_vsdrake_branch_set_mismatch_poses"] == 0


@pytest.mark.slow
def test_bench_mimo_runs(tmp_path):
    out = tmp_path / "bench_mimo.json"
    subprocess.run(
        [
            sys.executable,
            str(ROOT / "benchmarks" / "bench_mimo.py"),
            "--repeat",
            "1",
            "--duration",
            "0.2",
            "--rendered-duration",
            "0.05",
            "--n",
            "20",
            "--skip-cold-jit",  # compiling every kernel from an empty cache: about 25 s, a measurement, not a check
            "--json",
            str(out),
        ],
        check=True,
        cwd=ROOT,
        capture_output=True,
        timeout=600,
    )
    result = json.loads(out.read_text())
    assert result["controller"]["tool_6x6_update_us"] > 0 and result["controller"]["visual_9x6_update_us"] > 0
    assert result["jit_warmup"]["first_update_s_cached"] > 0 and "first_update_s_cold" not in result["jit_warmup"]
    for key in ("tool_scenario_1_model_2ms", "tool_scenario_1_model_100Hz", "tool_scenario_1_rendered_960x540_60fps"):
        assert result[key]["sim_per_wall"] > 0
    # the profile accounts for the timed advance: Python callbacks + the rest = the wall time
    p = result["tool_scenario_1_model_2ms"]
    assert 0 < p["profile_python_s"]["_python_total"] <= p["profile_wall_s"] and p["profile_drake_and_dispatch_s"] >= 0
