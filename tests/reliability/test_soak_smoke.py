"""benchmarks/soak_sweep.py runs (30 tasks): worker kills, a Ctrl-C and resumes lose, duplicate and mislabel nothing.

The 500-task soak itself is run by hand; its numbers are in docs/sweeps.md ("Reliability")."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_soak_sweep_smoke(tmp_path):
    from vsdrake.sweeps.version import ENV_OVERRIDE, hashed_version

    out = tmp_path / "soak.json"
    env = dict(os.environ, **{ENV_OVERRIDE: f"{hashed_version()}-pinned"})  # the tree may be edited meanwhile
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "soak_sweep.py"), "--tasks", "30", "--kills", "2", "--sleep", "0.2"]
        + ["--out", str(tmp_path / "out"), "--json", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    result = json.loads(out.read_text())
    assert (result["tasks"], result["rows"]) == (30, 30)
    assert (result["lost"], result["duplicated"], result["mislabelled"], result["killed_worker_rows"]) == (0, 0, 0, 0)
    first = result["runs"][0]
    assert first["sigint"] and first["exit"] == 130, result["runs"]  # interrupted half-way, as a Ctrl-C
    assert sum(run["kills"] for run in result["runs"]) >= 1, result["runs"]  # workers were killed
    assert result["runs"][-1]["exit"] == 0
    assert "| tasks | rows | lost | duplicated | mislabelled |" in r.stdout
