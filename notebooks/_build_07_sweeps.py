"""Write notebooks/07_sweeps.ipynb (without outputs).

Regenerate with ``.venv/bin/python notebooks/_build_07_sweeps.py``.
"""

from pathlib import Path

from _nbbuild import code, md, write_notebook

NOTEBOOK = Path(__file__).resolve().with_name("07_sweeps.ipynb")

CELLS = [
    md(
        """
        # Batch sweeps on Dask

        A small robustness sweep run locally, the way `vsdrake sweep` runs it:

        1. a sweep file with two studies: the true tool robot's L2 scaled (section 7.1.2, the
           controller keeps the nominal model) and the camera search's K_est over seeded random
           noise fields (Table 4.2);
        2. run on an embedded `LocalCluster` (one single-threaded worker per core), one Parquet row per task;
        3. the rows as a DataFrame, and the report: the 1 % robustness range, the Fig. 7.4-style
           curve and the success table.

        The same sweep runs on an existing Dask cluster with `--scheduler tcp://host:8786`
        ([docs/sweeps.md](../docs/sweeps.md)). With `VSDRAKE_SMOKE=1` the studies are shorter.
        """
    ),
    code(
        r"""
        import os
        import tempfile
        from pathlib import Path

        import yaml
        from IPython.display import Image, Markdown, display

        from vsdrake.sweeps import read_results, run_sweep, write_report

        SMOKE = os.environ.get("VSDRAKE_SMOKE") == "1"
        OUT = Path(tempfile.mkdtemp(prefix="vsdrake-sweep-")) / "demo" if SMOKE else Path("../results/sweeps-demo")
        SWEEP = {
            "name": "demo",
            "scenario": "tool-scenario-1",
            "seed": 1,
            "studies": [
                {"name": "L2", "base": {"duration": 0.3 if SMOKE else 4.0},
                 "parameters": {"plant_tool_robot_scale.L2": {"grid": {"start": 0.6, "stop": 1.4, "num": 5 if SMOKE else 9}}},
                 "metrics": ["steady_state_error_x_pct", "final_position_error_mm", "settling_time_s", "stable"]},
                {"name": "K_est", "scenario": "camera-search", "samples": 3 if SMOKE else 10,
                 "base": {"field": "random", "energy_bound": 20.0, "energy_threshold": 2.0},
                 "parameters": {"k_est": [50, 5, 1]},
                 "metrics": ["reached_global_minimum", "iterations", "avg_dis_new_m"]},
            ],
            "report": {
                "success": [{"metric": "steady_state_error_x_pct", "max": 1.0}, {"metric": "stable", "equals": True}],
                "ranges": [{"parameter": "plant_tool_robot_scale.L2", "nominal": 1.0}],
                "curves": [{"x": "plant_tool_robot_scale.L2", "y": "steady_state_error_x_pct", "hline": 1.0,
                            "study": "L2", "title": "steady-state X error vs L2 scale"}],
                "tables": [{"rows": "k_est", "value": "iterations", "study": "K_est"}],
            },
        }
        sweep_file = OUT.parent / "demo.yaml"
        sweep_file.parent.mkdir(parents=True, exist_ok=True)
        sweep_file.write_text(yaml.safe_dump(SWEEP, sort_keys=False))
        display(Markdown(f"sweep file `{sweep_file}`, output `{OUT}`"))
        """
    ),
    md(
        """
        ## Run

        `run_sweep` validates the file (unknown names are rejected with the valid ones), starts a
        `LocalCluster`, and writes each row as it completes. Running the cell again skips the
        finished tasks: the directory is resumable.
        """
    ),
    code(
        r"""
        def run():
            result = run_sweep(sweep_file, OUT, progress="log")
            print(result.summary())
            return result


        result = run()
        """
    ),
    code(
        r"""
        def show_rows():
            df = read_results(OUT)
            cols = ["study", "status", "param.plant_tool_robot_scale.L2", "param.k_est", "seed",
                    "metric.steady_state_error_x_pct", "metric.reached_global_minimum", "wall_time_s", "worker"]
            display(df[[c for c in cols if c in df]].sort_values(["study", "param.plant_tool_robot_scale.L2"]))


        show_rows()
        """
    ),
    md(
        """
        ## Report

        The same as `vsdrake report DIR`: an HTML page with the tables and curves.
        """
    ),
    code(
        r"""
        def show_report():
            report = write_report(OUT)
            for line in report.highlights:
                display(Markdown(f"- {line}"))
            for name in ("status", "ranges", "table_0_K_est"):
                if name in report.tables:
                    display(Markdown(f"**{name}**"), report.tables[name])
            for png in report.figures:
                display(Image(filename=str(png)))
            display(Markdown(f"page: `{report.html}`"))


        show_report()
        """
    ),
    md(
        """
        ## One row, watched

        Any row is an ordinary run: here the tool run with the true L2 at 130 % (the sweep's worst row),
        recorded in Meshcat and embedded so it replays offline.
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

        row = vsdrake.run("tool-scenario-1", duration=0.3 if SMOKE else 2.0, plant_tool_robot_scale={"L2": 1.3},
                          meshcat=meshcat)
        display(vsdrake.metrics_table(row.metrics, ["steady_state_error_x_pct", "final_position_error_mm", "stable"]))
        vsdrake.show(row)
        """
    ),
]


if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
