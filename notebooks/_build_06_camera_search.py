"""Write notebooks/06_camera_search.ipynb (without outputs).

Regenerate with ``.venv/bin/python notebooks/_build_06_camera_search.py``.
"""

from pathlib import Path

from _nbbuild import code, md, write_notebook

NOTEBOOK = Path(__file__).resolve().with_name("06_camera_search.ipynb")

CELLS = [
    md(
        """
        # Chapter 4: the camera-location search

        1. the camera operational space (section 4.3) in 3D: dexterous sphere ∩ detectable cone, gridded,
           reduced to the realistic space by IK within Table A.2 (Fig. 4.15), with the noise field on it;
        2. the energy cost and Table 4.1 (closed form, physical actuator model);
        3. the search path over the two-minima noise field for three energy thresholds (Fig. 4.16), in 3D,
           and Fig. 4.16's three regimes as rates over seeded fields;
        4. the sensitivity to K_est and K_sd (Tables 4.2-4.3) as success rates over seeded two-minima fields,
           next to the printed tables, with both readings of eq. (4.17)'s ties;
        5. the baselines side by side (brute force, cheapest-first, greedy, GP-LCB);
        6. rendered mode: what the camera sees at a node, and N from Algorithm 1 against the field;
        7. the search as a Drake diagram: the `CameraSearchDriver` moving the simulated camera robot.

        Deviations from the dissertation: [docs/errata.md](../docs/errata.md) (section 12).
        With `VSDRAKE_SMOKE=1` the tables use 3 seeds per cell and the diagram runs 2 iterations.
        """
    ),
    code(
        r"""
        import os

        import matplotlib.pyplot as plt
        import numpy as np
        from IPython.display import Markdown, display

        from vsdrake.search.algorithm import FieldEnvironment, SearchConfig, run_search
        from vsdrake.search.analysis import (
            TABLE_4_2, TABLE_4_3, Trials, baseline_table, energy_threshold_table, sensitivity_table)
        from vsdrake.diagrams.energy import table_4_1
        from vsdrake.diagrams.search import make_problem

        SMOKE = os.environ.get("VSDRAKE_SMOKE", "") not in ("", "0")
        SEEDS = range(3 if SMOKE else 20)
        problem = make_problem()  # section 4.4: E_bound = 12 W s, K_est = 5, K_sd = 50 1/m, two minima
        space, E, P = problem.space, problem.energy, problem.nodes
        env = FieldEnvironment(P, problem.field, problem.sigma_target)
        display(Markdown(f"nodes: {space.counts}; energy scale to Table 4.1: {problem.energy_scale:.3e}; "
                         f"N from {env.N.min()} (global minimum) to {env.N.max()}; start node {problem.start}"))
        """
    ),
    md("## 1. The operational space in 3D, with the noise field (N at σ_target = 1)"),
    code(
        r"""
        def show_space():
            fig = plt.figure(figsize=(12, 5))
            ax = fig.add_subplot(1, 2, 1, projection="3d")
            keep = {tuple(p) for p in np.round(P, 6).tolist()}
            removed = np.array([p for p in space.ideal_nodes if tuple(np.round(p, 6)) not in keep])
            ax.scatter(*P.T, s=4, label=f"realistic ({len(P)})")
            if len(removed):
                ax.scatter(*removed.T, s=14, c="r", label=f"removed by joint limits ({len(removed)})")
            ax.set_xlabel("X_V [m]"); ax.set_ylabel("Y_V [m]"); ax.set_zlabel("Z_V [m]")
            ax.set_title("Fig. 4.15: ideal -> realistic")
            ax.legend(fontsize=8)
            ax = fig.add_subplot(1, 2, 2, projection="3d")
            sc = ax.scatter(*P.T, c=env.N, s=6, cmap="viridis")
            ax.set_xlabel("X_V [m]"); ax.set_ylabel("Y_V [m]"); ax.set_zlabel("Z_V [m]")
            ax.set_title("noise field: two minima, one global")
            fig.colorbar(sc, ax=ax, label="N (pictures)", shrink=0.7)
            plt.show()


        show_space()
        """
    ),
    md("## 2. Table 4.1: energy of the P_initial -> P_final move (closed form, physical model)"),
    code(
        r"""
        def show_table_4_1():
            lines = ["| tau_delay [s] | E closed form [W s] | t_s [s] | printed E [W s] | printed t_s [s] |",
                     "|---|---|---|---|---|"]
            for td, e, ts, pe, pts in table_4_1():
                lines.append(f"| {td:.1f} | {e:.4g} | {ts:.3f} | {pe} | {pts} |")
            display(Markdown("\n".join(lines)))


        show_table_4_1()
        """
    ),
    md(
        """
        ## 3. Fig. 4.16: the search path for three energy thresholds

        Red: the path (initial nodes first); star: where the camera ended; the colour is N.
        """
    ),
    code(
        r"""
        def show_paths():
            fig = plt.figure(figsize=(15, 4.5))
            for k, ET in enumerate((0.0, 1.0, 12.0)):
                r = run_search(P, E, env, SearchConfig(E_bound=12.0, E_T=ET), start=problem.start)
                ax = fig.add_subplot(1, 3, k + 1, projection="3d")
                ax.scatter(*P.T, c=env.N, s=3, cmap="viridis", alpha=0.4)
                path = P[r.path]
                ax.plot(*path.T, "r.-", lw=0.8, ms=3)
                ax.scatter(*path[-1], c="k", marker="*", s=150)
                ax.set_title(f"E_T = {ET} W s: final N = {r.final_pictures} (best explored {r.best_explored_pictures},"
                             f" global {env.N.min()}), {r.iterations} iterations", fontsize=8)
                ax.set_xlabel("X_V"); ax.set_ylabel("Y_V"); ax.set_zlabel("Z_V")
            plt.show()


        show_paths()
        """
    ),
    code(
        r"""
        TRIALS = Trials(P, E, SEEDS, field="two_minima")


        def show_regimes():
            rows = energy_threshold_table(TRIALS, (0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 6.0, 12.0))
            lines = ["| E_T [W s] | global | aggressive (found, no return) | conservative (never found) | iterations |",
                     "|---|---|---|---|---|"]
            for r in rows:
                lines.append(f"| {r['E_T']:g} | {r['success_rate']:.0%} | {r['aggressive_rate']:.0%} | "
                             f"{r['conservative_rate']:.0%} | {r['iterations']:.1f} |")
            display(Markdown(f"**Fig. 4.16's regimes over {len(SEEDS)} seeded two-minima fields** (E_bound = 12 W s; "
                             "printed: aggressive below 0.5, global 0.5-3, conservative above 3 W s)\n\n"
                             + "\n".join(lines)))


        show_regimes()
        """
    ),
    md(
        """
        ## 4. Tables 4.2-4.3: sensitivity to K_est and K_sd (E_bound = 20 W s, E_T = 2 W s)

        Each cell is a mean (or a rate) over the seeded fields. "random": eq. (4.17)'s exact ties broken by
        the seed (the library default); "first": the lowest node index, as MATLAB's `min` does.
        """
    ),
    code(
        r"""
        def show_sensitivity():
            for key, printed in (("K_est", TABLE_4_2), ("K_sd", TABLE_4_3)):
                lines = [f"| {key} | ties | iterations | Avg_Dis_new [m] | success | printed (it., Avg_Dis_new, reached) |",
                         "|---|---|---|---|---|---|"]
                for tie in ("random", "first"):
                    for r in sensitivity_table(TRIALS, key, tie_break=tie):
                        v = int(r[key])
                        lines.append(f"| {v} | {tie} | {r['iterations']:.1f} | {r['avg_dis_new_m']:.3f} | "
                                     f"{r['success_rate']:.0%} | {printed[v]} |")
                display(Markdown(f"**{key}**\n\n" + "\n".join(lines)))


        show_sensitivity()
        """
    ),
    md("## 5. Baselines on the same fields (E_bound = 12 W s; brute force unbounded)"),
    code(
        r"""
        def show_baselines():
            t = baseline_table(TRIALS, E_bound=12.0, E_T=2.0)
            lines = ["| method | success | energy [W s] | nodes explored | final N / global N |", "|---|---|---|---|---|"]
            for name, r in t.items():
                lines.append(f"| {name} | {r['success_rate']:.0%} | {r['energy_used_ws']:.2f} | "
                             f"{r['nodes_explored']:.1f} | {r['final_over_global']:.3f} |")
            display(Markdown("\n".join(lines)))


        show_baselines()
        """
    ),
    md(
        """
        ## 6. Rendered mode

        The camera at three nodes (global minimum, mid, worst): the rendered left image with eq. (1.1)'s
        noise of σ = field(p_VC), and N from Algorithm 1 next to N from the field.
        """
    ),
    code(
        r"""
        from vsdrake.diagrams.rendered_environment import RenderedEnvironment
        from vsdrake.vision import add_image_noise


        def show_rendered():
            renv = RenderedEnvironment(P, problem.q, problem.field, problem.sigma_target, seed=1)
            order = np.argsort(env.sigma)
            nodes = [int(order[0]), int(order[len(order) // 2]), int(order[-1])]
            fig, axes = plt.subplots(1, 3, figsize=(15, 3.2))
            for ax, k in zip(axes, nodes):
                N = renv.pictures_needed(k)
                rec = renv.records[k]
                left = add_image_noise(renv.render(k)[0], rec["sigma_field"], np.random.default_rng([1, k, 0]))
                ax.imshow(left)
                ax.set_title(f"node {k}: sigma {rec['sigma_field']:.2f} -> estimated {rec['sigma_estimated']:.2f}; "
                             f"N {N} (field {env.N[k]})", fontsize=8)
                ax.axis("off")
            plt.show()


        show_rendered()
        """
    ),
    md(
        """
        ## 7. The search as a Drake diagram

        `build_camera_search` puts the `CameraSearchDriver` on the two-robot inner loop (MultibodyPlant,
        corrected Youla loop, feedback linearisation). The driver commands each node's IK solution, waits
        until |q − q_node| ≤ 1e-6 rad and |q̇| ≤ 1e-4 rad/s, takes N, and picks the next node. Here on the
        50 mm grid (51 nodes).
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
        from vsdrake.diagrams.search import build_camera_search, simulate_camera_search


        def show_diagram_search():
            p = make_problem(resolution=0.05, max_iterations=2 if SMOKE else 30)
            lib = run_search(p.nodes, p.energy, FieldEnvironment(p.nodes, p.field, 1.0), p.config, start=p.start)
            run = simulate_camera_search(build_camera_search(p, meshcat), max_time=30.0)
            a = run.arrivals
            display(Markdown(
                f"{len(a) - 1} moves in {run.sim_time:.2f} s simulated ({run.wall_time:.1f} s wall); same path as the "
                f"library: **{run.result.path == lib.path}**; camera at most {1e6 * a[:, 4].max():.2f} um from the node "
                f"when N was taken"))
            fig, ax = plt.subplots(figsize=(8, 3))
            ax.step(a[:, 0], [run.result.pictures[i] for i in range(len(a))], where="post")
            ax.set_xlabel("time [s]"); ax.set_ylabel("N at the node reached")
            plt.show()


        show_diagram_search()
        """
    ),
    md("The camera robot's moves in Meshcat, inline (the live server):"),
    code(
        r"""
        import vsdrake

        vsdrake.show(meshcat)
        """
    ),
]


if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
