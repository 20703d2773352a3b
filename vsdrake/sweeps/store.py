"""A sweep's output directory: the Parquet dataset of rows, the manifest and the sweep file.

::

    DIR/
      sweep.yaml              the sweep file as run (copied)
      manifest.json           sweep name, code version, and every task: key, studies, params
      rows/<task key>.parquet one file per finished task, written atomically as it completes
      report/                 written by `vsdrake report DIR`

      .lock                   held (flock) by the one `vsdrake sweep` writing DIR; holds its pid
      rows/.damaged/          row files that could not be read, moved aside on resume

A row file appears only complete (written to a hidden temporary file, flushed to disk, then
renamed), so a killed or interrupted sweep leaves only whole rows; leftover temporary files are
removed on the next run. A task is finished when its row file exists and reads back as a row of
that task (:func:`damaged_rows`): a file damaged some other way (a full disk, a copy cut short)
is moved to ``rows/.damaged/`` and its task redone.
"""

from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import json
import os
import warnings
from pathlib import Path

from vsdrake.sweeps.spec import SweepError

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
    "damaged_rows",
    "set_aside",
    "OutLock",
    "LOCK",
    "DAMAGED",
]

ROWS = "rows"
MANIFEST = "manifest.json"
SWEEP_COPY = "sweep.yaml"
LOCK = ".lock"
DAMAGED = ".damaged"
_TMP_PREFIX = ".tmp-"
_STATUSES = ("ok", "failed")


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
    _fsync(tmp)  # the data reaches the disk before the name does: a crash leaves no empty or short row file
    os.replace(tmp, path)
    _fsync(path.parent)
    return path


def _fsync(path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _row_problem(path: Path) -> str | None:
    """Why ``path`` is not a readable row of task ``path.stem`` (None when it is one)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path, columns=["task_key", "status", "error_type"])
        (key,), (status,), (error_type,) = (table.column(i).to_pylist() for i in range(3))
    except Exception as e:  # noqa: BLE001 - ArrowInvalid (truncated), OSError, a missing column, not one row
        return f"cannot be read as a row ({type(e).__name__}: {str(e)[:200]})"
    if key != path.stem:
        return f"holds task_key {key!r}, not {path.stem!r}"
    if status not in _STATUSES:
        return f"has status {status!r}, not one of {list(_STATUSES)}"
    if status == "failed" and error_type in (None, "", "NoneType"):
        return "records a failure without an error (a lost result recorded as a failure by an older vsdrake)"
    return None


def damaged_rows(out, keys) -> dict[str, str]:
    """Task key -> what is wrong, for those of ``keys`` whose row file exists but is not a valid row of that task."""
    bad = {}
    for key in keys:
        path = row_path(out, key)
        if path.is_file():
            problem = _row_problem(path)
            if problem is not None:
                bad[key] = problem
    return bad


def set_aside(out, keys) -> Path:
    """Move the row files of ``keys`` to ``rows/.damaged/`` (kept for a look, never read); return that folder."""
    folder = Path(out) / ROWS / DAMAGED
    folder.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S")
    for key in keys:
        path = row_path(out, key)
        if path.is_file():
            os.replace(path, folder / f"{path.name}.{stamp}")
    return folder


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
        if not path.is_file():
            continue
        try:
            status = pq.read_table(path, columns=["status"]).column(0)[0].as_py()
        except Exception:  # noqa: BLE001 - a damaged row is no result: run it again
            status = None
        if status != "ok":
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
    tables, damaged = [], []
    for p in paths:
        try:
            table = pq.read_table(p)
            mine = table.num_rows == 1 and table.column("task_key")[0].as_py() == p.stem
        except Exception:  # noqa: BLE001 - a damaged row file: report the others, resume redoes it
            mine = False
        if mine:
            tables.append(table)
        else:
            damaged.append(p.name)
    if damaged:
        warnings.warn(
            f"{len(damaged)} row file(s) in {rows} cannot be read (or hold another task's row) and are left out: "
            f"{damaged[:5]}; "
            "re-running the sweep command moves them to rows/.damaged/ and redoes their tasks",
            stacklevel=2,
        )
    if not tables:
        return pd.DataFrame()
    table = pa.concat_tables(tables, promote_options="permissive")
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
    """The manifest, or None when there is none; SweepError (naming the file) when it cannot be read."""
    path = Path(out) / MANIFEST
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text())
    except (ValueError, OSError) as e:  # JSONDecodeError, UnicodeDecodeError, a read error
        problem = f"{type(e).__name__}: {str(e)[:200]}"
    else:
        if isinstance(manifest, dict) and isinstance(manifest.get("tasks"), list):
            return manifest
        problem = f"a JSON {type(manifest).__name__} without a task list, not a sweep manifest"
    raise SweepError(
        f"{path} is damaged ({problem}): delete it and re-run the sweep command that wrote this directory, "
        "which writes it again (the finished rows in rows/ are kept and reused)"
    )


class OutLock:
    """An exclusive lock on a sweep directory: ``flock`` on ``DIR/.lock``, for one writing ``vsdrake sweep``.

    A second writer is refused at once (SweepError naming the directory and the holder's pid). The lock is the
    open file, so a killed holder leaves no stale lock. On release the lock file is removed, and so is the
    directory (with the parents this lock created) if nothing else was written into it. Readers (``report``)
    need no lock.
    """

    def __init__(self, out):
        self.out = Path(out)
        self.path = self.out / LOCK
        self._fd = None
        self._created: list[Path] = []

    def __enter__(self):
        missing = []
        parent = self.out
        while not parent.exists():
            missing.append(parent)
            parent = parent.parent
        self.out.mkdir(parents=True, exist_ok=True)
        self._created = missing  # innermost first
        try:
            self._acquire()
        except BaseException:
            self._remove_created()
            raise
        return self

    def _acquire(self):
        for _ in range(100):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                os.close(fd)
                if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise SweepError(f"--out {self.out}: cannot lock {self.path} ({e})") from None
                raise SweepError(
                    f"--out {self.out} is in use by another sweep ({self._holder()} holds {self.path}); "
                    "wait until it finishes or choose another directory"
                ) from None
            try:  # the holder before us may have removed the file after we opened it: lock the one on disk
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self._fd = fd
                return
            os.close(fd)
        raise SweepError(f"--out {self.out}: could not lock {self.path} (it keeps being replaced)")  # pragma: no cover

    def _holder(self) -> str:
        try:
            pid = self.path.read_text().strip()
        except OSError:
            pid = ""
        return f"pid {pid}" if pid.isdigit() else "a process whose pid is not recorded yet"

    def _remove_created(self):
        for d in self._created:
            try:
                d.rmdir()
            except OSError:  # not empty (or gone): keep it
                break

    def __exit__(self, *exc):
        if self._fd is not None:
            try:
                self.path.unlink(missing_ok=True)  # while still holding it; a waiter re-checks the inode
            finally:
                os.close(self._fd)
                self._fd = None
        self._remove_created()
        return False
