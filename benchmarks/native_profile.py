"""Where a model-mode MIMO run spends its time, C++ frames included (issue 17): a py-spy ``--native`` profile.

The Python-level profile of ``bench_mimo.py`` sees the LeafSystem callbacks only; the rest ("Drake +
dispatch") is C++. This samples one process running ``tool-scenario-1`` (model features, 2 ms controller; 2 s
simulated, three times after a warm-up) with py-spy's native unwinding and sorts the samples taken inside
``Simulator::AdvanceTo`` into what they were doing (a sample counts in every category whose frame it contains,
so the shares overlap where one category calls another, e.g. logging that triggers a Python map):

* ``derivatives``: the integrator's derivative evaluations (``EvalTimeDerivatives``), of which
  ``forward dynamics``: the plant's articulated-body algorithm, and ``inverse dynamics``: the C++
  feedback linearisation (``InverseDynamics::CalcOutputForce``, also reached from logging);
* ``logging``: the ``VectorLogSink`` publishes at 2 ms (they evaluate the logged outputs, some of them for the
  first time at that state: the switch's features, the map, the inverse dynamics, the motor electrics);
* ``discrete updates``: the controller, the switch (``HandleDiscreteUpdate``);
* ``cache invalidation``: Drake's dependency tracking (``DependencyTracker``) after every time and state change;
* ``Python``: samples inside a Python frame of this package (a LeafSystem callback and what it calls), and
  ``pybind11``: samples whose innermost frame is the binding layer itself (``pydrake/*.so``).

Needs ``py-spy`` (``pip install py-spy``; not a dependency of vsdrake). Run:

    .venv/bin/python benchmarks/native_profile.py [--raw /tmp/ts1.raw] [--rate 200] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKLOAD = """
from vsdrake.scenarios.mimo import run
run("tool-scenario-1", duration=0.1, features="model")
for _ in range(3):
    run("tool-scenario-1", duration=2.0, features="model")
"""

#: category -> substrings of a frame that put a sample in it
CATEGORIES = {
    "derivatives": ("EvalTimeDerivatives",),
    "forward dynamics": ("CalcForwardDynamicsContinuous",),
    "inverse dynamics": ("InverseDynamics<double>::CalcOutputForce",),
    "logging": ("VectorLogSink<double>::WriteToLog",),
    "discrete updates": ("Simulator<double>::HandleDiscreteUpdate",),
    "cache invalidation": ("DependencyTracker",),
}


def shares(raw: Path) -> dict:
    """Share of the samples inside AdvanceTo per category (overlapping, see the module docstring)."""
    total = 0
    counts = dict.fromkeys([*CATEGORIES, "Python", "pybind11"], 0)
    for line in raw.read_text().splitlines():
        if not line.strip():
            continue
        stack, n = line.rsplit(" ", 1)
        if "AdvanceTo" not in stack:
            continue
        n = int(n)
        total += n
        for name, keys in CATEGORIES.items():
            if any(k in stack for k in keys):
                counts[name] += n
        frames = stack.split(";")
        inside = frames[max(i for i, f in enumerate(frames) if "AdvanceTo" in f) + 1 :]
        counts["Python"] += n * any(".py:" in f and "vsdrake/" in f for f in inside)
        counts["pybind11"] += n * ("pydrake/" in frames[-1] and ".so" in frames[-1])
    if total == 0:
        raise SystemExit("no samples inside Simulator::AdvanceTo: is py-spy's native unwinding available here?")
    return {"samples": total, **{k: v / total for k, v in counts.items()}}


def record(rate: int) -> Path:
    py_spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    if not Path(py_spy).exists():
        raise SystemExit("py-spy is not installed (pip install py-spy)")
    out = Path(tempfile.mkdtemp(prefix="vsdrake-profile-")) / "ts1.raw"
    script = out.with_name("workload.py")
    script.write_text(WORKLOAD)
    cmd = [py_spy, "record", "--native", "-r", str(rate), "-f", "raw", "-o", str(out), "--", sys.executable]
    subprocess.run([*cmd, str(script)], check=True, cwd=ROOT)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--raw", type=Path, default=None, help="analyse this py-spy raw file instead of recording one")
    p.add_argument("--rate", type=int, default=200, help="samples per second")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    raw = args.raw if args.raw is not None else record(args.rate)
    res = shares(raw)
    print(f"{res['samples']} samples inside Simulator::AdvanceTo (tool-scenario-1, model features, 2 ms controller)")
    for k in [*CATEGORIES, "Python", "pybind11"]:
        print(f"  {k:20s} {100 * res[k]:5.1f} %")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
