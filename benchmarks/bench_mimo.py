"""MIMO systems (chapters 6-7): controller update time and sim/wall ratios, with a profile.

Measured side by side in one run:

* ``AdaptiveYoulaController`` update (us): the 6x6 tool case (hbar + J_H + SVD/DLS + filter)
  and the 9x6 visual case (phi + J_Psi + ...), with the estimate, Jacobian and law timed apart;
* ``tool-scenario-1`` sim time / wall time in model mode (the default 2 ms controller, and a
  100 Hz controller + camera, the ZED 2's fastest frame rate), and in rendered mode at 960 x 540
  (60 fps frames, the ZED 2 at HD720);
* where the time goes: Python time inside each LeafSystem callback, the rest is Drake (C++
  integration of the two-arm plant and inverse dynamics, event dispatch).

    .venv/bin/python benchmarks/bench_mimo.py [--repeat 3] [--duration 2] [--rendered-duration 0.5] [--json out.json]
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vsdrake.models.scene import load_scene  # noqa: E402


def _time_us(fn, n: int, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def controller_update_times(n: int = 300, repeat: int = 3) -> dict:
    """Best-of-``repeat`` mean time of one forced update, and of its parts, for both models."""
    from vsdrake.maps.mimo import ToolModel, VisualModel, h_jacobian, h_map, hbar, phi, psi, psi_jacobian
    from vsdrake.systems.adaptive import AdaptiveYoulaController

    scene = load_scene()
    out = {}
    cases = {
        "tool_6x6": (ToolModel.from_scene(scene), scene.q_T_target(), h_map, hbar, h_jacobian, 5),
        "visual_9x6": (VisualModel.from_scene(scene), scene.q_V_nominal(), psi, phi, psi_jacobian, 6),
    }
    for name, (model, q_target, fmap, inverse, jac, rank) in cases.items():
        q = q_target + np.deg2rad([1.0, -0.5, 0.5, 1.0, 0.5, 3.0])
        dut = AdaptiveYoulaController(model, q_initial=q_target)
        ctx = dut.CreateDefaultContext()
        f = fmap(q, model)
        dut.GetInputPort("image_features").FixValue(ctx, f)
        dut.GetInputPort("desired_features").FixValue(ctx, fmap(q_target, model))
        dut.GetInputPort("features_valid").FixValue(ctx, np.ones(model.n_points))
        state = dut.AllocateDiscreteVariables()
        out[f"{name}_update_us"] = _time_us(lambda: dut.CalcForcedDiscreteVariableUpdate(ctx, state), n, repeat)
        out[f"{name}_estimate_us"] = _time_us(lambda: inverse(f, model, q_target, refine=False), n, repeat)
        out[f"{name}_jacobian_us"] = _time_us(lambda: jac(q, model), n, repeat)
        J = jac(q, model)
        x = np.zeros(dut.law.n_states)
        e = np.ones(3 * model.n_points)
        out[f"{name}_svd_dls_filter_us"] = _time_us(lambda: dut.law.step(x, J, e, rank=rank), n, repeat)
    return out


class _Profiler:
    """Wall time inside the LeafSystem callbacks (Python); patched onto the classes for one run."""

    TARGETS = [
        ("vsdrake.systems.adaptive", "AdaptiveYoulaController", "_update_controller"),
        ("vsdrake.systems.switch", "BumplessSwitch", "_on_sample"),
        ("vsdrake.systems.switch", "BumplessSwitch", "_calc_image_features"),
        ("vsdrake.systems.maps", "_FeatureMap", "_calc_image_features"),
        ("vsdrake.systems.maps", "_FeatureMap", "_calc_view_margin"),
        ("vsdrake.systems.maps", "_FeatureMap", "_calc_features_valid"),
        ("vsdrake.systems.vision", "FeaturesFromImages", "_calc_detection"),
    ]

    def __init__(self):
        self.seconds = {}
        self._saved = []
        self._depth = 0

    def __enter__(self):
        import importlib

        for module, cls_name, meth in self.TARGETS:
            cls = getattr(importlib.import_module(module), cls_name)
            f = getattr(cls, meth)
            self._saved.append((cls, meth, f))
            setattr(cls, meth, self._wrap(f"{cls_name}.{meth}", f))
        return self

    def _wrap(self, key, f):
        @functools.wraps(f)
        def g(*a, **k):
            outer = self._depth == 0
            self._depth += 1
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                dt = time.perf_counter() - t0
                self._depth -= 1
                self.seconds[key] = self.seconds.get(key, 0.0) + dt
                if outer:  # top-level Python time (nested callbacks are inside it)
                    self.seconds["_python_total"] = self.seconds.get("_python_total", 0.0) + dt

        return g

    def __exit__(self, *exc):
        for cls, meth, f in self._saved:
            setattr(cls, meth, f)


def scenario_ratio(features: str, duration: float, repeat: int, profile: bool = False, **overrides) -> dict:
    """Best-of-``repeat`` sim/wall of tool-scenario-1 (run(): diagram + loggers + metrics, simulation timed)."""
    from vsdrake.scenarios.mimo import run

    best = None
    for _ in range(repeat):
        m = run("tool-scenario-1", duration=duration, features=features, **overrides)
        if best is None or m["wall_time_s"] < best["wall_time_s"]:
            best = m
    out = {
        "sim_s": duration,
        "wall_s": best["wall_time_s"],
        "sim_per_wall": duration / best["wall_time_s"],
        "settling_time_s": best["settling_time_s"],
        "final_position_error_mm": best["final_position_error_mm"],
    }
    if profile:
        import vsdrake.diagrams.simulation as simulation

        advance = simulation.advance_recorded

        def timed_advance(*a, **k):  # count only what runs during the timed advance (wall_time_s)
            prof.seconds.clear()
            return advance(*a, **k)

        simulation.advance_recorded = timed_advance
        try:
            with _Profiler() as prof:
                m = run("tool-scenario-1", duration=duration, features=features, **overrides)
        finally:
            simulation.advance_recorded = advance
        wall = m["wall_time_s"]
        out["profile_wall_s"] = wall
        out["profile_python_s"] = {k: round(v, 4) for k, v in sorted(prof.seconds.items(), key=lambda kv: -kv[1])}
        out["profile_drake_and_dispatch_s"] = wall - prof.seconds.get("_python_total", 0.0)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--duration", type=float, default=2.0, help="model-mode simulated time (s)")
    p.add_argument("--rendered-duration", type=float, default=0.5, help="rendered-mode simulated time (s)")
    p.add_argument("--n", type=int, default=300, help="controller updates per timing")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)

    res = {"controller": controller_update_times(args.n, args.repeat)}
    res["tool_scenario_1_model_2ms"] = scenario_ratio("model", args.duration, args.repeat, profile=True)
    res["tool_scenario_1_model_100Hz"] = scenario_ratio(
        "model", args.duration, args.repeat, controller_period=0.01, camera_fps=100.0
    )
    res["tool_scenario_1_rendered_960x540_60fps"] = scenario_ratio("rendered", args.rendered_duration, 1, profile=True)
    for k, v in res["controller"].items():
        print(f"{k:34s} {v:9.1f} us")
    for k in ("tool_scenario_1_model_2ms", "tool_scenario_1_model_100Hz", "tool_scenario_1_rendered_960x540_60fps"):
        r = res[k]
        print(
            f"{k:40s} sim/wall {r['sim_per_wall']:6.3f}x real time  (settling {r['settling_time_s']} s, "
            f"final error {r['final_position_error_mm']:.3f} mm)"
        )
        if "profile_python_s" in r:
            print(
                f"    profile: wall {r['profile_wall_s']:.3f} s, Drake + dispatch {r['profile_drake_and_dispatch_s']:.3f} s,"
                f" Python {r['profile_python_s']}"
            )
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
