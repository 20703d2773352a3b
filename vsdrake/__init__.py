"""vsdrake: multi-robot image-based visual servoing (IRB 4600 + ZED 2) on Drake.

Three lines in a notebook::

    import vsdrake
    r = vsdrake.run("tool-scenario-1", features="rendered")
    r.metrics, r.series, r.plot()

``vsdrake.list_scenarios()`` lists what can run. The names here load lazily (PEP 562), so ``import vsdrake``
costs nothing until one is used; the building blocks live in the subpackages (docs/architecture.md).
"""

from __future__ import annotations

__all__ = ["run", "list_scenarios", "Result", "read_timeseries", "show", "metrics_table", "VsdrakeError"]


def __getattr__(name: str):
    if name in ("run", "list_scenarios", "Result", "read_timeseries", "show", "metrics_table"):
        from vsdrake import api

        return getattr(api, name)
    if name == "VsdrakeError":
        from vsdrake.errors import VsdrakeError

        return VsdrakeError
    raise AttributeError(f"module 'vsdrake' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
