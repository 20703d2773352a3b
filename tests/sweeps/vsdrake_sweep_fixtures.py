"""Small functions for sweep tests, swept as ``scenario: python:vsdrake_sweep_fixtures:<name>``.

pytest puts this directory on ``sys.path``; LocalCluster workers inherit it, and the
``dask worker`` of the scheduler test gets it through PYTHONPATH.
"""

import math
import time

import numpy as np


def quadratic(x: float, seed: int = 0, sleep_s: float = 0.0, fail_above: float = math.inf) -> dict:
    """y = x^2 plus seeded noise; sleeps ``sleep_s``; raises (a "modelling" failure) for x > fail_above."""
    if sleep_s:
        time.sleep(sleep_s)
    if x > fail_above:
        raise ArithmeticError(f"diverged: x = {x} > {fail_above}")
    noise = float(np.random.default_rng(seed).normal(0.0, 0.01))
    return {"y": x * x + noise, "noise": noise, "nested": {"abs_x": abs(x)}, "series": [x, 2 * x], "ok": x <= 1.0}
