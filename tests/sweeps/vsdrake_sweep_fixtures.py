"""Small functions for sweep tests, swept as ``scenario: python:vsdrake_sweep_fixtures:<name>``.

pytest puts this directory on ``sys.path``; LocalCluster workers inherit it, and the
``dask worker`` of the scheduler test gets it through PYTHONPATH.
"""

import math
import os
import time
from pathlib import Path

import numpy as np


def quadratic(x: float, seed: int = 0, sleep_s: float = 0.0, fail_above: float = math.inf) -> dict:
    """y = x^2 plus seeded noise; sleeps ``sleep_s``; raises (a "modelling" failure) for x > fail_above."""
    if sleep_s:
        time.sleep(sleep_s)
    if x > fail_above:
        raise ArithmeticError(f"diverged: x = {x} > {fail_above}")
    noise = float(np.random.default_rng(seed).normal(0.0, 0.01))
    return {"y": x * x + noise, "noise": noise, "nested": {"abs_x": abs(x)}, "series": [x, 2 * x], "ok": x <= 1.0}


def lost_once(x: float, lose_at: float = math.nan, marker: str = "", rerun_sleep_s: float = 2.0) -> dict:
    """y = x^2. For x == lose_at, the first time (``marker`` does not exist yet): write this worker's pid to
    ``marker`` (a test kills that worker while the finished result waits to be fetched, so the result is lost);
    when it runs again (``marker`` exists), sleep ``rerun_sleep_s`` first (the result stays lost that long)."""
    if x == lose_at and marker:
        path = Path(marker)
        if not path.exists():
            path.write_text(str(os.getpid()))
        else:
            time.sleep(rerun_sleep_s)
    return {"y": x * x}


def flaky(x: float, sleep_s: float = 0.0, fail_every: int = 0) -> dict:
    """y = x^2 after ``sleep_s``; raises for every ``fail_every``-th integer x (a deterministic modelling failure)."""
    if sleep_s:
        time.sleep(sleep_s)
    if fail_every and int(x) % fail_every == 0:
        raise ArithmeticError(f"diverged at x = {x}")
    return {"y": x * x}


def chaos(x: float) -> dict:
    """Issue 14's repro: for int(x) % 3 == 0 raise, == 1 kill this worker process, == 2 return after 0.3 s."""
    mode = int(x) % 3
    if mode == 0:
        raise ArithmeticError(f"diverged at x = {x}")
    if mode == 1:
        os._exit(1)
    time.sleep(0.3)
    return {"y": x * x}
