"""Where vsdrake's data files live: ``models/`` (robot, cell and scene files) and ``sweeps/`` (shipped sweeps).

In a checkout (and an editable install) they are the repository's top-level folders. A wheel carries
them as package data, ``vsdrake/_data/models`` and ``vsdrake/_data/sweeps`` (copied there at build
time by ``setup.py``), found through :mod:`importlib.resources`, so an installed vsdrake runs outside
the checkout.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from vsdrake.errors import InvalidArgumentError

__all__ = ["DATA_FOLDERS", "data_dir"]

DATA_FOLDERS = ("models", "sweeps")


def data_dir(name: str) -> Path:
    """The folder ``name`` (``"models"`` or ``"sweeps"``): the package's copy if it has one, else the checkout's."""
    if name not in DATA_FOLDERS:
        raise InvalidArgumentError(f"unknown data folder {name!r}; valid: {list(DATA_FOLDERS)}")
    bundled = resources.files("vsdrake").joinpath("_data", name)
    if bundled.is_dir():
        return Path(str(bundled))
    checkout = Path(__file__).resolve().parents[1] / name
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(
        f"vsdrake's {name}/ folder is neither in the installed package ({bundled}) nor in a "
        f"checkout ({checkout}); reinstall vsdrake from its wheel or run from the repository"
    )
