"""Write notebooks/03_siso_control.ipynb (without outputs).

The notebook source lives here so that it can be reviewed as plain Python: each
code cell is a raw string, exactly as it appears in the notebook.
Regenerate with ``.venv/bin/python notebooks/_build_03_siso_control.py``.
"""

from pathlib import Path

from _nbbuild import code, md, write_notebook

NOTEBOOK = Path(__file__).resolve().with_name("03_siso_control.ipynb")

CELLS = [
    md(
        """
        # Chapter 5: Youla designs and the SISO outer loops

        1. the Youla designs (python-control): the inner joint loop (corrected eq. 5.17) and the
           outer loops for feedback linearisation (eqs. 5.39-5.43) and model linearisation
           (eqs. 5.52-5.55); Bode plots of T, S and Y (Figs. 5.6 and 5.9);
        2. the printed eq. 5.17 against the corrected controller, and T_inner's step (24.9 % overshoot);
        3. the step-response families of the SISO visual cases (Figs. 5.16-5.19) and tool cases
           (Figs. 5.20-5.21), simulated as Drake diagrams (`vsdrake.diagrams.siso`);
        4. the feature estimator and the bumpless switch handing over in tool case 2;
        5. feedback linearisation *with* feedforward (the text: "unstable"), and why;
        6. zeta_opt: eq. 5.98 against a brute-force search (Fig. 5.23).

        Deviations from the dissertation are listed with evidence in
        [docs/errata.md](../docs/errata.md) (section 9). With `VSDRAKE_SMOKE=1`
        the notebook runs short simulations and coarse grids.
        """
    ),
    code(
        r'''
        import io
        import math
        import os

        import control
        import matplotlib.pyplot as plt
        import numpy as np
        from IPython.display import Image, Markdown, display

        from vsdrake.control.lyapunov import brute_force_zeta_opt, zeta_opt_estimate
        from vsdrake.control.youla import (
            feedback_linearization_design,
            inner_loop_design,
            inner_loop_printed_controller,
            inner_loop_T,
            model_linearization_visual_design,
        )
        from vsdrake.scenarios.siso import scenario_config, siso_configs
        from vsdrake.scenarios.siso_plots import plot_family, plot_switch
        from vsdrake.scenarios.siso_response import response_metrics, simulate_response

        SMOKE = os.environ.get("VSDRAKE_SMOKE", "") not in ("", "0")
        ZETAS = (0.5, 1.0) if SMOKE else (0.3, 0.5, 0.7, 1.0, 1.5, 2.0)
        DURATION = 1.0 if SMOKE else 4.0


        def show(fig):
            """Display a matplotlib Figure as PNG (works with any backend, also headless)."""
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
            plt.close(fig)
            display(Image(buf.getvalue()))
        '''
    ),
    md(
        """
        ## 1. Youla designs: T, S and Y

        `youla_design(G, T)` checks the interpolation conditions at G's unstable poles (eqs. 5.10-5.11),
        forms Y = T/G, S = 1 - T and Gc = Y/S, cancels common pole-zero pairs exactly and verifies the
        result on a frequency grid. For the feedback-linearised plant 1/s^2 the text's T (eq. 5.40) has an
        extra pole at 1/tau_ext = 10 omega_n; for the model-linearised plant C1 T_inner (eq. 5.51) the
        closed loop is a plain second-order system (eq. 5.53).
        """
    ),
    code(
        r"""
        def bode_T_S_Y(design, title, ax):
            w = np.logspace(-1, 4, 400)
            for name in ("T", "S", "Y"):
                tf = getattr(design, name)
                mag = np.abs(np.asarray(tf(1j * w)).ravel())
                ax.loglog(w, mag, label=name)
            ax.axvline(10, color="k", lw=0.6, ls=":")
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("omega (rad/s)")
            ax.set_ylabel("|.| (linear)")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend()


        def show_bode():
            fl = feedback_linearization_design(0.7)
            ml = model_linearization_visual_design(0.7, math.radians(20))
            fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
            bode_T_S_Y(fl, "Fig. 5.6: feedback linearisation (zeta = 0.7, omega_n = 10 rad/s)", axes[0])
            bode_T_S_Y(ml, "Fig. 5.9: model linearisation (phi = 20 deg)", axes[1])
            show(fig)
            print("FL controller Gc (eq. 5.43):", fl.Gc, "\nML controller Gc (eq. 5.55):", ml.Gc)


        show_bode()
        """
    ),
    md(
        """
        ## 2. The inner loop: the printed eq. 5.17 is unstable

        The design gives Gc = (3 tau s + 1)/(tau^3 s + 3 tau^2); the text prints 3 tau^2 s + 1 in the
        numerator. With 1/s^2 that printed controller has closed-loop poles at +4.7 +- 56.6j (tau = 0.01 s).
        The correct T_inner = (3 tau s + 1)/(tau s + 1)^3 overshoots a step by 24.9 % (peak at 3 tau).
        """
    ),
    code(
        r"""
        def show_inner_loop():
            tau = 0.01
            G = control.tf([1], [1, 0, 0])
            design = inner_loop_design(tau)
            printed = control.feedback(inner_loop_printed_controller(tau) * G, 1)
            display(Markdown(
                f"corrected closed-loop poles: `{np.round(design.closed_loop_poles(), 3)}`  \n"
                f"printed eq. 5.17 closed-loop poles: `{np.round(printed.poles(), 3)}`"))
            t = np.linspace(0, 0.15, 1501)
            _, y = control.step_response(inner_loop_T(tau), t)
            fig, ax = plt.subplots(figsize=(6, 3), layout="constrained")
            ax.plot(t, y)
            ax.axhline(1, color="k", ls="--", lw=0.8)
            ax.axvline(3 * tau, color="r", ls=":", lw=0.8)
            ax.set_title(f"T_inner step: overshoot {100 * (y.max() - 1):.1f} % at t = {t[y.argmax()]:.3f} s", fontsize=9)
            ax.set_xlabel("t (s)")
            show(fig)


        show_inner_loop()
        """
    ),
    md(
        """
        The same step on both robots' `MultibodyPlant` (feedback linearisation + the corrected Gc), recorded in
        Meshcat and embedded so it replays offline:
        """
    ),
    code(
        r"""
        from pydrake.geometry import StartMeshcat

        meshcat = StartMeshcat()
        """
    ),
    code(
        r"""
        import vsdrake

        step = vsdrake.run("inner-loop-step", meshcat=meshcat)
        display(vsdrake.metrics_table(step.metrics, ["settling_time_s", "overshoot_pct", "stable"]))
        vsdrake.show(step)
        """
    ),
    md(
        """
        ## 3. Step-response families (Figs. 5.16-5.21)

        Each panel is one controller variant, each curve one damping ratio: (a) model linearisation with
        feedback only, (b) feedback linearisation, (c) model linearisation with feedback and feedforward.
        The visual output is the camera orientation O_z^C = phi + q~_V (target 0 deg); the tool output is the
        tool angle q~_T (target 50 deg).
        """
    ),
    code(
        r"""
        def family(name, methods=("ml", "fl", "ml_ff")):
            cfg = siso_configs()[name]
            responses = [simulate_response(cfg, m, z, duration=DURATION) for m in methods for z in ZETAS]
            fig = plot_family(cfg, responses, t_max=DURATION)
            show(fig)
            rows = ["| method | zeta | settling (s) | overshoot (%) | stable |", "|---|---|---|---|---|"]
            for r in responses:
                m = response_metrics(r)
                rows.append(f"| {r.method} | {r.zeta:g} | {m['settling_time_s']:.3f} | {m['overshoot_pct']:.1f} | {m['stable']} |")
            display(Markdown("\n".join(rows)))
            return responses


        for name in ("siso-visual-case1", "siso-visual-case2", "siso-visual-case3", "siso-visual-case4"):
            family(name)
        """
    ),
    code(
        r"""
        tool_case1 = family("siso-tool-case1")
        tool_case2 = family("siso-tool-case2")
        """
    ),
    md(
        """
        ## 4. Feature estimation and the bumpless switch (tool case 2)

        With q_V = -65 deg and L_t/L_VT = 0.135 (L_VT = 1.0 m, the geometry that reproduces the text's
        view interval 35.21...134.79 deg) the tool starts out of view. The loop runs on the estimate
        p~ = H(q_T) until q~_T enters the view, then the switch hands over to the measurement. At the
        switch the output keeps its value and the difference decays with a 0.05 s time constant.
        """
    ),
    code(
        r"""
        def show_switch():
            cfg = siso_configs()["siso-tool-case2"]
            for method in ("ml", "fl"):
                r = simulate_response(cfg, method, 1.0, duration=min(DURATION, 1.0))
                m = response_metrics(r)
                show(plot_switch(cfg, r, t_max=min(DURATION, 1.0)))
                for ev in m["switch_events"]:
                    display(Markdown(
                        f"**{method}**: switch {ev['from']} -> {ev['to']} at t = {ev['t_s']:.4f} s; output jump "
                        f"{ev['output_jump']:.1e} mm, source gap (a hard switch's step) {ev['source_gap']:.3f} mm"))


        show_switch()
        """
    ),
    md(
        """
        ## 5. Feedback linearisation with feedforward

        Section 5.4: "The step responses of feedback linearization with feedforward controllers are unstable".
        Reproduced: every case diverges within 30 ms. The nonlinear interface computes the whole inner-loop
        reference, so the added feedforward q_ff enters as v'' = U + G q_ff; an equilibrium needs
        Gc(0) F tan(theta) = (3F/tau^2) sec^2(theta) q-bar, which has no real solution once |q-bar| exceeds
        tau^2 Gc(0)/6 = 0.08 deg. For a 0.05 deg target the loop converges, to the wrong bearing (-19.5 deg).
        """
    ),
    code(
        r"""
        def show_fl_ff():
            rows = ["| case | terminated |", "|---|---|"]
            for name in ("siso-visual-case1", "siso-visual-case2"):
                r = simulate_response(siso_configs()[name], "fl_ff", 1.0, duration=0.2)
                rows.append(f"| {name} | {r.terminated.replace('|', '')} |")
            r = simulate_response(scenario_config("siso-visual-case1", phi_deg=0.05), "fl_ff", 1.0, duration=DURATION)
            rows.append(f"| phi = 0.05 deg | converged to O_z = {r.y[-1]:.2f} deg (target 0) |")
            display(Markdown("\n".join(rows)))


        show_fl_ff()
        """
    ),
    md(
        """
        ## 6. zeta_opt: eq. 5.98 against brute force (Fig. 5.23)

        Eq. 5.98 maximises the Lyapunov decay-rate estimate beta_est (eq. 5.97) over zeta. The brute force
        simulates the model-linearised nonlinear loop (eqs. 5.69-5.70) for every (phi, zeta) and reports two
        readings of "fastest response with no (or little) overshoot": the shortest 2 % settling time, and
        the smallest zeta without overshoot (<= 0.1 %).
        """
    ),
    code(
        r"""
        def show_zeta_opt():
            phi_deg = np.unique(np.r_[np.arange(1, 61, 10.0 if SMOKE else 1.0), 20.0, 60.0])
            zeta = np.arange(0.1, 1.0 + 1e-9, 0.05 if SMOKE else 0.01)
            bf = brute_force_zeta_opt(np.radians(phi_deg), np.round(zeta, 10), duration=4.0 if SMOKE else 8.0)
            est = zeta_opt_estimate(np.radians(phi_deg))
            est165 = zeta_opt_estimate(np.radians(phi_deg), k2_coefficient=1.65)
            fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
            ax.plot(phi_deg, est, label="eq. 5.98 (1.71 as printed)")
            ax.plot(phi_deg, est165, "--", label="eq. 5.98 with 2 x 0.825 = 1.65")
            ax.plot(phi_deg, bf.zeta_opt_no_overshoot, "o", ms=3, label="brute force: smallest zeta without overshoot")
            ax.plot(phi_deg, bf.zeta_opt_settling, "s", ms=3, label="brute force: shortest 2 % settling")
            ax.plot(phi_deg, np.cos(np.radians(phi_deg)), ":", label="cos(phi) (linearised critical damping)")
            ax.set_xlabel("phi (deg)")
            ax.set_ylabel("zeta_opt")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
            show(fig)
            for p in (20, 60):
                if p in phi_deg:
                    i = int(np.nonzero(phi_deg == p)[0][0])
                    display(Markdown(
                        f"phi = {p} deg: eq. 5.98 {est[i]:.3f}; brute force no-overshoot {bf.zeta_opt_no_overshoot[i]:.2f}, "
                        f"shortest settling {bf.zeta_opt_settling[i]:.2f}"))


        show_zeta_opt()
        """
    ),
]


if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
