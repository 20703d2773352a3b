"""A sweep's output directory: the Parquet dataset of rows, the manifest and the sweep file.

::

    DIR/
      sweep.yaml              the sweep file as run (copied)
      manifest.json           sweep name, code version, and every task: key, studies, params
      rows/<task key>.parquet one file per finished task, written atomically as it completes
      report/                 written by `vsdrake report DIR`

A row file appears only complete (written to a hidden temporary file, then renamed), so a
killed or interrupted sweep leaves only whole rows; leftover temporary files are removed on
the next run. A task is finished when its row file exists.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path

__all__ = [
    "ROWS",
    "MANIFEST",
    "SWEEP_COPY",
    "row_path",
    "write_row",
    "finished_keys",
    "read_rows",
    "write_manifest",
    "read_manifest",
    "write_json_atomic",
    "clean_temporaries",
]

ROWS = "rows"
MANIFEST = "manifest.json"
SWEEP_COPY = "sweep.yaml"
_TMP_PREFIX = ".tmp-"


def row_path(out, key: str) -> Path:
    return Path(out) / ROWS / f"{key}.parquet"


def _row_table(row: dict):
    import pyarrow as pa

    return pa.table({k: [v] for k, v in row.items()})


def write_row(out, row: dict) -> Path:
    """Write ``row`` as ``rows/<task_key>.parquet`` (atomically)."""
    import pyarrow.parquet as pq

    path = row_path(out, row["task_key"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{_TMP_PREFIX}{os.getpid()}-{path.name}")
    pq.write_table(_row_table(row), tmp)
    os.replace(tmp, path)
    return path


def clean_temporaries(out) -> int:
    """Remove half-written row files left by a killed client; return how many."""
    rows = Path(out) / ROWS
    n = 0
    if rows.is_dir():
        for p in rows.glob(f"{_TMP_PREFIX}*"):
            p.unlink(missing_ok=True)
            n += 1
    return n


def finished_keys(out) -> set[str]:
    rows = Path(out) / ROWS
    if not rows.is_dir():
        return set()
    return {p.stem for p in rows.glob("*.parquet") if not p.name.startswith(_TMP_PREFIX)}


def failed_keys(out, keys) -> set[str]:
    """Those of ``keys`` whose row records a failure."""
    import pyarrow.parquet as pq

    bad = set()
    for key in keys:
        path = row_path(out, key)
        if path.is_file() and pq.read_table(path, columns=["status"]).column(0)[0].as_py() != "ok":
            bad.add(key)
    return bad


def read_rows(out, keys=None):
    """All rows (or those of ``keys``) as a pandas DataFrame; columns missing in a row are null."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = Path(out) / ROWS
    paths = sorted(p for p in rows.glob("*.parquet") if not p.name.startswith(_TMP_PREFIX)) if rows.is_dir() else []
    if keys is not None:
        keys = set(keys)
        paths = [p for p in paths if p.stem in keys]
    if not paths:
        return pd.DataFrame()
    table = pa.concat_tables([pq.read_table(p) for p in paths], promote_options="permissive")
    return table.to_pandas()


def write_json_atomic(path, data) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{_TMP_PREFIX}{path.name}")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True, allow_nan=True) + "\n")
    os.replace(tmp, path)


def write_manifest(out, manifest: dict) -> None:
    manifest = dict(manifest, updated=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
    write_json_atomic(Path(out) / MANIFEST, manifest)


def read_manifest(out) -> dict | None:
    path = Path(out) / MANIFEST
    if not path.is_file():
        return None
    return json.loads(path.read_text())
