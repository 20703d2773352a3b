"""The sweep tests sweep ``python:vsdrake_sweep_fixtures:*`` functions: allow that module (and only it).

A python target is code execution, refused unless allowed (docs/sweeps.md, "Reliability"); the variable reaches
the CLI subprocesses these tests start, too. ``tests/reliability`` checks the refusal without it.
"""

import os

from vsdrake.sweeps.spec import ALLOW_PYTHON_ENV

FIXTURES_MODULE = "vsdrake_sweep_fixtures"

_allowed = [m for m in os.environ.get(ALLOW_PYTHON_ENV, "").split(",") if m.strip()]
if FIXTURES_MODULE not in _allowed:
    os.environ[ALLOW_PYTHON_ENV] = ",".join([*_allowed, FIXTURES_MODULE])
