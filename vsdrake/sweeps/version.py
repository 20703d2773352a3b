"""The code version that keys every sweep task (with its parameters).

``code_version()`` is ``"<vsdrake version>+<12 hex digits>"``. The digits are a SHA-256 over

- every ``.py`` and ``.yaml`` file in the ``vsdrake`` package, except the modules that only
  present results (:data:`PRESENTATION_ONLY`): editing a plot does not invalidate a sweep;
- every file under ``models/`` (the robot, camera and scene descriptions the runs load);
- the installed versions of the numerical dependencies (:data:`NUMERIC_PACKAGES`).

``VSDRAKE_CODE_VERSION`` in the environment replaces the hash with its value, e.g. a release
tag on a cluster where every node installs that release (the user then vouches that all run the
same code; the test suite sets it because the tree it runs in may be edited meanwhile).

It does not use ``git describe``: a worker installed from a wheel or a copied tree has no
repository, and a dirty tree would give the same describe string for different code. The
git description, when there is one, is recorded in the sweep's manifest for information only.
"""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
from importlib import metadata
from pathlib import Path

from vsdrake import jit
from vsdrake.resources import data_dir

__all__ = ["code_version", "ENV_OVERRIDE", "git_describe", "source_files", "PRESENTATION_ONLY", "NUMERIC_PACKAGES"]

PACKAGE_DIR = Path(__file__).resolve().parents[1]
MODELS_DIR = data_dir("models")

#: Package-relative modules that do not change what a task computes.
PRESENTATION_ONLY = frozenset(
    {
        "cli.py",
        "__main__.py",
        "sweeps/commands.py",
        "sweeps/progress.py",
        "sweeps/report.py",
    }
)

#: Distributions whose version changes the numbers a run produces.
NUMERIC_PACKAGES = ("drake", "numpy", "scipy", "control", "opencv-python-headless", "numba")


def _package_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "none"


def source_files() -> list[tuple[str, Path]]:
    """(label, path) of every file hashed into the code version, in a fixed order."""
    files = []
    for path in sorted(PACKAGE_DIR.rglob("*")):
        rel = path.relative_to(PACKAGE_DIR).as_posix()
        if (
            path.suffix in (".py", ".yaml")
            and "__pycache__" not in rel
            and rel not in PRESENTATION_ONLY
            and not rel.startswith("_data/")
        ):  # a wheel's data: hashed below as models/
            files.append((f"vsdrake/{rel}", path))
    if MODELS_DIR.is_dir():
        for path in sorted(MODELS_DIR.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                files.append((f"models/{path.relative_to(MODELS_DIR).as_posix()}", path))
    return files


ENV_OVERRIDE = "VSDRAKE_CODE_VERSION"


def code_version() -> str:
    """``"<vsdrake version>+<hash>"`` of this process's vsdrake sources, models and numeric packages."""
    return os.environ.get(ENV_OVERRIDE) or hashed_version()


@functools.lru_cache(maxsize=1)
def hashed_version() -> str:
    h = hashlib.sha256()
    for label, path in source_files():
        h.update(label.encode())
        h.update(b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    for name in NUMERIC_PACKAGES:
        h.update(f"{name}=={_package_version(name)}\n".encode())
    # compiled kernels or the NumPy reference paths: equal to ~1e-9, not bit for bit
    h.update(f"jit={jit.ENABLED}\n".encode())
    return f"{_package_version('vsdrake')}+{h.hexdigest()[:12]}"


def git_describe() -> str | None:
    """``git describe --always --dirty`` of the source tree, or None outside a repository."""
    try:
        r = subprocess.run(
            ["git", "describe", "--always", "--dirty"], cwd=PACKAGE_DIR, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() or None if r.returncode == 0 else None
