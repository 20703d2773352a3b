"""vsdrake.plain.to_plain: the one converter behind metrics.json (json=True) and sweep rows."""

import json
import math
from dataclasses import dataclass

import numpy as np

from vsdrake.plain import to_plain


@dataclass
class _Cfg:
    q: tuple
    gain: np.ndarray


def test_numpy_and_dataclasses_become_plain_values():
    v = to_plain({"a": np.float32(0.5), "b": np.int64(3), "c": np.bool_(True), 4: _Cfg((1, 2), np.eye(2))})
    assert v == {"a": 0.5, "b": 3, "c": True, "4": {"q": [1, 2], "gain": [[1.0, 0.0], [0.0, 1.0]]}}
    assert type(v["a"]) is float and type(v["b"]) is int and type(v["c"]) is bool


def test_json_mode_makes_non_finite_floats_json_safe():
    raw = [math.nan, math.inf, -np.inf, 1.0]
    kept = to_plain(raw)
    assert math.isnan(kept[0]) and kept[1:] == [math.inf, -math.inf, 1.0]
    safe = to_plain(raw, json=True)
    assert safe == [None, "inf", "-inf", 1.0]
    assert json.loads(json.dumps(safe, allow_nan=False)) == safe
