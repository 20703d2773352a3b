"""docs/errata.md stays honest: every test it names exists, every id is unique, and nothing is left pending."""

from __future__ import annotations

import collections
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ERRATA = (ROOT / "docs" / "errata.md").read_text()


def _test_names() -> tuple[set[str], set[str]]:
    defs, modules = set(), set()
    for path in (ROOT / "tests").rglob("*.py"):
        modules.add(path.stem)
        defs |= set(re.findall(r"def (test_\w+)", path.read_text()))
    return defs, modules


def test_every_test_the_errata_name_exists():
    """A row's test is a test function or module of tests/ (``name*`` or ``name_`` stands for a family)."""
    defs, modules = _test_names()
    missing = []
    for name, star in re.findall(r"\b(test_\w+)(\*?)", ERRATA):
        if star or name.endswith("_"):
            ok = any(d.startswith(name) for d in defs)
        else:
            ok = name in defs or name in modules
        if not ok:
            missing.append(name)
    assert not missing, f"docs/errata.md names tests that do not exist: {sorted(set(missing))}"


def test_errata_ids_are_unique():
    ids = re.findall(r"^\| ([A-Z][A-Za-z0-9-]*\d+) ", ERRATA, re.M)
    assert len(ids) > 100
    assert [i for i, n in collections.Counter(ids).items() if n > 1] == []


def test_no_item_is_left_pending():
    """Every ⏳ ("belongs to a later issue") was resolved or turned into a measured row (issue 16: section 7 was stale)."""
    pending = [line[:120] for line in ERRATA.splitlines() if "⏳" in line and line.startswith(("|", "-"))]
    assert pending == []
