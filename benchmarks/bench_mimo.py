"""MIMO systems (chapters 6-7): controller update time and sim/wall ratios, with a profile.

Measured side by side in one run:

* ``AdaptiveYoulaController`` update (us): the 6x6 tool case (hbar + J_H + SVD/DLS + filter)
  and the 9x6 visual case (phi + J_Psi + ...), with the estimate, Jacobian and law timed apart;
* ``tool-scenario-1`` sim time / wall time in model mode (the default 2 ms controller, and a
  100 Hz controller + camera, the ZED 2's fastest frame rate), and in rendered mode at 960 x 540
  (60 fps frames, the ZED 2 at HD720);
* where the time goes: Python time inside each LeafSystem callback, the rest is Drake (C++
  integration of the two-arm plant and inverse dynamics, event dispatch);
* issue 17: per-update us of the controller math, the controller update, the switch + maps and the
  single-pose IK, with the compiled kernels (vsdrake/jit.py) and with the NumPy reference paths, the IK
  next to py-opw-kinematics' single inverse; tool-scenario-1's model-mode ratio both ways (best of
  ``--repeat``); and the numba warm-up of a fresh process (cached kernels, and compiling from scratch).

    .venv/bin/python benchmarks/bench_mimo.py [--repeat 3] [--duration 2] [--rendered-duration 0.5] [--json out.json]
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vsdrake.models.scene import load_scene  # noqa: E402


def _time_us(fn, n: int, repeat: int, clock=time.perf_counter) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = clock()
        for _ in range(n):
            fn()
        best = min(best, (clock() - t0) / n)
    return best * 1e6


def _cpu_us(fn, n: int, repeat: int) -> float:
    """Best-of-``repeat`` CPU time of this process per call (us): on a shared machine the wall clock also
    counts the time other processes hold the core."""
    return _time_us(fn, n, repeat, clock=time.process_time)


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


@contextlib.contextmanager
def _kernels(enabled: bool):
    """The compiled kernels (vsdrake/jit.py) on, or off (the NumPy reference paths)."""
    from vsdrake import jit

    saved = jit.ENABLED
    jit.ENABLED = bool(enabled) and saved
    try:
        yield
    finally:
        jit.ENABLED = saved


def per_update_costs(n: int = 300, repeat: int = 3) -> dict:
    """Per-update us of the tool loop's Python work, compiled kernels vs NumPy reference, in one run (issue 17):

    * ``controller_math``: hbar (no refinement) + J_H + singularity measure + SVD/DLS + filter step;
    * ``controller_update``: the AdaptiveYoulaController's forced update (the above + ports and state);
    * ``switch_and_maps``: what a 2 ms update makes the analytic map and the sampled switch do: the
      switch's sample (view margin of the true markers) and its output (the measured features H(q));
    * ``ik_single``: inverse_kinematics with q_prev (Table 3.2 selection), next to py-opw-kinematics'
      ``Robot.inverse(pose, current_joints)`` on the same poses.

    CPU time of this process (best of ``repeat``), not wall time: the machine may be shared.
    """
    from pydrake.systems.framework import DiagramBuilder

    from vsdrake.kinematics import JOINT_LIMITS, forward_kinematics, inverse_kinematics, singularity_measure
    from vsdrake.maps.mimo import ToolModel, h_jacobian, h_map, hbar
    from vsdrake.systems.adaptive import AdaptiveYoulaController
    from vsdrake.systems.maps import CameraAndToolMap
    from vsdrake.systems.switch import MEASURED, BumplessSwitch

    scene = load_scene()
    model = ToolModel.from_scene(scene)
    q_target = scene.q_T_target()
    q = q_target + np.deg2rad([1.0, -0.5, 0.5, 1.0, 0.5, 3.0])
    f, f_des = h_map(q, model), h_map(q_target, model)
    rng = np.random.default_rng(0)
    q_rand = rng.uniform(JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1], size=(200, 6))
    X_rand = [np.ascontiguousarray(x) for x in forward_kinematics(q_rand)]
    q_prev = q_rand + rng.normal(0.0, 0.05, q_rand.shape)
    out = {}
    for label, enabled in (("compiled", True), ("reference", False)):
        with _kernels(enabled):
            dut = AdaptiveYoulaController(model, q_initial=q_target)
            law = dut.law
            x = np.zeros(law.n_states)

            def math_only():
                q_est = hbar(f, model, q_target, refine=False)
                J_pinv, *_ = law.gain_terms(h_jacobian(q_est, model), dut._rank, float(singularity_measure(q_est)))
                return law.advance(x, J_pinv, f_des - f)

            math_only()
            out[f"controller_math_{label}_us"] = _cpu_us(math_only, n, repeat)
            ctx = dut.CreateDefaultContext()
            dut.GetInputPort("image_features").FixValue(ctx, f)
            dut.GetInputPort("desired_features").FixValue(ctx, f_des)
            dut.GetInputPort("features_valid").FixValue(ctx, np.ones(model.n_points))
            state = dut.AllocateDiscreteVariables()
            out[f"controller_update_{label}_us"] = _cpu_us(
                lambda: dut.CalcForcedDiscreteVariableUpdate(ctx, state), n, repeat
            )
            # the switch and the measured map, as wired in diagrams/tool_system.py (model features)
            b = DiagramBuilder()
            measured = b.AddSystem(CameraAndToolMap(model))
            estimated = b.AddSystem(CameraAndToolMap(model))
            switch = b.AddSystem(BumplessSwitch(3 * model.n_points, 0.05, 0.002))
            b.ExportInput(measured.GetInputPort("q"), "q")
            b.ExportInput(estimated.GetInputPort("q"), "q_encoder")
            b.Connect(measured.GetOutputPort("image_features"), switch.GetInputPort("measured_features"))
            b.Connect(estimated.GetOutputPort("image_features"), switch.GetInputPort("estimated_features"))
            b.Connect(measured.GetOutputPort("view_margin"), switch.GetInputPort("view_margin"))
            diagram = b.Build()
            dctx = diagram.CreateDefaultContext()
            diagram.GetInputPort("q_encoder").FixValue(dctx, q)
            qs = [q, q + 1e-4]
            port = switch.GetOutputPort("image_features")
            sctx = switch.GetMyContextFromRoot(dctx)
            values = switch.AllocateDiscreteVariables()
            sctx.get_mutable_discrete_state(switch._active_index).SetAtIndex(0, MEASURED)  # in view, measuring
            k = [0]

            def switch_update():
                k[0] ^= 1
                diagram.GetInputPort("q").FixValue(dctx, qs[k[0]])  # a new q: nothing cached
                switch._on_sample(sctx, values)  # the periodic sample (reads view_margin)
                port.Eval(sctx)  # what the controller reads

            switch_update()
            out[f"switch_and_maps_{label}_us"] = _cpu_us(switch_update, n, repeat)
            fix_only = _cpu_us(lambda: diagram.GetInputPort("q").FixValue(dctx, qs[0]), n, repeat)
            out[f"switch_and_maps_{label}_us"] -= fix_only  # the benchmark's own input setting
            pairs = list(zip(X_rand, q_prev))
            inverse_kinematics(*pairs[0])
            out[f"ik_single_qprev_{label}_us"] = _cpu_us(
                lambda: [inverse_kinematics(X, qp) for X, qp in pairs], 1, repeat
            ) / len(pairs)
    try:
        import py_opw_kinematics as opw
        from scipy.spatial.transform import RigidTransform

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_ik import OPW_PARAMS

        robot = opw.Robot(opw.KinematicModel(**OPW_PARAMS), degrees=False)
        poses = [RigidTransform.from_matrix(X) for X in X_rand]
        currents = [tuple(v) for v in q_prev]
        out["opw_inverse_single_current_us"] = _cpu_us(
            lambda: [robot.inverse(p, c) for p, c in zip(poses, currents)], 1, repeat
        ) / len(poses)
        out["opw_inverse_single_us"] = _cpu_us(lambda: [robot.inverse(p) for p in poses], 1, repeat) / len(poses)
    except ImportError as exc:  # the bench extra is not installed
        out["opw_note"] = f"py-opw-kinematics not importable ({exc})"
    return out


def jit_warmup_s() -> dict:
    """Seconds a fresh process spends in its first controller update (numba: loading or compiling the kernels),
    with the on-disk cache as it is now, and with an empty cache directory (compiling from scratch)."""
    import subprocess
    import tempfile

    code = (
        "import time, numpy as np\n"
        "t0 = time.perf_counter()\n"
        "from vsdrake.models.scene import load_scene\n"
        "from vsdrake.maps.mimo import ToolModel, h_map, hbar, h_jacobian, tool_view_margin\n"
        "from vsdrake.kinematics import singularity_measure\n"
        "from vsdrake.control.adaptive import AdaptiveYoulaLaw\n"
        "s = load_scene(); m = ToolModel.from_scene(s); q = s.q_T_target(); law = AdaptiveYoulaLaw()\n"
        "t1 = time.perf_counter()\n"
        "f = h_map(q, m); tool_view_margin(q, m); qe = hbar(f, m, q, refine=False)\n"
        "Jp = law.gain_terms(h_jacobian(qe, m), 6, float(singularity_measure(qe)))[0]\n"
        "law.advance(np.zeros(law.n_states), Jp, f)\n"
        "print(t1 - t0, time.perf_counter() - t1)\n"
    )
    root = str(Path(__file__).resolve().parents[1])
    out = {}
    with tempfile.TemporaryDirectory() as empty:
        for label, extra in (("cached", {}), ("cold", {"NUMBA_CACHE_DIR": empty})):
            env = dict(os.environ, PYTHONPATH=root, **extra)
            if label == "cold":  # the in-tree cache next to the sources is used first; point numba elsewhere
                env["NUMBA_CACHE_DIR"] = empty
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=root)
            imp, first = (float(v) for v in r.stdout.split())
            out[f"import_s_{label}"], out[f"first_update_s_{label}"] = imp, first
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
    p.add_argument("--skip-rendered", action="store_true", help="skip the rendered-mode run")
    args = p.parse_args(argv)

    res = {"controller": controller_update_times(args.n, args.repeat)}
    res["per_update"] = per_update_costs(args.n, args.repeat)
    res["jit_warmup"] = jit_warmup_s()
    with _kernels(False):  # the NumPy reference paths (the code before issue 17), same run
        res["tool_scenario_1_model_2ms_reference"] = scenario_ratio("model", args.duration, args.repeat, profile=True)
    res["tool_scenario_1_model_2ms"] = scenario_ratio("model", args.duration, args.repeat, profile=True)
    res["tool_scenario_1_model_100Hz"] = scenario_ratio(
        "model", args.duration, args.repeat, controller_period=0.01, camera_fps=100.0
    )
    if not args.skip_rendered:
        res["tool_scenario_1_rendered_960x540_60fps"] = scenario_ratio(
            "rendered", args.rendered_duration, 1, profile=True
        )
    for k, v in res["controller"].items():
        print(f"{k:34s} {v:9.1f} us")
    pu = res["per_update"]
    goals = {"controller_math": 50.0, "switch_and_maps": 20.0}
    print("per update (us), compiled kernels vs NumPy reference, same run:")
    for key in ("controller_math", "controller_update", "switch_and_maps", "ik_single_qprev"):
        c, r = pu[f"{key}_compiled_us"], pu[f"{key}_reference_us"]
        goal = f"  goal <= {goals[key]:g} us: {'met' if c <= goals[key] else 'NOT met'}" if key in goals else ""
        print(f"    {key:22s} {c:8.1f}  (reference {r:8.1f}, {r / c:5.1f}x){goal}")
    if "opw_inverse_single_current_us" in pu:
        o = pu["opw_inverse_single_current_us"]
        c = pu["ik_single_qprev_compiled_us"]
        print(
            f"    py-opw-kinematics Robot.inverse(pose, current) {o:8.1f}  (no current {pu['opw_inverse_single_us']:.1f});"
            f" vsdrake / opw = {c / o:.2f}  goal <= 1: {'met' if c <= o else 'NOT met'}"
        )
    w = res["jit_warmup"]
    print(
        f"numba warm-up of a fresh process: import {w['import_s_cached']:.2f} s, first update {w['first_update_s_cached']:.2f}"
        f" s (cached kernels); {w['first_update_s_cold']:.2f} s compiling from an empty cache"
    )
    for k in (
        "tool_scenario_1_model_2ms_reference",
        "tool_scenario_1_model_2ms",
        "tool_scenario_1_model_100Hz",
        "tool_scenario_1_rendered_960x540_60fps",
    ):
        if k not in res:
            continue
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
