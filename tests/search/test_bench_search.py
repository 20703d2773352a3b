"""benchmarks/bench_search.py runs end to end (tiny sizes); the speed itself is measured by running it."""

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_search.py"


@pytest.mark.slow
def test_bench_search_quick(capsys):
    spec = importlib.util.spec_from_file_location("bench_search", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = bench.main(["--quick"])
    # the explorable set of one step is a few vector operations: far below the 50 ms
    assert 0 < out["explorable_on_the_fly_ms"] < 50
    for key in ("energy_evaluations_per_s_row", "rendered_320x180_s_per_iteration", "diagram_fast_wall_s_per_move"):
        assert out[key] > 0, key
    assert "ms/iteration" in capsys.readouterr().out
