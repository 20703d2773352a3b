"""Write notebooks/04_mimo_tool.ipynb (without outputs).

The notebook source lives here so that it can be reviewed as plain Python: each
code cell is a raw string, exactly as it appears in the notebook.
Regenerate with ``.venv/bin/python notebooks/_build_04_mimo_tool.py``.
"""

from pathlib import Path

from _nbbuild import code, md, write_notebook

NOTEBOOK = Path(__file__).resolve().with_name("04_mimo_tool.ipynb")

CELLS = [
    md(
        """
        # Chapters 6-7: the MIMO tool-manipulation system

        The camera robot holds q-bar_V; the tool robot is driven by the feedforward (IK of the target,
        then T_forward, eq. 6.22) plus the adaptive SVD/DLS Youla feedback (eqs. 6.6-6.19, 6.32-6.35)
        on the features of the two tool markers, with the feature estimate (eq. 6.24) and the bumpless
        switch when the markers are out of view. Both robots run the feedback-linearised inner loop on
        the full `MultibodyPlant`.

        1. the diagram and its blocks;
        2. the controller: one fixed filter C(s) times the DLS pseudo-inverse, against the per-channel
           Youla design of eqs. (6.16)-(6.19); the smooth damping of eq. (6.34);
        3. `tool-scenario-1` (Fig. 7.1) with the metrics next to the dissertation's claims;
        4. `tool-scenario-2`: out of view near the wrist singularity, the hand-over of the switch;
        5. the same loop through rendered images (VTK, 1920 x 1080 at 30 fps, pixel-area integrated marker windows);
        6. robustness to the true L2 / L4 (Fig. 7.4), a coarse grid here (`vsdrake sweep` for the full study).

        Meshcat shows the runs inline (the live server, and each run's recording embedded so it replays
        offline). With `VSDRAKE_SMOKE=1` the runs are short.
        """
    ),
    code(
        r"""
        import os

        import matplotlib.pyplot as plt
        import numpy as np
        from IPython.display import Markdown, display

        from vsdrake.control.adaptive import (
            direct_controller_response,
            gain_filter_response,
            smooth_damping,
        )
        from vsdrake.diagrams.tool_system import build_tool_system, simulate_tool
        from vsdrake.maps.mimo import ToolModel, h_jacobian
        from vsdrake.models.scene import load_scene
        from vsdrake.scenarios.mimo import run, tool_metrics, tool_scenario
        from vsdrake.scenarios.registry import get_scenario

        SMOKE = os.environ.get("VSDRAKE_SMOKE") == "1"
        scene = load_scene()
        """
    ),
    code(
        r"""
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        """
    ),
    md("## 1. The diagram"),
    code(
        r"""
        dut = build_tool_system(tool_scenario("tool-scenario-1"))
        print("subsystems:", [s.get_name() for s in dut.diagram.GetSystems()])
        print("outputs:", [dut.diagram.get_output_port(i).get_name() for i in range(dut.diagram.num_output_ports())])
        print("unobservable joints (feedforward only):", [f"q{j + 1}" for j in dut.unobservable_joints])
        """
    ),
    md(
        """
        ## 2. Gain x filter = the per-channel Youla design

        At one operating point, the controller's frequency response computed as J_DLS^+ C(s) and computed
        the long way (SVD, one Youla design per channel with python-control, recombined by eqs. 6.16-6.19)
        agree to rounding. The DLS gain only changes where eq. (6.34)'s measure is below sigma_th + delta: the arm's
        singularity measure (`vsdrake.kinematics.singularity_measure`, docs/errata.md X4), not J_H's own
        sigma_min / sigma_1, which is small at every working pose (the camera's weak depth direction).
        """
    ),
    code(
        r"""
        model = ToolModel.from_scene(scene)
        J = h_jacobian(scene.q_T_target() + np.deg2rad([5, -3, 4, 10, 8, 0]), model)
        w = np.logspace(-1, 3, 60)
        kw = dict(zeta=1.5, omega_n=10.0, tau_in=0.01, rank=model.observable_rank)  # 6: the constellation layout
        a = gain_filter_response(J, 1j * w, **kw)
        b = direct_controller_response(J, 1j * w, **kw)
        print(f"max |gain x filter - direct| / max |direct| = {np.abs(a - b).max() / np.abs(b).max():.2e}")
        fig, axs = plt.subplots(1, 2, figsize=(11, 3.5))
        for k, (i, j) in enumerate([(0, 0), (1, 2), (4, 3)]):
            axs[0].loglog(w, np.abs(b[:, i, j]), label=f"Gc[{i},{j}] direct")
            axs[0].loglog(w, np.abs(a[:, i, j]), "k:", lw=1)
        axs[0].set_xlabel("rad/s"); axs[0].set_ylabel("|Gc| (rad/px)"); axs[0].legend(); axs[0].grid(True, which="both")
        s = np.linspace(0, 0.02, 200)
        axs[1].plot(s, [smooth_damping(v) for v in s])
        axs[1].set_xlabel("sigma_min / sigma_1"); axs[1].set_ylabel("lambda (eq. 6.34)"); axs[1].grid(True)
        plt.show()
        """
    ),
    md("## 3. tool-scenario-1 (Table 7.1 scenario 1, Fig. 7.1)"),
    md(
        """
        The short way: `vsdrake.run` is `vsdrake run` as a function (the same registry, options and
        outputs); the result carries the metrics, the logged series and the run's plots.
        """
    ),
    code(
        r"""
        import vsdrake

        r = vsdrake.run("tool-scenario-1", duration=0.6 if SMOKE else 2.0, meshcat=meshcat)
        display(vsdrake.metrics_table(r.metrics, ["settling_time_s", "final_position_error_mm", "stable"]))
        print(f"{len(r.series['t'])} samples of {len(r.series)} series; claims passed: {r.claims_passed}")
        r.plot();
        """
    ),
    md(
        "The run's recording (the view frames both robots and the bolt; orange: the camera's frustum, blue: the tool path):"
    ),
    code(
        r"""
        vsdrake.show(r)
        """
    ),
    md("The building blocks underneath: the scenario, the simulated diagram and its metrics."),
    code(
        r"""
        duration = 0.6 if SMOKE else 2.0
        sc1 = tool_scenario("tool-scenario-1", duration=duration)
        d1, s1, wall = simulate_tool(sc1, meshcat=meshcat)
        m1 = tool_metrics(d1, s1, sc1, wall)
        keys = ["settling_time_s", "overshoot_pct", "final_position_error_mm", "final_orientation_error_deg",
                "final_feature_error_px", "features_out_of_view_s", "max_joint_speed_ratio", "stable",
                "real_time_factor"]
        claims = get_scenario("tool-scenario-1").dissertation
        rows = "\n".join(f"| {k} | {m1[k]:.4g} | {claims.get(k, '')} |" if isinstance(m1[k], float)
                         else f"| {k} | {m1[k]} | {claims.get(k, '')} |" for k in keys)
        display(Markdown("| metric | vsdrake | dissertation |\n|---|---|---|\n" + rows))
        print("flags:", m1["flags"])
        """
    ),
    code(
        r"""
        from vsdrake.kinematics import forward_kinematics

        t = s1["t"]
        X = scene.X_VT @ forward_kinematics(s1["tool_robot.state"][:, :6])
        X_t = scene.X_VT @ d1.X_TTe_target
        fig, axs = plt.subplots(1, 4, figsize=(15, 3.2))
        for k, ax in enumerate(axs[:3]):
            ax.plot(t, X[:, k, 3], label="end effector"); ax.axhline(X_t[k, 3], color="r", label="target")
            ax.set_title("XYZ"[k] + " (m, V-bar)"); ax.set_xlabel("t (s)"); ax.grid(True)
        axs[0].legend()
        axs[3].plot(t, s1["image_features"] - s1["desired_features"])
        axs[3].set_ylim(-20, 20); axs[3].set_title("feature error (px)"); axs[3].set_xlabel("t (s)"); axs[3].grid(True)
        plt.tight_layout(); plt.show()
        """
    ),
    md(
        """
        The feedforward of eq. (6.22) inverts the inner loop with tau_forward = 0.1 tau_in = 1 ms, so the
        joints move within a few milliseconds: far above the IRB 4600's axis speeds (the `flags` above;
        docs/errata.md). `tau_forward` is a scenario option (`--set tau_forward=0.1` slows it).
        """
    ),
    md("## 4. tool-scenario-2: out of view near the wrist singularity"),
    code(
        r"""
        sc2 = tool_scenario("tool-scenario-2", duration=0.3 if SMOKE else 1.0)
        d2, s2, wall = simulate_tool(sc2)
        m2 = tool_metrics(d2, s2, sc2, wall)
        display(vsdrake.metrics_table(m2, ["settling_time_s", "features_out_of_view_s", "switch_log",
                                           "final_position_error_mm", "final_orientation_error_deg",
                                           "sigma_min_normalised", "dls_measure", "dls_damping"]))
        t = s2["t"]
        fig, axs = plt.subplots(1, 3, figsize=(15, 3.2))
        axs[0].plot(t, s2["view_margin"][:, 0]); axs[0].axhline(0, color="k", lw=0.5)
        axs[0].set_title("view margin (px)"); axs[0].set_xlim(0, 0.05)
        axs[1].plot(t, s2["active_source"][:, 0]); axs[1].set_title("active source (1 = measured)")
        axs[1].set_xlim(0, 0.05)
        axs[2].semilogy(t[1:], s2["sigma_min"][1:, 0], label="J_H's sigma_min / sigma_1")
        axs[2].semilogy(t[1:], s2["singularity_measure"][1:, 0], label="arm's singularity measure (eq. 6.34)")
        axs[2].axhline(0.011, color="k", lw=0.5); axs[2].legend(); axs[2].set_title("damping band: below 0.011")
        for ax in axs: ax.set_xlabel("t (s)"); ax.grid(True)
        plt.tight_layout(); plt.show()
        """
    ),
    md("## 5. Rendered images: the same loop through the VTK stereo rig"),
    code(
        r"""
        scr = tool_scenario("tool-scenario-1", duration=0.1 if SMOKE else 0.5)
        dr, sr, wall_r = simulate_tool(scr, features="rendered")
        mr = tool_metrics(dr, sr, scr, wall_r)
        print(f"rendered ({dr.rig_camera.width}x{dr.rig_camera.height}, {dr.camera_fps:g} fps): "
              f"sim/wall {mr['real_time_factor']:.3f}, position error {mr['final_position_error_mm']:.2f} mm "
              f"after {scr.duration} s, estimation failures {mr['estimation_failures']}")
        """
    ),
    md(
        """
        What the loop saw: the stereo pair rendered at the run's last state, with the detector's tool-marker
        centres (+) and the desired features (x), zoomed on the tool.
        """
    ),
    code(
        r"""
        from vsdrake.diagrams.scene import set_scene_positions
        from vsdrake.diagrams.stereo_rig import build_stereo_rig, stereo_images
        from vsdrake.vision import TOOL_MARKERS, detect_stereo_features


        def rendered_detections(system, series):
            rig = build_stereo_rig(system.scene, camera=system.rig_camera)
            context = rig.CreateDefaultContext()
            set_scene_positions(rig, context, q_V=system.q_V, q_T=series["tool_robot.state"][-1, :6])
            left, right = stereo_images(rig, context)
            predicted = series["image_features"][-1].reshape(-1, 3)
            det = detect_stereo_features(left, right, TOOL_MARKERS[: len(predicted)], predicted, system.rig_camera)
            desired = series["desired_features"][-1].reshape(-1, 3)
            fig, axes = plt.subplots(1, 2, figsize=(14, 4.8))
            for ax, image, col, lens in ((axes[0], left, 0, "left"), (axes[1], right, 1, "right")):
                ax.imshow(image)
                ax.plot(det.features[det.valid, col], det.features[det.valid, 2], "+", color="yellow", ms=16, mew=2,
                        label="detected")
                ax.plot(desired[:, col], desired[:, 2], "x", color="cyan", ms=10, mew=2, label="desired")
                u, v = det.features[:, col], det.features[:, 2]
                ax.set_xlim(np.nanmin(u) - 120, np.nanmax(u) + 120)
                ax.set_ylim(np.nanmax(v) + 80, np.nanmin(v) - 80)
                ax.set_title(f"{lens} lens at t = {series['t'][-1]:.2f} s ({det.valid.sum()} of {len(det.valid)} found)")
                ax.set_xlabel("u (px)"); ax.set_ylabel("v (px)")
            axes[0].legend(loc="lower left")
            plt.tight_layout(); plt.show()
            return det


        DETECTED = rendered_detections(dr, sr)
        """
    ),
    md("## 6. Robustness to the true link lengths (section 7.1.2, Fig. 7.4)"),
    code(
        r"""
        scales = [0.5, 0.9, 1.1] if SMOKE else [0.5, 0.7, 0.9, 1.0, 1.1, 1.3]
        rows = []
        for length in ("L2", "L4"):
            for s in scales:
                m = run("tool-scenario-1", duration=0.5 if SMOKE else 4.0,
                        plant_tool_robot_scale={length: s})
                rows.append((length, s, m["steady_state_error_x_pct"], m["stable"]))
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for length in ("L2", "L4"):
            pts = [(s, e) for l, s, e, ok in rows if l == length]
            ax.plot([100 * s for s, _ in pts], [e for _, e in pts], "o-", label=length)
        ax.axhline(1.0, color="r", ls="--", label="1 %")
        ax.set_xlabel("true length (% of nominal)"); ax.set_ylabel("X steady-state error (%)")
        ax.set_yscale("log"); ax.legend(); ax.grid(True)
        plt.show()
        """
    ),
]

if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
