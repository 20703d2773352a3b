"""One exception family: everything vsdrake raises for bad input is a VsdrakeError (and still a ValueError,
TypeError, ... as before)."""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import pytest

from vsdrake.config import ConfigError
from vsdrake.errors import InvalidArgumentError, InvalidTypeError, VsdrakeError

PACKAGE = Path(__file__).resolve().parents[1] / "vsdrake"
MODULES = sorted(
    ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
    for p in PACKAGE.rglob("*.py")
    if "_data" not in p.parts and p.name != "__main__.py"
)


def test_every_exception_class_vsdrake_defines_is_a_vsdrake_error():
    classes = {}
    for name in MODULES:
        for attr, obj in vars(importlib.import_module(name)).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__.startswith("vsdrake"):
                classes[f"{obj.__module__}.{obj.__qualname__}"] = obj
    assert len(classes) > 20
    outside = sorted(k for k, c in classes.items() if not issubclass(c, VsdrakeError))
    assert not outside, f"exception classes outside the VsdrakeError family: {outside}"


def test_no_bare_builtin_errors_are_raised():
    """``raise ValueError(...)`` / ``TypeError(...)`` would leave the family: raise InvalidArgumentError /
    InvalidTypeError (or a more specific VsdrakeError) instead."""
    bare = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if "_data" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Raise)
                and isinstance(node.exc, ast.Call)
                and isinstance(node.exc.func, ast.Name)
                and node.exc.func.id in ("ValueError", "TypeError")
            ):
                bare.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}: {node.exc.func.id}")
    assert not bare, "\n".join(bare)


@pytest.mark.parametrize(
    "cls, builtin", [(InvalidArgumentError, ValueError), (InvalidTypeError, TypeError), (ConfigError, ValueError)]
)
def test_the_family_keeps_the_builtin_base(cls, builtin):
    assert issubclass(cls, VsdrakeError) and issubclass(cls, builtin)


def test_a_bad_scenario_option_is_a_vsdrake_error():
    from vsdrake.diagrams.tool_system import ToolScenario

    with pytest.raises(VsdrakeError, match="dls_delta must be a finite number >= 0"):
        ToolScenario(q_start_deg=[0.0] * 6, dls_delta=0.0)
    with pytest.raises(VsdrakeError, match="q_start_deg must be 6 finite angles"):
        ToolScenario(q_start_deg=[0.0] * 5)
