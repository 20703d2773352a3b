"""vsdrake.resources: the data folders (the checkout's here; the wheel's in tests/test_wheel.py)."""

from pathlib import Path

import pytest

from vsdrake.resources import data_dir


def test_data_folders_are_the_checkouts_in_a_checkout():
    root = Path(__file__).resolve().parents[1]
    assert data_dir("models") == root / "models" and (data_dir("models") / "scene.yaml").is_file()
    assert data_dir("sweeps") == root / "sweeps" and any(data_dir("sweeps").glob("*.yaml"))
    with pytest.raises(ValueError, match=r"unknown data folder 'notebooks'; valid: \['models', 'sweeps'\]"):
        data_dir("notebooks")
