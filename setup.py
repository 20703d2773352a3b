"""Build hook: copy the top-level ``models/`` and ``sweeps/`` into the wheel as ``vsdrake/_data/`` (package data).

Everything else is in pyproject.toml. The folders stay at the top of the repository (the layout
the project's users know); :func:`vsdrake.resources.data_dir` finds either copy.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


class BuildPyWithData(build_py):
    def run(self):
        super().run()
        for name in ("models", "sweeps"):
            src = ROOT / name
            if src.is_dir():  # an sdist without them builds a wheel without them (data_dir then explains)
                shutil.copytree(
                    src,
                    Path(self.build_lib) / "vsdrake" / "_data" / name,
                    dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
                )


setup(cmdclass={"build_py": BuildPyWithData})
