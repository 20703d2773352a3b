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

        1. the camera operational space (section 4.3): dexterous sphere ∩ detectable cone, gridded,
           reduced to the realistic space by IK within Table A.2 (Fig. 4.15);
        2. the energy cost and Table 4.1 (closed form, physical actuator model);
        3. the search path over the two-minima noise field for three energy thresholds (Fig. 4.16);
        4. the sensitivity to K_est and K_sd (Tables 4.2-4.3) as success rates over seeded random fields.

        Deviations from the dissertation: [docs/errata_search_draft.md](../docs/errata_search_draft.md).
        With `VSDRAKE_SMOKE=1` the sensitivity tables use 3 seeds per cell.
        """
    ),
    code(
        r'''
        import os

        import matplotlib.pyplot as plt
        import numpy as np
        from IPython.display import Markdown, display

        from vsdrake.scenarios.search import setup
        from vsdrake.search.algorithm import (
            FieldEnvironment, SearchConfig, avg_dis_new, dissertation_field, random_field, run_search)
        from vsdrake.search.energy import table_4_1

        SMOKE = os.environ.get("VSDRAKE_SMOKE") == "1"
        space, E, scale = setup(0.025, 0.0)
        P = space.nodes
        start = int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))
        display(Markdown(f"nodes: {space.counts}; energy scale to Table 4.1: {scale:.3e}"))
        '''
    ),
    code(
        r'''
        def show_space():
            fig = plt.figure(figsize=(7, 5))
            ax = fig.add_subplot(projection="3d")
            keep = {tuple(p) for p in np.round(P, 6).tolist()}
            removed = np.array([p for p in space.ideal_nodes if tuple(np.round(p, 6)) not in keep])
            ax.scatter(*P.T, s=4, label=f"realistic ({len(P)})")
            if len(removed):
                ax.scatter(*removed.T, s=12, c="r", label=f"removed by joint limits ({len(removed)})")
            ax.set_xlabel("X_V [m]"); ax.set_ylabel("Y_V [m]"); ax.set_zlabel("Z_V [m]")
            ax.legend()
            plt.show()


        show_space()
        '''
    ),
    code(
        r'''
        def show_table_4_1():
            lines = ["| tau_delay [s] | E closed form [W s] | t_s [s] | printed E [W s] | printed t_s [s] |",
                     "|---|---|---|---|---|"]
            for td, e, ts, pe, pts in table_4_1():
                lines.append(f"| {td:.1f} | {e:.4g} | {ts:.3f} | {pe} | {pts} |")
            display(Markdown("\n".join(lines)))


        show_table_4_1()
        '''
    ),
    code(
        r'''
        def show_paths():
            env = FieldEnvironment(P, dissertation_field(P), 1.0)
            fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
            for ax, ET in zip(axes, (0.0, 1.0, 12.0)):
                r = run_search(P, E, env, SearchConfig(E_bound=12.0, E_T=ET), start=start)
                sc = ax.scatter(P[:, 0], P[:, 1], c=env.N, s=6, cmap="viridis")
                path = P[r.path]
                ax.plot(path[:, 0], path[:, 1], "r.-", lw=0.8)
                ax.plot(*path[-1, :2], "k*", ms=12)
                ax.set_title(f"E_T = {ET}: final N = {r.final_pictures} (best {r.best_explored_pictures}), "
                             f"{r.iterations} moves", fontsize=9)
                ax.set_xlabel("X_V [m]")
            axes[0].set_ylabel("Y_V [m]")
            fig.colorbar(sc, ax=axes, label="N (pictures)")
            plt.show()


        show_paths()
        '''
    ),
    code(
        r'''
        def show_sensitivity():
            seeds = range(3 if SMOKE else 20)
            envs = [FieldEnvironment(P, random_field(P, s), 1.0) for s in seeds]
            for name, key in (("K_est (K_sd = 50)", "K_est"), ("K_sd (K_est = 5)", "K_sd")):
                lines = [f"| {key} | iterations | Avg_Dis_new [m] | success |", "|---|---|---|---|"]
                for k in (90, 70, 50, 30, 10, 5, 1):
                    kw = {"K_est": 5.0, "K_sd": 50.0, key: float(k)}
                    rs = [run_search(P, E, env, SearchConfig(E_bound=20.0, E_T=2.0, seed=s, **kw), start=start)
                          for s, env in zip(seeds, envs)]
                    it = np.mean([r.iterations for r in rs])
                    ad = np.mean([avg_dis_new(P, r) for r in rs])
                    ok = np.mean([r.final_pictures == env.N.min() for r, env in zip(rs, envs)])
                    lines.append(f"| {k} | {it:.1f} | {ad:.3f} | {ok:.0%} |")
                display(Markdown(f"**{name}**, E_bound = 20 W s, E_T = 2 W s\n\n" + "\n".join(lines)))


        show_sensitivity()
        '''
    ),
]


if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
