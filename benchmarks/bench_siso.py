"""Sim-time / wall-time ratio of each chapter-5 SISO scenario, measured in one run.

Run from the repository root::

    .venv/bin/python benchmarks/bench_siso.py [--zetas 0.3 0.5 0.7 1 1.5 2] [--methods ml ml_ff fl]
                                              [--duration 8] [--profile] [--json out.json]

For every scenario and method it simulates the zeta family exactly as
a SISO scenario's run does (diagram build + ``Simulator.AdvanceTo``
with 1 ms logging, RK3 at accuracy 1e-7), and reports simulated seconds,
wall seconds (build + simulation) and their ratio (>1: faster than real time).
Runs that terminate early (divergence monitor) count only the simulated part.

``--profile`` runs one representative response per method under cProfile and
prints where the wall time goes (Python callbacks of the LeafSystems vs the
C++ simulator).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import platform
import pstats
import sys
import time
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]
if str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

from vsdrake.diagrams.siso import DEFAULT_METHODS, DEFAULT_ZETAS  # noqa: E402
from vsdrake.scenarios.siso import siso_configs  # noqa: E402
from vsdrake.scenarios.siso_response import simulate_response  # noqa: E402


def bench(zetas, methods, duration):
    rows = []
    for name, cfg in siso_configs().items():
        for method in methods:
            sim = wall = 0.0
            t0 = time.perf_counter()
            for z in zetas:
                r = simulate_response(cfg, method, z, duration=duration)
                sim += r.sim_time_s
                wall += r.wall_time_s
            rows.append(
                dict(
                    scenario=name,
                    method=method,
                    runs=len(zetas),
                    sim_time_s=sim,
                    wall_time_s=wall,
                    outer_wall_s=time.perf_counter() - t0,
                    ratio=sim / wall if wall else float("nan"),
                )
            )
    return rows


def profile(methods, duration):
    out = {}
    for name in ("siso-visual-case1", "siso-tool-case2"):
        for method in methods:
            pr = cProfile.Profile()
            pr.enable()
            r = simulate_response(siso_configs()[name], method, 1.0, duration=duration)
            pr.disable()
            s = io.StringIO()
            st = pstats.Stats(pr, stream=s)
            st.sort_stats("tottime").print_stats(8)
            total = sum(v[2] for v in st.stats.values())
            vs = sum(v[2] for k, v in st.stats.items() if "vsdrake" in k[0])
            out[f"{name}/{method}"] = dict(
                wall_s=r.wall_time_s, python_vsdrake_tottime_s=vs, total_tottime_s=total, top=s.getvalue()
            )
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--zetas", type=float, nargs="+", default=list(DEFAULT_ZETAS))
    p.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS))
    p.add_argument("--duration", type=float, default=None, help="seconds per response (default: scenario's, 8 s)")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--json", type=Path)
    a = p.parse_args(argv)
    rows = bench(a.zetas, a.methods, a.duration)
    print(f"{'scenario':20s} {'method':6s} {'runs':>4s} {'sim s':>8s} {'wall s':>8s} {'sim/wall':>9s}")
    for r in rows:
        print(
            f"{r['scenario']:20s} {r['method']:6s} {r['runs']:4d} {r['sim_time_s']:8.2f} {r['wall_time_s']:8.2f} "
            f"{r['ratio']:9.1f}"
        )
    tot_sim, tot_wall = sum(r["sim_time_s"] for r in rows), sum(r["wall_time_s"] for r in rows)
    print(
        f"{'total':20s} {'':6s} {sum(r['runs'] for r in rows):4d} {tot_sim:8.2f} {tot_wall:8.2f} "
        f"{tot_sim / tot_wall:9.1f}"
    )
    result = dict(
        platform=platform.platform(),
        python=platform.python_version(),
        rows=rows,
        total_sim_time_s=tot_sim,
        total_wall_time_s=tot_wall,
    )
    if a.profile:
        prof = profile(a.methods, a.duration or 2.0)
        for k, v in prof.items():
            print(
                f"\n=== {k}: wall {v['wall_s']:.2f} s, vsdrake Python callbacks {v['python_vsdrake_tottime_s']:.2f} s "
                f"of {v['total_tottime_s']:.2f} s profiled\n{v['top']}"
            )
        result["profile"] = {k: {kk: vv for kk, vv in v.items() if kk != "top"} for k, v in prof.items()}
    if a.json:
        a.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
