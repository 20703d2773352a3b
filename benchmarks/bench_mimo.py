"""MIMO systems (chapters 6-7): controller update time and sim/wall ratios, with a profile.

Measured side by side in one run:

* ``AdaptiveYoulaController`` update (us): the 6x6 tool case (hbar + J_H + SVD/DLS + filter)
  and the 9x6 visual case (phi + J_Psi + ...), with the estimate, Jacobian and law timed apart;
* ``tool-scenario-1`` and ``visual-scenario-1`` sim time / wall time in model mode (the default 2 ms controller, and a
  100 Hz controller + camera, the ZED 2's fastest frame rate), and in rendered mode at 960 x 540
  (60 fps frames, the ZED 2 at HD720);
* where the time goes: Python time inside each LeafSystem callback, the rest is Drake (C++
  integration of the two-arm plant and inverse dynamics, event dispatch);
* the rendered camera path at the perception settings (1920 x 1080, 30 fps, k = 5 integrated windows, sphere
  fit; the speed issue, item 3): render ms per stereo pair, full frame against ``render_windows`` (only the
  regions the tracking detectors read), the integrated windows and the detection per frame, the
  ``RenderEngineVtk`` settings drake exposes (backend, shadows), and ``tool-scenario-1``'s real-time factor
  with full and windowed renders, interleaved in one run (``--render`` adds this part, ``--render-only`` runs just it).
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

    * ``controller_math``: hbar (no refinement) + J_H + singularity measure + SVD/DLS + filter step, one kernel
      call each (``controller_math_one_call_us``: the same in the update's one call, ``controller_update_kernel``);
    * ``controller_update``: the AdaptiveYoulaController's forced update (the above + ports and state;
      ``controller_update_stepwise_us``: the same without the one-call kernel);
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
            if enabled:  # the same math in the update's one compiled call (what the controller runs)
                from vsdrake.control.kernels import controller_update_kernel

                visual, *arrays = dut._fused[0]
                args = (visual, f, np.ones(model.n_points), f_des, q_target, x, *arrays, *dut._fused[1])
                args = args + (*dut._fused[2], np.zeros(6), False)
                controller_update_kernel(*args)
                out["controller_math_one_call_us"] = _cpu_us(lambda: controller_update_kernel(*args), n, repeat)
            ctx = dut.CreateDefaultContext()
            dut.GetInputPort("image_features").FixValue(ctx, f)
            dut.GetInputPort("desired_features").FixValue(ctx, f_des)
            dut.GetInputPort("features_valid").FixValue(ctx, np.ones(model.n_points))
            state = dut.AllocateDiscreteVariables()
            out[f"controller_update_{label}_us"] = _cpu_us(
                lambda: dut.CalcForcedDiscreteVariableUpdate(ctx, state), n, repeat
            )
            if enabled:  # the same update without the one-call kernel (control.kernels.controller_update_kernel)
                fused, dut._fused = dut._fused, None
                out["controller_update_stepwise_us"] = _cpu_us(
                    lambda: dut.CalcForcedDiscreteVariableUpdate(ctx, state), n, repeat
                )
                dut._fused = fused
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
    out.update(python_floors(n, repeat))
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


def python_floors(n: int = 300, repeat: int = 3) -> dict:
    """The floor of a Python LeafSystem in the loop, measured like the costs above (CPU us, best of ``repeat``):

    * ``callback_floor_us``: one output evaluation of a LeafSystem whose callback only reads its input and
      copies it out (Drake -> Python -> Drake), after a new input (so nothing is cached);
    * ``update_floor_us``: a forced discrete update of a LeafSystem that only reads three inputs and two state
      groups and writes seven groups, what the controller's update does around its one compiled call.

    The switch + maps path of a 2 ms update makes four such callbacks (the switch's sample, the view margin, the
    switch's output, the measured map's output); ``switch_and_maps_floor_us`` is four callback floors.
    """
    from pydrake.systems.framework import BasicVector, LeafSystem

    class Copy(LeafSystem):
        def __init__(self):
            super().__init__()
            self.u = self.DeclareVectorInputPort("u", 6)
            self.DeclareVectorOutputPort("y", BasicVector(6), lambda c, o: o.SetFromVector(self.u.Eval(c)))

    class Update(LeafSystem):
        def __init__(self):
            super().__init__()
            self.ins = [self.DeclareVectorInputPort(f"u{i}", 9) for i in range(3)]
            self.groups = [self.DeclareDiscreteState(6) for _ in range(7)]
            self.DeclareForcedDiscreteUpdateEvent(self._update)

        def _update(self, context, state):
            for p in self.ins:
                p.Eval(context)
            a = context.get_discrete_state(self.groups[0]).get_value()
            context.get_discrete_state(self.groups[1]).get_value()
            for g in self.groups:
                state.set_value(g, a)

    copy = Copy()
    ctx = copy.CreateDefaultContext()
    values = [np.zeros(6), np.ones(6)]
    k = [0]

    def fix():
        k[0] ^= 1
        copy.u.FixValue(ctx, values[k[0]])

    port = copy.GetOutputPort("y")

    def fix_and_eval():
        fix()
        port.Eval(ctx)

    callback = _cpu_us(fix_and_eval, n, repeat) - _cpu_us(fix, n, repeat)
    upd = Update()
    uctx = upd.CreateDefaultContext()
    for p in upd.ins:
        p.FixValue(uctx, np.zeros(9))
    state = upd.AllocateDiscreteVariables()
    update = _cpu_us(lambda: upd.CalcForcedDiscreteVariableUpdate(uctx, state), n, repeat)
    return {"callback_floor_us": callback, "update_floor_us": update, "switch_and_maps_floor_us": 4 * callback}


def jit_warmup_s(cold: bool = True) -> dict:
    """Seconds a fresh process spends in its first controller update (numba: loading or compiling the kernels),
    with the on-disk cache as it is now, and (``cold``) with an empty cache directory (compiling from scratch)."""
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
        for label, extra in (("cached", {}), ("cold", {"NUMBA_CACHE_DIR": empty}))[: 2 if cold else 1]:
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
        ("vsdrake.systems.maps", "CameraAndToolMap", "_calc_view_margin"),
        ("vsdrake.systems.inner_loop", "ActuatorModel", "_calc"),
        ("vsdrake.systems.vision", "FeaturesFromImages", "_calc_detection"),
        ("vsdrake.systems.vision", "SupersampledStereoWindows", "_calc_image"),
        ("vsdrake.systems.vision", "WindowedStereoRender", "_calc_image"),
        ("vsdrake.vision.detection", None, "sphere_silhouette_fit"),
    ]

    def __init__(self):
        self.seconds = {}
        self._saved = []
        self._depth = 0

    def __enter__(self):
        import importlib

        for module, cls_name, meth in self.TARGETS:
            mod = importlib.import_module(module)
            cls = mod if cls_name is None else getattr(mod, cls_name)
            f = getattr(cls, meth)
            self._saved.append((cls, meth, f))
            setattr(cls, meth, self._wrap(f"{cls_name or module.split('.')[-1]}.{meth}", f))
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


def scenario_ratio(
    features: str, duration: float, repeat: int, profile: bool = False, name: str = "tool-scenario-1", **overrides
) -> dict:
    """Best-of-``repeat`` sim/wall of ``name`` (run(): diagram + loggers + metrics, simulation timed)."""
    from vsdrake.scenarios.mimo import run

    best = None
    for _ in range(repeat):
        m = run(name, duration=duration, features=features, **overrides)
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

        sims = []

        def timed_advance(*a, **k):  # count only what runs during the timed advance (wall_time_s)
            prof.seconds.clear()
            sims.append(a[0])
            return advance(*a, **k)

        simulation.advance_recorded = timed_advance
        try:
            with _Profiler() as prof:
                m = run(name, duration=duration, features=features, **overrides)
        finally:
            simulation.advance_recorded = advance
        wall = m["wall_time_s"]
        out["profile_wall_s"] = wall
        out["profile_python_s"] = {k: round(v, 4) for k, v in sorted(prof.seconds.items(), key=lambda kv: -kv[1])}
        out["profile_drake_and_dispatch_s"] = wall - prof.seconds.get("_python_total", 0.0)
        out.update(_derivative_split(sims[-1], out["profile_drake_and_dispatch_s"]))
    return out


def _derivative_split(simulator, drake_s: float, n: int = 300) -> dict:
    """Split the run's Drake time into the integrator's derivative evaluations (their count times the cost of
    one at the final state, each after a new continuous state so nothing is cached) and the rest (event
    dispatch, output and cache bookkeeping, the integrator's own algebra)."""
    root = simulator.get_system()
    context = simulator.get_context()
    integrator = simulator.get_integrator()
    count = integrator.get_num_derivative_evaluations()
    x = context.get_continuous_state_vector().CopyToVector()
    derivatives = root.AllocateTimeDerivatives()
    xs = [x, x * (1 + 1e-12)]
    k = [0]

    def set_state():
        k[0] ^= 1
        context.SetContinuousState(xs[k[0]])

    def evaluate():
        set_state()
        root.CalcTimeDerivatives(context, derivatives)

    one = (_cpu_us(evaluate, n, 3) - _cpu_us(set_state, n, 3)) * 1e-6
    return {
        "derivative_evaluations": count,
        "steps": integrator.get_num_steps_taken(),
        "derivative_us": one * 1e6,
        "derivatives_s": count * one,
        "dispatch_and_rest_s": drake_s - count * one,
    }


def _loop_frame_setup(supersample: int):
    """The loop's two tracking detectors (R1..R3 and the tool markers) on one rig at the tool target, windowed."""
    from vsdrake.camera.stereo import ZED2
    from vsdrake.diagrams.rendered_features import rendered_detector_kwargs
    from vsdrake.diagrams.scene import set_scene_positions
    from vsdrake.diagrams.stereo_rig import build_stereo_rig
    from vsdrake.maps import ToolModel, VisualModel, h_map, psi
    from vsdrake.systems.vision import FeaturesFromImages

    scene = load_scene()
    q_V, q_T = scene.q_V_nominal(), scene.q_T_target()
    kwargs = rendered_detector_kwargs(scene, supersample, None)
    out = []
    for factory, truth in (
        (FeaturesFromImages.for_reference, psi(q_V, VisualModel.from_scene(scene))),
        (FeaturesFromImages.for_tool, h_map(q_T, ToolModel.from_scene(scene))),
    ):
        detector = factory(scene, camera=ZED2, **kwargs)
        diagram = build_stereo_rig(scene, supersample=supersample, render_windows=detector)
        context = diagram.CreateDefaultContext()
        set_scene_positions(diagram, context, q_V=q_V, q_T=q_T)
        diagram.GetInputPort("predicted_features").FixValue(context, truth + 0.3)
        out.append((diagram, context, detector, truth + 0.3))
    return scene, q_V, q_T, out


def render_costs(repeat: int = 3) -> dict:
    """ms per stereo frame of the loop's camera path at 1080p, full frame vs windowed, interleaved, best of ``repeat``.

    ``point_pair``: the two lenses' point-sampled frames (full: the RgbdSensor pair; windowed: the two
    detectors' WindowedStereoRender, R1..R3 and the tool markers); ``integrated``: the k = 5 integrated
    windows of both detectors on top (12 virtual renders); ``detection``: both detectors' sphere fits. A
    new frame each repeat (the tool robot moved by 1e-6 rad, so nothing is cached).
    """
    from vsdrake.camera.stereo import ZED2
    from vsdrake.diagrams.scene import set_scene_positions
    from vsdrake.diagrams.stereo_rig import LENSES
    from vsdrake.vision.detection import detect_stereo_features

    scene, q_V, q_T, setups = _loop_frame_setup(5)
    best = {}

    def keep(key, dt):
        best[key] = min(best.get(key, np.inf), 1000 * dt)

    pixels = []
    for r in range(repeat + 1):  # the first round warms the renderer up
        for diagram, context, _, _ in setups:
            set_scene_positions(diagram, context, q_V=q_V, q_T=q_T + 1e-6 * (r + 1))
        frames = {}
        for mode in ("full", "windowed"):
            t_point = t_all = 0.0
            for diagram, context, detector, predicted in setups:
                wr = diagram.GetSubsystemByName("windowed_render")
                t0 = time.perf_counter()
                if mode == "full":
                    for lens in LENSES:
                        sensor = diagram.GetSubsystemByName(lens)
                        sensor.color_image_output_port().Eval(sensor.GetMyContextFromRoot(context))
                else:
                    sub = wr.GetMyContextFromRoot(context)
                    before = wr.stats["pixels"]
                    for side in ("left", "right"):
                        wr.GetOutputPort(f"{side}_rgb_image").Eval(sub)
                    pixels.append(wr.stats["pixels"] - before)
                t1 = time.perf_counter()
                port = "full_rgb_image" if mode == "full" else "rgb_image"
                images = [diagram.GetOutputPort(f"{lens}.{port}").Eval(context) for lens in LENSES]
                t2 = time.perf_counter()
                t_point += t1 - t0
                t_all += t2 - t1
                frames.setdefault(mode, []).append((images, detector, predicted))
                if mode == "full" and diagram is setups[0][0]:  # the full pair is rendered once per frame in the loop
                    full_pair_s = t1 - t0
            if r:
                keep(f"{mode}_point_pair_ms", full_pair_s if mode == "full" else t_point)
                keep(f"{mode}_integrated_windows_ms", t_all)
        t0 = time.perf_counter()
        for images, detector, predicted in frames["windowed"]:
            detect_stereo_features(*images, detector.markers, predicted, ZED2, detector.params, roi=True)
        if r:
            keep("detection_ms", time.perf_counter() - t0)
    best["windowed_rendered_fraction"] = float(np.mean(pixels[2:]) / (2 * ZED2.width * ZED2.height))
    best["full_frame_ms"] = best["full_point_pair_ms"] + best["full_integrated_windows_ms"] + best["detection_ms"]
    best["windowed_frame_ms"] = (
        best["windowed_point_pair_ms"] + best["windowed_integrated_windows_ms"] + best["detection_ms"]
    )
    return best


def vtk_settings(repeat: int = 3) -> dict:
    """ms per full 1080p stereo pair with each RenderEngineVtkParams setting drake 1.51 exposes (best of ``repeat``).

    ``backend``: "" (drake's default), "EGL", "GLX" (a backend the machine lacks is reported, not timed);
    ``cast_shadows``: True costs the shadow map pass. FXAA and MSAA are not parameters of
    RenderEngineVtkParams in drake 1.51 (FXAA is always on), so they cannot be measured here.
    """
    from pydrake.geometry import MakeRenderEngineVtk, RenderEngineVtkParams
    from pydrake.systems.framework import DiagramBuilder

    from vsdrake.diagrams.scene import add_cell, set_scene_positions
    from vsdrake.diagrams.stereo_rig import add_stereo_rig

    scene = load_scene()
    variants = {
        "default": {},
        "backend_EGL": {"backend": "EGL"},
        "backend_GLX": {"backend": "GLX"},
        "cast_shadows": {"cast_shadows": True},
    }
    built = {}
    out = {}
    for name, kw in variants.items():
        try:
            builder = DiagramBuilder()
            plant, scene_graph, handles = add_cell(builder, scene, time_step=0.0)
            scene_graph.AddRenderer("vtk", MakeRenderEngineVtk(RenderEngineVtkParams(**kw)))
            add_stereo_rig(builder, plant, scene_graph, lens_frames=(handles.camera_left, handles.camera_right))
            diagram = builder.Build()
            context = diagram.CreateDefaultContext()
            diagram.GetOutputPort("camera_left.rgb_image").Eval(context)  # warm-up (and the backend's check)
            built[name] = (diagram, context)
        except Exception as exc:  # noqa: BLE001 - a missing backend is a result, not a failure
            out[f"{name}_error"] = str(exc).splitlines()[0][:200]
    for r in range(repeat):
        for name, (diagram, context) in built.items():
            set_scene_positions(diagram, context, q_V=scene.q_V_nominal(), q_T=scene.q_T_target() + 1e-6 * (r + 1))
            t0 = time.perf_counter()
            for lens in ("camera_left", "camera_right"):
                diagram.GetOutputPort(f"{lens}.rgb_image").Eval(context)
            dt = 1000 * (time.perf_counter() - t0)
            out[f"{name}_pair_ms"] = min(out.get(f"{name}_pair_ms", np.inf), dt)
    return out


def rendered_ratios(duration: float, repeat: int) -> dict:
    """tool-scenario-1 rendered at the perception settings, full frames and ``render_windows``, interleaved.

    sim/wall of the simulation (``wall_time_s``) and sim/CPU (process time of the same advance: less
    sensitive to other jobs on a shared machine), best of ``repeat``; then a profile of the windowed run.
    """
    import vsdrake.diagrams.simulation as simulation
    from vsdrake.scenarios.mimo import run

    advance = simulation.advance_recorded
    cpu = []

    def timed(*a, **k):
        c0 = time.process_time()
        try:
            return advance(*a, **k)
        finally:
            cpu.append(time.process_time() - c0)

    simulation.advance_recorded = timed
    out = {}
    try:
        for _ in range(repeat):
            for windows in (False, True):
                key = "windowed" if windows else "full"
                m = run("tool-scenario-1", duration=duration, features="rendered", render_windows=windows)
                best = out.setdefault(key, {"sim_s": duration, "wall_s": np.inf, "cpu_s": np.inf})
                best["wall_s"] = min(best["wall_s"], m["wall_time_s"])
                best["cpu_s"] = min(best["cpu_s"], cpu[-1])
                best["final_position_error_mm"] = m["final_position_error_mm"]
    finally:
        simulation.advance_recorded = advance
    for v in out.values():
        v["sim_per_wall"] = duration / v["wall_s"]
        v["sim_per_cpu"] = duration / v["cpu_s"]
    out["windowed_profile"] = scenario_ratio("rendered", duration, 1, profile=True, render_windows=True)
    return out


def render_report(args) -> dict:
    """The rendered camera path's measurements (``--render``), printed."""
    res = {"render_ms": render_costs(args.repeat)}
    res["vtk_settings_ms"] = vtk_settings(args.repeat)
    res["tool_scenario_1_rendered_1080p_30fps"] = rendered_ratios(args.rendered_duration, args.repeat)
    for k, v in res["render_ms"].items():
        print(f"render {k:34s} {v:9.3f}")
    for k, v in res["vtk_settings_ms"].items():
        print(f"vtk    {k:34s} {v}")
    for k in ("full", "windowed"):
        r = res["tool_scenario_1_rendered_1080p_30fps"][k]
        print(
            f"tool-scenario-1 rendered 1080p 30 fps, {k:8s}: sim/wall {r['sim_per_wall']:6.3f}x, "
            f"sim/CPU {r['sim_per_cpu']:6.3f}x (final error {r['final_position_error_mm']:.3f} mm)"
        )
    prof = res["tool_scenario_1_rendered_1080p_30fps"]["windowed_profile"]
    print(f"    windowed profile: wall {prof['profile_wall_s']:.2f} s, Python {prof['profile_python_s']}")
    return res


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--duration", type=float, default=2.0, help="model-mode simulated time (s)")
    p.add_argument("--rendered-duration", type=float, default=0.5, help="rendered-mode simulated time (s)")
    p.add_argument("--n", type=int, default=300, help="controller updates per timing")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--render", action="store_true", help="also the rendered camera path (the speed issue)")
    p.add_argument("--render-only", action="store_true", help="only the rendered camera path")
    p.add_argument("--skip-rendered", action="store_true", help="skip the rendered-mode run")
    p.add_argument(
        "--skip-cold-jit",
        action="store_true",
        help="skip the fresh process that compiles the kernels from an empty cache (about 25 s)",
    )
    args = p.parse_args(argv)

    res = {}
    if args.render or args.render_only:
        res.update(render_report(args))
    if args.render_only:
        if args.json:
            args.json.write_text(json.dumps(res, indent=2))
        return res
    res["controller"] = controller_update_times(args.n, args.repeat)
    res["per_update"] = per_update_costs(args.n, args.repeat)
    res["jit_warmup"] = jit_warmup_s(cold=not args.skip_cold_jit)
    with _kernels(False):  # the NumPy reference paths (the code before issue 17), same run
        res["tool_scenario_1_model_2ms_reference"] = scenario_ratio("model", args.duration, args.repeat, profile=True)
    res["tool_scenario_1_model_2ms"] = scenario_ratio("model", args.duration, args.repeat, profile=True)
    with _kernels(False):
        res["visual_scenario_1_model_2ms_reference"] = scenario_ratio(
            "model", args.duration, args.repeat, name="visual-scenario-1"
        )
    res["visual_scenario_1_model_2ms"] = scenario_ratio("model", args.duration, args.repeat, name="visual-scenario-1")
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
    print(
        f"    controller math in the update's one compiled call {pu['controller_math_one_call_us']:8.1f}"
        f"  goal <= 50 us: {'met' if pu['controller_math_one_call_us'] <= 50 else 'NOT met'}"
    )
    print(
        f"    controller update without the one-call kernel {pu['controller_update_stepwise_us']:8.1f};"
        f" floor of a Python update with its ports and states {pu['update_floor_us']:.1f}"
    )
    print(
        f"    floor of one Python output callback {pu['callback_floor_us']:.1f}; switch + maps make 4:"
        f" {pu['switch_and_maps_floor_us']:.1f} us before any arithmetic"
    )
    if "opw_inverse_single_current_us" in pu:
        o = pu["opw_inverse_single_current_us"]
        c = pu["ik_single_qprev_compiled_us"]
        print(
            f"    py-opw-kinematics Robot.inverse(pose, current) {o:8.1f}  (no current {pu['opw_inverse_single_us']:.1f});"
            f" vsdrake / opw = {c / o:.2f}  goal <= 1: {'met' if c <= o else 'NOT met'}"
        )
    w = res["jit_warmup"]
    cold = f"{w['first_update_s_cold']:.2f} s" if "first_update_s_cold" in w else "(skipped)"
    print(
        f"numba warm-up of a fresh process: import {w['import_s_cached']:.2f} s, first update {w['first_update_s_cached']:.2f}"
        f" s (cached kernels); {cold} compiling from an empty cache"
    )
    for k in (
        "tool_scenario_1_model_2ms_reference",
        "tool_scenario_1_model_2ms",
        "visual_scenario_1_model_2ms_reference",
        "visual_scenario_1_model_2ms",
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
        if "derivative_us" in r:
            print(
                f"    Drake: {r['derivative_evaluations']} derivative evaluations in {r['steps']} steps x"
                f" {r['derivative_us']:.1f} us = {r['derivatives_s']:.3f} s; dispatch and the rest"
                f" {r['dispatch_and_rest_s']:.3f} s"
            )
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
