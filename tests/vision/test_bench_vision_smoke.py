"""benchmarks/bench_vision.py runs (one repetition). Speed itself is measured by running it."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_bench_vision_runs(tmp_path):
    out = tmp_path / "bench_vision.json"
    subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_vision.py"), "--repeat", "1", "--json", str(out)],
        check=True,
        cwd=ROOT,
        capture_output=True,
        timeout=300,
    )
    result = json.loads(out.read_text())
    assert result["render_pair_1080p_ms"] > 0 and result["render_pair_540p_ms"] > 0
    assert result["detect_1080p_all_found"] and result["detect_540p_all_found"]
    assert result["noise_estimate_vsdrake"] == pytest.approx(10.0, rel=0.05)
