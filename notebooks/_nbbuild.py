"""Shared helpers of the notebook generator scripts (``notebooks/_build_*.py``).

Each generator keeps its notebook's cells as raw strings so they can be reviewed
as plain Python; ``write_notebook`` stores the notebook without outputs.
"""

import hashlib
from pathlib import Path
from textwrap import dedent

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook


def md(text):
    return new_markdown_cell(dedent(text).strip())


def code(text):
    return new_code_cell(dedent(text).strip())


def write_notebook(cells, path):
    # deterministic cell ids (notebook name + position), so regenerating an unchanged notebook changes nothing
    for i, cell in enumerate(cells):
        cell["id"] = hashlib.sha1(f"{Path(path).name}:{i}".encode()).hexdigest()[:8]
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb.metadata["language_info"] = {"name": "python"}
    nbformat.validate(nb)
    nbformat.write(nb, path)
    print(f"wrote {path}")
