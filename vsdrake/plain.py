"""Plain Python values from vsdrake's results: one converter for metrics.json, sweep rows and configs.

:func:`to_plain` turns dataclasses, numpy arrays and numpy scalars into dicts, lists, ints, floats and
bools (tuples become lists). ``json=True`` also makes the non-finite floats JSON-safe: NaN becomes
``null`` and +-inf the strings ``"inf"`` / ``"-inf"`` (what every ``metrics.json`` stores).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["to_plain"]


def to_plain(value, *, json: bool = False):
    """``value`` as plain Python values; with ``json`` NaN -> None and +-inf -> "inf" / "-inf"."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name), json=json) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_plain(v, json=json) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v, json=json) for v in value]
    if isinstance(value, np.ndarray):
        return to_plain(value.tolist(), json=json)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if json and math.isnan(v):
            return None
        if json and math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    return value
