"""Typed loading of sweep files: :func:`vsdrake.config.from_dict` under the names the sweep code uses.

Errors inside optional nested specs (``grid: GridSpec | None``) and from a spec's own checks
keep their key path (``vsdrake.config`` does this for every config).
"""

from __future__ import annotations

from vsdrake.config import _convert as typed_value
from vsdrake.config import from_dict as typed

__all__ = ["typed", "typed_value"]
