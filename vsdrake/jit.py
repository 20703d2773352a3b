"""Optional numba compilation of the per-update kernels (issue 17, item 1).

The controller, the maps and the single-pose IK run once per 2 ms update in every MIMO simulation;
on NumPy their small-array overhead (tens of us per call) is most of the Python time. With numba
installed (a dependency, wheels for CPython 3.10-3.14 on Linux, macOS and Windows) the kernels in
``kinematics.kernels``, ``maps.kernels`` and ``control.kernels`` are compiled on first use and cached
on disk (``cache=True``: next to the source, or in numba's per-user cache directory when the install is
read-only). Without numba, or with ``VSDRAKE_NO_NUMBA=1`` in the environment, every caller takes its
NumPy reference path instead (the same equations; tests check both agree to 1e-9).
"""

from __future__ import annotations

import os

__all__ = ["ENABLED", "njit"]

try:
    if os.environ.get("VSDRAKE_NO_NUMBA", "").strip() not in ("", "0"):
        raise ImportError("VSDRAKE_NO_NUMBA is set")
    import numba as _numba
except ImportError:  # the NumPy reference paths are used
    _numba = None

#: True when the compiled kernels are used.
ENABLED = _numba is not None


def njit(fn):
    """``numba.njit(cache=True)`` when numba is available, else ``fn`` itself (pure Python, same results)."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)
