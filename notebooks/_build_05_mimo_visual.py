"""Write notebooks/05_mimo_visual.ipynb (without outputs).

The notebook source lives here so that it can be reviewed as plain Python: each
code cell is a raw string, exactly as it appears in the notebook.
Regenerate with ``.venv/bin/python notebooks/_build_05_mimo_visual.py``.
"""

from pathlib import Path

from _nbbuild import code, md, write_notebook

NOTEBOOK = Path(__file__).resolve().with_name("05_mimo_visual.ipynb")

CELLS = [
    md(
        """
        # Chapters 6-7: the MIMO visual (camera-adjustment) system

        The camera robot servoes so that R1, R2, R3 appear at their features at q-bar_V: nine
        coordinates, six joints (the 9x6 adaptive loop, eq. 6.33's padded design). Section 6.2
        compares feedback only with feedforward (q-bar_V through T_forward) + feedback.

        1. the image-plane trajectories of R1..R3, both variants (Figs. 7.5-7.8);
        2. settling and per-point final errors against the dissertation's claims;
        3. the local minimum that feedback alone can reach (section 7.2.1), where it exists;
        4. the same loop through rendered images;
        5. robustness to the camera robot's true L2 / L4 (Figs. 7.9-7.10), a coarse grid here.

        Meshcat shows the run inline (its recording embedded, so it replays offline). With `VSDRAKE_SMOKE=1`
        the runs are short.
        """
    ),
    code(
        r"""
        import os

        import matplotlib.pyplot as plt
        import numpy as np
        from IPython.display import Markdown, display

        from vsdrake.diagrams.visual_system import VisualScenario, simulate_visual
        from vsdrake.scenarios.mimo import run, visual_metrics, visual_scenario
        from vsdrake.scenarios.registry import get_scenario

        SMOKE = os.environ.get("VSDRAKE_SMOKE") == "1"
        duration = 1.0 if SMOKE else 3.0
        """
    ),
    code(
        r"""
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        """
    ),
    md("## 1-2. Feedforward + feedback against feedback only (visual-scenario-2: 1 deg step on every joint)"),
    code(
        r"""
        runs = {}
        for ff in (True, False):
            sc = visual_scenario("visual-scenario-2", duration=duration, feedforward=ff)
            dut, series, wall = simulate_visual(sc)
            runs[ff] = (dut, series, visual_metrics(dut, series, sc, wall))
        rows = []
        for ff, (_, _, m) in runs.items():
            pp = m["final_feature_error_px_per_point"]
            rows.append(f"| {'feedforward + feedback' if ff else 'feedback only'} | {m['settling_time_s']:.3f} | "
                        f"{pp['R1']:.3f} | {pp['R2']:.3f} | {pp['R3']:.3f} | {m['final_position_error_mm']:.2f} |")
        display(Markdown("| variant | settling (s) | R1 (px) | R2 (px) | R3 (px) | camera error (mm) |\n"
                         "|---|---|---|---|---|---|\n" + "\n".join(rows)))
        claims = get_scenario("visual-scenario-2").dissertation
        display(Markdown("The dissertation:\n\n" + "\n".join(f"- **{k}**: {v}" for k, v in claims.items())))
        """
    ),
    md("The feedforward + feedback run in Meshcat (orange: the camera's frustum, blue: the camera centre's path):"),
    code(
        r"""
        import vsdrake

        recorded = vsdrake.run("visual-scenario-2", duration=duration, meshcat=meshcat)
        vsdrake.show(recorded)
        """
    ),
    code(
        r"""
        fig, axs = plt.subplots(1, 2, figsize=(13, 4.5))
        for ax, ff in zip(axs, (True, False)):
            _, s, _ = runs[ff]
            f = s["image_features"].reshape(len(s["t"]), 3, 3)
            f_des = s["desired_features"][-1].reshape(3, 3)
            for i in range(3):
                ax.plot(f[:, i, 0], f[:, i, 2], label=f"R{i + 1} (left image)")
                ax.plot(*f_des[i, [0, 2]], "r*", ms=12)
                ax.plot(*f[0, i, [0, 2]], "ko", ms=4)
            ax.set_xlim(0, 1920); ax.set_ylim(1080, 0); ax.set_aspect("equal")
            ax.set_title("feedforward + feedback" if ff else "feedback only"); ax.legend(); ax.grid(True)
            ax.set_xlabel("u_l (px)"); ax.set_ylabel("v (px)")
        plt.tight_layout(); plt.show()
        """
    ),
    md(
        """
        ## 3. The local minimum of feedback alone (section 7.2.1)

        The dissertation reports that feedback alone ends with six of the nine coordinates matched and
        R3's not. `docs/errata.md` records what vsdrake finds for this scene and controller; the cell below
        runs feedback only from a large start offset and prints where it ends.
        """
    ),
    code(
        r"""
        sc = VisualScenario(q_start_offset_deg=[10, -5, 5, 10, -10, 10], feedforward=False, duration=duration)
        dut, s, wall = simulate_visual(sc)
        m = visual_metrics(dut, s, sc, wall)
        per_point = m["final_feature_error_px_per_point"]
        print("feedback only, final error per point: " + ", ".join(f"{k} {v:.3f} px" for k, v in per_point.items()))
        """
    ),
    md("## 4. Rendered images (VTK, 1920 x 1080, integrated marker windows) against the analytic map"),
    code(
        r"""
        sc = VisualScenario(q_start_offset_deg=[10, -5, 5, 10, -10, 10], duration=0.1 if SMOKE else 0.5,
                            camera_fps=60.0)
        _, s_m, _ = simulate_visual(sc)
        dr, s_r, wall_r = simulate_visual(sc, features="rendered")
        n = min(len(s_m["t"]), len(s_r["t"]))
        gap = s_r["image_features"][:n] - s_m["image_features"][:n]
        print(f"rendered - model features: RMS {np.sqrt(np.mean(gap ** 2)):.3f} px, max {np.abs(gap).max():.3f} px; "
              f"sim/wall {sc.duration / wall_r:.3f}")
        """
    ),
    md("## 5. Robustness to the camera robot's true L2 / L4 (section 7.2.2)"),
    code(
        r"""
        scales = [0.9, 1.1] if SMOKE else [0.6, 0.8, 0.9, 1.0, 1.1, 1.3]
        pts = [
            dict(run("visual-scenario-1", duration=0.5 if SMOKE else 3.0, plant_camera_robot_scale={length: s}),
                 length=length, scale=s)
            for length in ("L2", "L4")
            for s in scales
        ]
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for length in ("L2", "L4"):
            p = [q for q in pts if q["length"] == length]
            ax.plot([100 * q["scale"] for q in p], [q["v1_ss_pct"] for q in p], "o-", label=f"{length}: v1")
            ax.plot([100 * q["scale"] for q in p], [q["v3_ss_pct"] for q in p], "s--", label=f"{length}: v3")
        ax.axhline(1.0, color="r", ls=":", label="1 %")
        ax.set_xlabel("true length (% of nominal)"); ax.set_ylabel("steady-state error (%)")
        ax.set_yscale("log"); ax.legend(); ax.grid(True)
        plt.show()
        """
    ),
]

if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
