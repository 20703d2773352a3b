"""The progress display: done / failed / remaining, rate and ETA."""

import io

import pytest

from vsdrake.sweeps import progress
from vsdrake.sweeps.progress import Progress, format_duration


def test_log_lines_count_runs_rate_and_eta(monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(progress.time, "monotonic", lambda: clock[0])
    stream = io.StringIO()
    dut = Progress(10, mode="log", stream=stream, interval=5.0)
    clock[0] = 106.0
    dut.update()
    dut.update(failed=True)
    dut.update()  # 3 runs in 6 s = 30 runs/min; 7 left -> 14 s
    assert dut.line() == "[sweep] 3/10 done, 1 failed, 7 remaining, 30.0 runs/min, ETA 14s"
    assert stream.getvalue() == "[sweep] 1/10 done, 0 failed, 9 remaining, 10.0 runs/min, ETA 54s\n"
    dut.close()
    assert stream.getvalue().splitlines()[-1] == dut.line()


def test_bar_mode_draws_a_tqdm_bar():
    stream = io.StringIO()
    dut = Progress(4, mode="bar", stream=stream)
    dut.update()
    dut.update(failed=True)
    dut.close()
    text = stream.getvalue()
    assert "2/4" in text and "failed=1 remaining=2" in text and ("run/s" in text or "s/run" in text)


def test_format_duration_and_bad_mode():
    assert [format_duration(s) for s in (5, 65, 3725, None)] == ["5s", "1m05s", "1h02m05s", "?"]
    with pytest.raises(ValueError, match=r"progress mode must be auto, bar, log or none; got 'fancy'"):
        Progress(1, mode="fancy")
