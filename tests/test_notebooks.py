"""Every notebook executes headless (short durations via VSDRAKE_SMOKE=1), shows Meshcat inline and prints no
raw dicts."""

import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes(path, monkeypatch):
    monkeypatch.setenv("VSDRAKE_SMOKE", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    errors = [o for o in outputs if o.get("output_type") == "error"]
    assert not errors
    # Meshcat inline: an iframe of the live server or the embedded recording (vsdrake.show)
    html = ["".join(o.get("data", {}).get("text/html", "")) for o in outputs]
    assert any("<iframe" in h for h in html), f"{path.name} shows no Meshcat inline"
    # no raw dicts: metrics go through tables (vsdrake.metrics_table) or sentences
    texts = ["".join(o.get("text", "")) + "".join(o.get("data", {}).get("text/plain", "")) for o in outputs]
    raw = [line for t in texts for line in t.splitlines() if re.search(r"\{'[^']+': ", line)]
    assert not raw, f"{path.name} prints raw dicts: {raw[:3]}"


def test_there_are_notebooks():
    assert NOTEBOOKS, "notebooks/ is empty"
