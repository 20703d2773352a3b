"""The plot set of a run (issue 15 item 1): the files each run kind writes, and what the figures hold.

The figures come from the pure functions of ``vsdrake.scenarios.plots`` / ``mimo_plots`` on real short runs
(0.3 s tool and visual runs, a coarse camera search); the files from ``vsdrake run`` itself.
"""

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.legend import Legend
from matplotlib.patches import Rectangle
from matplotlib.ticker import ScalarFormatter
from numpy.testing import assert_allclose, assert_array_equal

import vsdrake
from vsdrake import cli
from vsdrake.diagrams.tool_system import simulate_tool
from vsdrake.diagrams.visual_system import simulate_visual
from vsdrake.errors import InvalidArgumentError, VsdrakeError
from vsdrake.kinematics import JOINT_LIMITS
from vsdrake.scenarios import plots
from vsdrake.scenarios.camera_location import locate_camera
from vsdrake.scenarios.mimo import tool_scenario, visual_scenario
from vsdrake.scenarios.mimo_plots import TOOL_PLOTS, VISUAL_PLOTS, tool_run_figures, visual_run_figures
from vsdrake.scenarios.output import current_plot_formats, plot_formats, save_figure
from vsdrake.scenarios.search import search_figures
from vsdrake.search.algorithm import FieldEnvironment

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = 0.3


@pytest.fixture(scope="module")
def tool_run():
    sc = tool_scenario("tool-scenario-1", duration=SHORT)
    dut, series, _ = simulate_tool(sc)
    return sc, dut, series, tool_run_figures(series, dut, sc, "tool-scenario-1")


@pytest.fixture(scope="module")
def visual_run():
    sc = visual_scenario("visual-scenario-1", duration=SHORT)
    dut, series, _ = simulate_visual(sc)
    return sc, dut, series, visual_run_figures(series, dut, sc, "visual-scenario-1")


@pytest.fixture(scope="module")
def search_run():
    loc = locate_camera(resolution=0.05)
    p = loc.problem
    N = FieldEnvironment(p.nodes, p.field, p.sigma_target).N
    return loc, N, search_figures(p, loc.result, N, title="camera-search", outcome="global")


def _data_axes(fig):
    """The figure's visible plotting axes (not colorbars)."""
    return [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]


def _check_labelled(name, fig):
    """Titled, every axis labelled (a shared x axis once), every labelled curve in a legend, no offset ticks."""
    assert fig.get_suptitle(), name
    legends = [ax.get_legend() for ax in fig.axes if isinstance(ax.get_legend(), Legend)]
    assert legends, name
    in_legend = {txt.get_text() for leg in legends for txt in leg.get_texts()}
    for ax in _data_axes(fig):
        where = f"{name}: {ax.get_title()!r}"
        assert ax.get_title() and ax.get_ylabel(), where
        assert any(a.get_xlabel() for a in ax.get_shared_x_axes().get_siblings(ax)), where
        labels = {ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")}
        assert labels <= in_legend, (where, labels - in_legend)
        for axis in (ax.xaxis, ax.yaxis):
            fmt = axis.get_major_formatter()
            if isinstance(fmt, ScalarFormatter):
                assert fmt.get_useOffset() is False, where


def _lines(ax, label):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, (label, [ln.get_label() for ln in ax.get_lines()])
    return found[0]


# -- the files ---------------------------------------------------------------------------------------------
def test_vsdrake_run_svg_writes_the_tool_plot_set_as_png_and_svg(tmp_path, capsys):
    out = tmp_path / "tool"
    assert cli.main(["run", "tool-scenario-1", "--duration", str(SHORT), "--out", str(out), "--svg"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in out.glob("*.png")) == sorted(TOOL_PLOTS)
    assert not (out / "joints_and_features.png").exists()
    for name in TOOL_PLOTS:
        png, svg = out / name, (out / name).with_suffix(".svg")
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000, name
        width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
        assert width > 1000 and height > 500, (name, width, height)  # 150 dpi, not a thumbnail
        assert svg.stat().st_size > 10_000 and "<svg" in svg.read_text()[:2000], name


def test_without_svg_only_png_and_the_camera_search_writes_its_plots(tmp_path):
    r = vsdrake.run("camera-search", out=tmp_path, baselines=False, resolution=0.05)
    assert [p.name for p in r.plots] == ["search_iterations.png", "search_path.png"]
    assert all(p.read_bytes()[:8] == PNG_MAGIC and p.stat().st_size > 10_000 for p in r.plots)
    assert not list(tmp_path.glob("*.svg"))


def test_plot_formats_are_checked_and_scoped(tmp_path):
    assert current_plot_formats() == ("png",)
    with plot_formats(("png", "svg")):
        assert current_plot_formats() == ("png", "svg")
        with plot_formats(["png"]):
            assert current_plot_formats() == ("png",)
        assert current_plot_formats() == ("png", "svg")
    assert current_plot_formats() == ("png",)
    for bad in (("svg",), ("png", "jpeg"), 3):
        with pytest.raises(InvalidArgumentError, match=r"must include 'png' and be among \['png', 'svg', 'pdf'\]"):
            with plot_formats(bad):
                pass
    fig = plots.feature_error_figure([0.0, 1.0], [[3.0, 3.0, 3.0], [1.0, 1.0, 1.0]], [[0.0] * 3] * 2)
    with pytest.raises(InvalidArgumentError, match="ends in .png"):
        save_figure(tmp_path, fig, "errors.svg")
    path = save_figure(tmp_path, fig, "errors.png", formats=("png", "pdf"))
    assert path.read_bytes()[:8] == PNG_MAGIC and path.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-"
    with pytest.raises(InvalidArgumentError, match="svg must be True or False"):
        vsdrake.run("tool-scenario-1", svg="yes")


# -- the MIMO figures --------------------------------------------------------------------------------------
@pytest.mark.parametrize("run", ["tool_run", "visual_run"])
def test_every_mimo_figure_is_titled_labelled_with_legends_and_no_offset(run, request):
    _, _, _, figs = request.getfixturevalue(run)
    assert list(figs) == list(TOOL_PLOTS if run == "tool_run" else VISUAL_PLOTS)
    for name, fig in figs.items():
        _check_labelled(name, fig)
        assert fig.get_suptitle().startswith(run.replace("_run", "-scenario-1")), name


def test_the_image_plane_plots_the_logged_features_in_both_lenses(tool_run):
    _, dut, series, figs = tool_run
    f, d = series["image_features"], series["desired_features"]
    left, right = _data_axes(figs["image_plane.png"])
    cam = dut.tool_model.camera
    for col, ax in ((0, left), (1, right)):
        for i in range(dut.tool_model.n_points):
            line = _lines(ax, f"I{i + 1}")
            assert_array_equal(line.get_xdata(), f[:, 3 * i + col])
            assert_array_equal(line.get_ydata(), f[:, 3 * i + 2])
            target = [ln for ln in ax.get_lines() if ln.get_marker() == "*" and ln.get_color() == line.get_color()]
            assert_array_equal([target[0].get_xdata()[0], target[0].get_ydata()[0]], d[-1, [3 * i + col, 3 * i + 2]])
        (border,) = [p for p in ax.patches if isinstance(p, Rectangle)]
        assert (border.get_width(), border.get_height()) == (cam.width, cam.height) == (1920, 1080)
        assert ax.yaxis_inverted()  # v grows downwards
        lo, hi = ax.get_xlim()
        assert lo <= -0.5 and hi >= cam.width - 0.5  # the whole image is in view


def test_error_joint_and_jacobian_figures_hold_the_series(tool_run):
    sc, dut, series, figs = tool_run
    t = series["t"]
    (ax,) = _data_axes(figs["feature_error.png"])
    assert ax.get_yscale() == "log"
    largest = _lines(ax, "max_i |s_i - s*_i| (the band's measure)").get_ydata()
    assert_allclose(largest, np.abs(series["image_features"] - series["desired_features"][-1]).max(axis=1))
    assert [ln.get_ydata()[0] for ln in ax.get_lines() if ln.get_label() == "0.5 px band"] == [0.5]

    pos, ori = _data_axes(figs["pose_error.png"])
    assert pos.get_yscale() == ori.get_yscale() == "log"
    assert "1 mm band" in [ln.get_label() for ln in pos.get_lines()]

    angles = _data_axes(figs["joint_angles.png"])
    assert len(angles) == 6
    q = series["tool_robot.state"][:, :6]
    for j, ax in enumerate(angles):
        assert_allclose(_lines(ax, f"q{j + 1}").get_ydata(), np.rad2deg(q[:, j]))
        lo, hi = np.rad2deg(JOINT_LIMITS[j])
        assert ax.get_title().startswith(f"q{j + 1}: range [{lo:g}, {hi:g}] deg")

    vel, frac = _data_axes(figs["joint_velocities.png"])
    assert_allclose(_lines(vel, "q1").get_ydata(), np.rad2deg(series["tool_robot.state"][:, 6]))
    assert any("not enforced (ideal)" in ln.get_label() for ln in frac.get_lines())

    sigma, lam, switch = _data_axes(figs["jacobian.png"])
    assert_array_equal(_lines(sigma, "sigma_min / sigma_1 of J (1 / cond J)").get_xdata(), t)
    assert_allclose(_lines(lam, "lambda").get_ydata(), series["damping"][:, 0])
    assert_allclose(_lines(switch, "active source").get_ydata(), series["active_source"][:, 0])
    assert "eq. 6.34" in sigma.get_title() and f"lambda_max = {sc.dls_lambda_max:g}" in [
        ln.get_label().split(" (")[0] for ln in lam.get_lines()
    ]


def test_visual_features_have_no_offset_tick_labels(visual_run):
    _, dut, series, figs = visual_run
    fig = figs["features.png"]
    FigureCanvasAgg(fig).draw()
    axes = _data_axes(fig)
    assert len(axes) == 9
    for ax in axes:
        assert ax.yaxis.get_major_formatter().get_offset() == ""  # not "+1.14e3"
    assert_array_equal(_lines(axes[0], "measured s").get_ydata(), series["image_features"][:, 0])
    (_, _, markers) = _data_axes(figs["jacobian.png"])
    assert_array_equal(_lines(markers, "markers detected").get_ydata(), (series["features_valid"] > 0.5).sum(axis=1))


def test_a_coordinate_that_does_not_move_is_drawn_as_constant():
    t = np.linspace(0.0, 1.0, 11)
    X = np.tile(np.eye(4), (11, 1, 1))
    X[:, 0, 3] = np.linspace(3.0, 2.9, 11)  # X moves
    X[:, 1, 3] = 1e-15 * np.sin(np.arange(11))  # Y: rounding noise only
    X[:, 2, 3] = 0.15
    fig = plots.tool_pose_figure(t, X, np.eye(4), title="tool-scenario-3: pose")
    ax_x, ax_y, ax_z = fig.axes[:3]
    assert np.ptp(_lines(ax_y, "end effector (constant)").get_ydata()) == 0.0
    assert np.diff(ax_y.get_ylim())[0] >= 2e-3  # a mm scale, not 1e-15
    assert any("does not move" in txt.get_text() for txt in ax_y.texts)
    assert [ln.get_label() for ln in ax_x.get_lines()][0] == "end effector" and not ax_x.texts
    assert fig.get_suptitle() == "tool-scenario-3: pose"
    assert fig.axes[3].get_title() == "(d) tool pose in V-bar"


# -- the search, the inner loop, bad input -----------------------------------------------------------------
def test_the_search_figures_show_its_path_over_the_field(search_run):
    loc, N, figs = search_run
    r, P = loc.result, loc.problem.nodes
    for name, fig in figs.items():
        _check_labelled(name, fig)
    top, side = _data_axes(figs["search_path.png"])
    for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
        visited = _lines(ax, "visited nodes")
        assert_allclose(np.c_[visited.get_xdata(), visited.get_ydata()], P[r.path][:, [a, b]])
        field = np.ma.filled(ax.images[0].get_array().astype(float), np.nan)
        assert np.nanmin(field) == N.min() and np.nanmax(field) <= N.max()  # N over the hidden axis, its minimum
        star = [ln for ln in ax.get_lines() if ln.get_label().startswith("global minimum")][0]
        assert_allclose(star.get_xdata(), P[N == N.min(), a])
    per_step, energy = _data_axes(figs["search_iterations.png"])
    assert_array_equal(_lines(per_step, "N at the node reached").get_ydata(), r.pictures)
    assert_allclose(_lines(energy, "budget left E_bound (W s)").get_ydata(), r.energy_remaining)
    assert f"E_T = {loc.problem.config.E_T:g} W s (eqs. 4.7-4.10)" in [ln.get_label() for ln in energy.get_lines()]


def test_inner_loop_and_bad_input():
    t = np.linspace(0.0, 0.2, 21)
    q = np.tile(np.linspace(0.0, 0.1, 21)[:, None], (1, 12))
    fig = plots.inner_loop_step_figure(t, q, q * 0.9, tau=0.01, title="inner-loop-step")
    _check_labelled("joints.png", fig)
    assert_allclose(_lines(fig.axes[1], "q1").get_ydata(), np.rad2deg(q[:, 6]))
    with pytest.raises(VsdrakeError, match=r"\(samples, 12\)"):
        plots.inner_loop_step_figure(t, q[:, :6], q[:, :6], tau=0.01)
    with pytest.raises(VsdrakeError, match="3 columns per point"):
        plots.image_plane_figure(np.zeros((3, 4)), np.zeros((3, 4)), image_size=(1920, 1080))
    with pytest.raises(VsdrakeError, match="one label per point"):
        plots.image_plane_figure(np.zeros((3, 6)), np.zeros((3, 6)), image_size=(1920, 1080), names=["R1"])
    with pytest.raises(VsdrakeError, match=r"joint_limits must be \(6, 2\)"):
        plots.joint_angles_figure(t, q[:, :6], np.zeros(6), JOINT_LIMITS[:5])
    fig = plots.joint_velocities_figure(t, q[:, :6], np.ones(6), enforced=True, limits_name="irb4600")
    assert any("irb4600 limits, enforced" in ln.get_label() for ln in fig.axes[1].get_lines())
    with pytest.raises(VsdrakeError, match="path must be a non-empty list of node indices"):
        plots.search_map_figure(np.zeros((2, 3)), [1, 2], [5], resolution=0.05)
