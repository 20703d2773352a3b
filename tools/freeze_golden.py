#!/usr/bin/env python
"""Freeze (or compare against) a golden file of the scenario metrics, so that a later change can
show which numbers it changed and which it did not.

Every scenario that ``vsdrake run NAME --out DIR`` runs is run in its default mode (model
features, the shipped defaults), each in a fresh ``python -m vsdrake run`` process (no state
shared between scenarios, the same path as the command line), into a temporary directory.
Every ``metrics.json`` it writes is collected, keyed by its path relative to the output
directory (``full-sequence`` writes one per stage plus a summary). Host-dependent fields
(measured wall times and what is derived from them, absolute paths; see :data:`STRIPPED`) are
removed; everything else, including the simulated times (``settling_time_s``, ``sim_time_s``,
...), is kept exactly: the file stores floats as Python's ``repr`` (round-trip) via ``json``.

Not run: ``scene`` (that is ``vsdrake view``, not ``vsdrake run``) and ``headline`` (it only
re-runs tool-scenario-1..3 and visual-scenario-1..2, which are captured on their own).
``full-sequence`` runs with ``--features model`` (its shipped default is rendered images).

Usage::

    python tools/freeze_golden.py                       # write tests/golden/metrics_2026-12-17.json
    python tools/freeze_golden.py --out other.json      # somewhere else
    python tools/freeze_golden.py --compare             # re-run, list what differs from the golden file
    python tools/freeze_golden.py --compare --only tool-scenario-1 visual-scenario-1

The code under test is the ``vsdrake`` of the repository this script is in (its root is put
first on ``PYTHONPATH`` of the child processes and checked), so the script can also be run from
a clean ``git worktree`` of a commit. The header records that commit, whether the tree had local
changes under ``vsdrake/`` or ``models/``, vsdrake's code version (its source hash) and the
versions of the numerical packages. The header holds no time stamp, so freezing the same code
twice gives the same bytes.

``tests/golden/test_golden_metrics.py`` imports :func:`run_scenario_metrics` and
:func:`diff` from here and checks the fast scenarios against the golden file exactly.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GOLDEN = REPO / "tests" / "golden" / "metrics_2026-12-17-speed.json"
#: The file frozen before the rest of the speed issue (17) and the converged metric: the compiled visual maps and
#: phi moved the visual runs' numbers (and full-sequence's stage 2) at the rounding level only; the tool runs did not
#: move; every MIMO run gained ``converged``, ``converged_note`` and ``markers_in_view_at_end``.
BEFORE_SPEED = REPO / "tests" / "golden" / "metrics_2026-12-17-fidelity.json"
#: The file frozen before the fidelity and speed issues (16, 17): the compiled per-update kernels (numba) moved
#: numbers only at the rounding level, and every run gained its provenance (reconstruction flags);
#: ``VSDRAKE_NO_NUMBA=1`` (the NumPy reference paths) must still reproduce it (only new keys may appear).
BEFORE_FIDELITY = REPO / "tests" / "golden" / "metrics_2026-12-17-limits.json"
#: The file frozen before the actuator limits (issue 13: ``limits: ideal | irb4600``): with ``--set limits=ideal``
#: every scenario must still reproduce it (only the limits study's new keys may appear).
BEFORE_LIMITS = REPO / "tests" / "golden" / "metrics_2026-12-17-kinematic-dls.json"
#: The file frozen before eq. (6.34)'s damping followed the arm's singularity measure instead of the feature
#: Jacobian's sigma_min (docs/errata.md X4): ``--set dls_measure=features`` must still reproduce it.
BEFORE_KINEMATIC_DLS = REPO / "tests" / "golden" / "metrics_2026-12-17-constellation.json"
#: The file frozen before the reference scene's tool layout changed to "constellation" (docs/errata.md
#: V11): the dissertation's on-axis layout (``--set tool_layout=dissertation``, with ``dls_measure=features``)
#: must still reproduce it.
BEFORE_CONSTELLATION = REPO / "tests" / "golden" / "metrics_2026-12-17.json"
FORMAT = 1

#: Scenarios ``vsdrake list`` shows that are not captured, and why.
SKIPPED = {
    "scene": "run by `vsdrake view` (a Meshcat animation), not by `vsdrake run`; it writes no metrics",
    "headline": "composite: re-runs tool-scenario-1..3 and visual-scenario-1..2 (+ feedback only), captured "
    "individually",
}

#: Extra ``vsdrake run`` options per scenario (all others: none, i.e. the shipped defaults).
EXTRA_ARGS = {
    "full-sequence": ["--features", "model"],
}

#: Keys removed wherever they occur (any nesting depth), with the reason.
STRIPPED = {
    "wall_time_s": "measured wall-clock time (time.perf_counter) of a run or stage: host- and load-dependent",
    "stage_wall_time_s": "measured wall-clock time of a full-sequence stage",
    "sim_wall_s": "measured wall-clock time of the stage-1 diagram simulation (full-sequence)",
    "real_time_factor": "simulated time / measured wall time: host- and load-dependent",
    "realtime_factor": "simulated time / measured wall time: host- and load-dependent",
}

#: Safety net: any other key whose name matches is removed too (reason: the pattern).
STRIPPED_PATTERNS = {
    r"wall": "name contains 'wall' (a measured wall time)",
    r"elapsed": "name contains 'elapsed' (a measured time)",
    r"timing": "name contains 'timing' (a measured time)",
    r"real_?time": "name contains 'realtime'/'real_time' (derived from a measured wall time)",
    r"version": "name contains 'version' (software version; recorded once in the header instead)",
    r"(^|_)git(_|$)": "name is/contains 'git' (repository state; recorded once in the header instead)",
    r"hostname|(^|_)host(_|$)|(^|_)pid(_|$)": "host/process identity",
}

#: String values that are absolute paths (the temporary output directory, the recording file, ...)
#: are removed with this reason, under whatever key they occur.
PATH_REASON = "absolute path (of the temporary output directory or a file in it): host- and run-dependent"

#: Fields found not to be bit-reproducible between two runs on the same machine (key path -> reason);
#: they are stripped too. Empty: two freezes on the same machine gave byte-identical files.
NONDETERMINISTIC: dict[str, str] = {}


# -- running ----------------------------------------------------------------------------------
def child_env() -> dict:
    """Environment of the ``vsdrake run`` processes: this repository's vsdrake first on the path."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("VSDRAKE_CODE_VERSION", None)  # the header's code version is the real source hash
    env.setdefault("MPLBACKEND", "Agg")
    return env


def _python(code: str) -> str:
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, env=child_env(), capture_output=True, text=True, check=True
    )
    return r.stdout.strip()


def check_vsdrake_is_this_repository() -> None:
    where = Path(_python("import vsdrake, os; print(os.path.dirname(vsdrake.__file__))")).resolve()
    if where != REPO / "vsdrake":
        raise RuntimeError(f"the child processes import vsdrake from {where}, not from {REPO / 'vsdrake'}")


def runnable_scenarios() -> list[str]:
    """The ``vsdrake run`` scenarios in registry order, without :data:`SKIPPED`."""
    names = json.loads(
        _python("import json; from vsdrake.scenarios.registry import scenarios; print(json.dumps(list(scenarios())))")
    )
    return [n for n in names if n not in SKIPPED]


def command(name: str) -> list[str]:
    """The ``vsdrake run`` arguments (without ``--out``) of scenario ``name``."""
    return ["run", name, *EXTRA_ARGS.get(name, [])]


def run_raw(name: str, out: Path, extra_args=(), env: dict | None = None) -> dict[str, dict]:
    """Run scenario ``name`` into ``out`` in a fresh process (``env``: extra environment variables, e.g.
    ``{"VSDRAKE_NO_NUMBA": "1"}`` for the NumPy reference paths); return {relative path: metrics.json contents}."""
    out = Path(out)
    r = subprocess.run(
        [sys.executable, "-m", "vsdrake", *command(name), *extra_args, "--out", str(out)],
        cwd=REPO,
        env={**child_env(), **(env or {})},
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        raise RuntimeError(f"vsdrake {' '.join(command(name))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    found = {p.relative_to(out).as_posix(): json.loads(p.read_text()) for p in sorted(out.rglob("metrics.json"))}
    if "metrics.json" not in found:
        raise RuntimeError(f"{name} wrote no metrics.json in {out}")
    return found


# -- stripping --------------------------------------------------------------------------------
def strip_reason(key: str, value, path: str) -> str | None:
    """Why ``key`` (at key path ``path``) is removed, or None to keep it."""
    if path in NONDETERMINISTIC:
        return NONDETERMINISTIC[path]
    if key in STRIPPED:
        return STRIPPED[key]
    for pattern, reason in STRIPPED_PATTERNS.items():
        if re.search(pattern, key, re.IGNORECASE):
            return reason
    if isinstance(value, str) and os.path.isabs(value):
        return PATH_REASON
    return None


def strip(value, path: str = "", stripped: dict | None = None):
    """``value`` without the host-dependent fields; their key -> set of reasons goes into ``stripped``."""
    if isinstance(value, dict):
        kept = {}
        for k, v in value.items():
            p = f"{path}/{k}"
            reason = strip_reason(k, v, p)
            if reason is None:
                kept[k] = strip(v, p, stripped)
            elif stripped is not None:
                entry = stripped.setdefault(k, {"reasons": set(), "occurrences": 0})
                entry["reasons"].add(reason)
                entry["occurrences"] += 1
        return kept
    if isinstance(value, list):
        return [strip(v, f"{path}/{i}", stripped) for i, v in enumerate(value)]
    if isinstance(value, str) and os.path.isabs(value):  # a path inside a list
        raise ValueError(f"absolute path {value!r} at {path} inside a list: extend strip()")
    return value


def run_scenario_metrics(
    name: str, stripped: dict | None = None, workdir: Path | None = None, extra_args=(), env: dict | None = None
) -> dict[str, dict]:
    """Run ``name`` (fresh process, temporary directory); return its stripped metrics by relative path.

    This is what the golden file holds under ``scenarios[name]["metrics"]``; ``extra_args`` are more
    ``vsdrake run`` options (e.g. ``["--set", "tool_layout=dissertation"]``).
    """
    with tempfile.TemporaryDirectory(prefix=f"golden-{name}-", dir=workdir) as tmp:
        raw = run_raw(name, Path(tmp) / "out", extra_args, env)
    return {rel: strip(m, f"{name}/{rel}", stripped) for rel, m in raw.items()}


# -- comparing --------------------------------------------------------------------------------
def _same(a, b) -> bool:
    """Exact equality that also tells 1, 1.0 and True apart (and -0.0 from 0.0)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b) or (math.isnan(a) and math.isnan(b))
    return a == b


def diff(golden, now, path: str = "") -> list[str]:
    """Every difference between ``golden`` and ``now`` as ``"key/path: golden=... now=..."`` (empty: equal)."""
    if isinstance(golden, dict) and isinstance(now, dict):
        out = []
        for k in sorted(set(golden) | set(now), key=str):
            p = f"{path}/{k}"
            if k not in now:
                out.append(f"{p}: only in golden ({golden[k]!r:.80})")
            elif k not in golden:
                out.append(f"{p}: new ({now[k]!r:.80})")
            else:
                out += diff(golden[k], now[k], p)
        return out
    if isinstance(golden, list) and isinstance(now, list):
        if len(golden) != len(now):
            return [f"{path}: length golden={len(golden)} now={len(now)}"]
        return [d for i, (g, n) in enumerate(zip(golden, now)) for d in diff(g, n, f"{path}/{i}")]
    if _same(golden, now):
        return []
    return [f"{path}: golden={golden!r} now={now!r}"]


def load_golden(path: Path | str = GOLDEN) -> dict:
    return json.loads(Path(path).read_text())


# -- the header -------------------------------------------------------------------------------
def _git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=True).stdout


def header(names: list[str], stripped: dict) -> dict:
    versions = json.loads(
        _python(
            "import json, platform; from importlib import metadata as m; from vsdrake.sweeps import version as v; "
            "print(json.dumps({'code_version': v.code_version(), 'python': platform.python_version(), "
            "**{n: v._package_version(n) for n in ('drake', 'numpy', 'scipy', 'control', 'opencv-python-headless', 'numba')}}))"
        )
    )
    dirty = [
        line
        for line in _git("status", "--porcelain", "--untracked-files=all", "--", "vsdrake", "models").splitlines()
        if line.strip() and "__pycache__" not in line
    ]
    return {
        "format": FORMAT,
        "what": "stripped metrics.json of every `vsdrake run` scenario in its default mode, by scenario and by "
        "path relative to --out; written by tools/freeze_golden.py",
        "git_commit": _git("rev-parse", "HEAD").strip(),
        "tree_changes_under_vsdrake_and_models": dirty,
        "vsdrake_code_version": versions.pop("code_version"),
        "versions": versions,
        "machine": platform.machine(),
        "command": "python -m vsdrake run NAME [EXTRA] --out TMPDIR (one fresh process per scenario)",
        "scenarios": {n: "vsdrake " + " ".join(command(n)) for n in names},
        "skipped": SKIPPED,
        "floats": "json of Python floats (repr: round-trips to the same double); NaN is written by vsdrake as "
        'null and +-inf as "inf"/"-inf"',
        "stripped_keys": {
            k: {"reason": "; ".join(sorted(v["reasons"])), "occurrences": v["occurrences"]}
            for k, v in sorted(stripped.items())
        },
        "strip_rules": {
            "keys": STRIPPED,
            "key_patterns": STRIPPED_PATTERNS,
            "values": "any string value that is an absolute path: " + PATH_REASON,
            "kept": "simulated times (settling_time_s, sim_time_s, peak_time_s, t_s, ...) are deterministic and "
            "kept; sim_time_s is simulated seconds (summed over runs in the SISO scenarios)",
        },
        "nondeterministic": NONDETERMINISTIC or "none found: two freezes on the same machine gave identical files",
    }


def freeze(names: list[str], jobs: int = 1, log=sys.stderr) -> dict:
    """Run ``names`` and return the golden document (header + stripped metrics)."""
    check_vsdrake_is_this_repository()
    per: dict[str, dict] = {}
    stripped_per: dict[str, dict] = {}
    t_all = time.perf_counter()

    def one(name):
        t0 = time.perf_counter()
        stripped_per[name] = {}
        per[name] = run_scenario_metrics(name, stripped_per[name])
        print(f"  {name}: {len(per[name])} metrics.json, {time.perf_counter() - t0:.1f} s", file=log, flush=True)

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        list(pool.map(one, names))
    stripped: dict[str, dict] = {}
    for name in names:  # merge in a fixed order
        for k, v in stripped_per[name].items():
            e = stripped.setdefault(k, {"reasons": set(), "occurrences": 0})
            e["reasons"] |= v["reasons"]
            e["occurrences"] += v["occurrences"]
    print(f"ran {len(names)} scenarios in {time.perf_counter() - t_all:.1f} s", file=log, flush=True)
    return {
        "header": header(names, stripped),
        "scenarios": {n: {"command": "vsdrake " + " ".join(command(n)), "metrics": per[n]} for n in names},
    }


def dumps(doc: dict) -> str:
    return json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--out", type=Path, default=GOLDEN, help=f"golden file to write (default: {GOLDEN.relative_to(REPO)})"
    )
    p.add_argument("--only", nargs="+", default=None, metavar="NAME", help="just these scenarios")
    p.add_argument("--jobs", type=int, default=1, help="scenarios run at the same time (default 1)")
    p.add_argument(
        "--compare",
        nargs="?",
        const=GOLDEN,
        type=Path,
        default=None,
        metavar="GOLDEN",
        help="do not write: re-run and list the differences from GOLDEN (default: the golden file)",
    )
    args = p.parse_args(argv)
    names = runnable_scenarios()
    if args.only:
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            p.error(f"unknown or skipped scenario(s) {unknown}; runnable: {names}")
        names = [n for n in names if n in args.only]
    doc = freeze(names, jobs=args.jobs)
    if args.compare is None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(dumps(doc))
        print(f"wrote {args.out}", file=sys.stderr)
        return 0
    golden = load_golden(args.compare)
    changed = 0
    for name in names:
        if name not in golden["scenarios"]:
            print(f"{name}: not in {args.compare}")
            changed += 1
            continue
        d = diff(golden["scenarios"][name]["metrics"], doc["scenarios"][name]["metrics"], name)
        changed += bool(d)
        print(f"{name}: " + ("unchanged" if not d else f"{len(d)} difference(s)"))
        for line in d:
            print(f"  {line}")
    for key in ("git_commit", "vsdrake_code_version", "versions"):
        if golden["header"].get(key) != doc["header"].get(key):
            print(f"header {key}: golden={golden['header'].get(key)!r} now={doc['header'].get(key)!r}")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
