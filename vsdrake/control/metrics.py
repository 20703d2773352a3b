"""Step-response metrics used by every scenario's ``metrics.json`` (pure numpy)."""

from __future__ import annotations

import numpy as np

from vsdrake.errors import InvalidArgumentError

__all__ = ["settling_time", "overshoot_pct", "steady_state_error", "is_stable", "step_metrics", "trapezoid"]

#: The trapezoidal rule, ``trapezoid(y, x)``: ``numpy.trapezoid`` (NumPy >= 2), or ``numpy.trapz``, its name before
#: (NumPy 1.26, the lower bound of pyproject.toml); the same function.
trapezoid = getattr(np, "trapezoid", None) or np.trapz


def _validate(t, y):
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if t.ndim != 1 or y.shape[0] != t.shape[0]:
        raise InvalidArgumentError(f"t must be 1-D and y must have len(t) rows; got t {t.shape}, y {y.shape}")
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise InvalidArgumentError("t must have at least two strictly increasing samples")
    return t, y


def settling_time(t, y, y_final, y_initial, band: float = 0.02) -> float:
    """First time after which |y - y_final| stays within ``band`` x |y_final - y_initial|.

    Returns 0 if the response is always inside the band, ``inf`` if it never
    settles within the record (or the step is zero and y leaves y_final). NaN samples
    (no measurement) count as outside the band.
    """
    t, y = _validate(t, y)
    step = abs(y_final - y_initial)
    tol = band * step if step > 0 else band
    outside = ~(np.abs(y - y_final) <= tol)  # a NaN sample (nothing measured) is not settled
    if not outside.any():
        return 0.0
    last = int(np.nonzero(outside)[0][-1])
    if last == len(t) - 1:
        return float("inf")
    return float(t[last + 1] - t[0])


def overshoot_pct(y, y_final, y_initial) -> float:
    """Peak excursion beyond y_final in the direction of the step, in % of the step (>= 0)."""
    y = np.asarray(y, float)
    step = y_final - y_initial
    if step == 0:
        return 0.0
    excursion = (y - y_final) * np.sign(step)
    return float(max(0.0, excursion.max()) / abs(step) * 100.0)


def steady_state_error(y, y_final, tail: float = 0.05) -> float:
    """Mean |y - y_final| over the last ``tail`` fraction of the record."""
    y = np.asarray(y, float)
    n = max(1, int(round(tail * len(y))))
    return float(np.mean(np.abs(y[-n:] - y_final)))


def is_stable(y, *, bound: float = 1e6) -> bool:
    """Finite and bounded (a simulation that diverged is not stable)."""
    y = np.asarray(y, float)
    return bool(np.all(np.isfinite(y)) and np.max(np.abs(y)) < bound)


def step_metrics(t, y, y_final, y_initial, band: float = 0.02) -> dict:
    """``settling_time_s``, ``overshoot_pct``, ``steady_state_error`` and ``stable`` of one channel."""
    return {
        "settling_time_s": settling_time(t, y, y_final, y_initial, band),
        "overshoot_pct": overshoot_pct(y, y_final, y_initial),
        "steady_state_error": steady_state_error(y, y_final),
        "stable": is_stable(y),
    }


def time_in_band(t, error, band: float) -> float:
    """The first time after which ``error`` stays <= ``band`` to the end of the run (inf if it ends outside).

    NaN counts as outside the band.
    """
    t = np.asarray(t, float)
    outside = ~(np.asarray(error, float) <= band)
    if outside[-1]:
        return float("inf")
    if not outside.any():
        return float(t[0])
    return float(t[np.flatnonzero(outside)[-1] + 1])
