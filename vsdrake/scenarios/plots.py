"""The plot set of a run (issue 15): pure functions of a run's series, one shared style.

Every ``*_figure`` function takes arrays (and the few model numbers it needs: the image size, the joint
ranges, the speed limits, eq. (6.34)'s constants) and returns a :class:`matplotlib.figure.Figure` built
under :data:`STYLE` (no pyplot state: a notebook's figures are untouched); the runs save them with
:func:`~vsdrake.scenarios.output.save_figures`. Every axis is labelled with its unit, every figure titled,
every curve in a legend, and tick labels never use an offset ("+1.14e3"): what the axis shows is the value.

What each shows, against the toolboxes researchers compare with (Corke's ``IBVS.plot_p``, ``plot_vel``,
``plot_error``, ``plot_jcond``; ViSP's ``vpPlot``):

- :func:`image_plane_figure`: every marker's (u, v) path in the left and the right image, start (circle),
  target (star) and the image border (``plot_p``; eqs. 3.21-3.25's [u_l, u_r, v]);
- :func:`feature_error_figure`: the feature error's norm and largest coordinate on a log scale, with the
  0.5 px band of section 7.2 and the time the run enters it for good (``plot_error``);
- :func:`pose_error_figure`: position (mm, the 1 mm band) and orientation (deg) error of the tool or camera;
- :func:`joint_angles_figure` / :func:`joint_velocities_figure`: the moving robot's joints against their
  Table A.2 ranges and the axis speed limits (``plot_vel`` is the camera velocity; here the joints are the
  commanded quantity);
- :func:`jacobian_figure`: sigma_min / sigma_1 of the feature Jacobian (1 / its condition number, ``plot_jcond``),
  the measure eq. (6.34)'s damping follows, lambda, and the bumpless switch's source (section 6.1.3) or the
  markers in view;
- :func:`tool_pose_figure`: Fig. 7.1's end-effector response (a coordinate that does not move is shown as
  constant, not its rounding noise); :func:`feature_coordinates_figure`: Figs. 7.5-7.8's features against time;
- :func:`search_map_figure` / :func:`search_iterations_figure`: chapter 4's search over the noise field (the
  visited nodes and moves, start, global minimum, result) and N and the energy per step (Algorithm 1,
  eqs. 4.7-4.10).
"""

from __future__ import annotations

import functools

import numpy as np

from vsdrake.control.metrics import time_in_band
from vsdrake.errors import InvalidArgumentError

__all__ = [
    "STYLE",
    "styled",
    "image_plane_figure",
    "feature_error_figure",
    "pose_error_figure",
    "joint_angles_figure",
    "joint_error_figure",
    "inner_loop_step_figure",
    "joint_velocities_figure",
    "jacobian_figure",
    "tool_pose_figure",
    "feature_coordinates_figure",
    "search_map_figure",
    "search_iterations_figure",
    "CONSTANT_TOLERANCE_M",
]

#: The shared matplotlib style (an ``rc_context``): no offset tick labels, a light grid, legible sizes.
STYLE = {
    "axes.formatter.useoffset": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 7,
    "legend.framealpha": 0.85,
    "figure.titlesize": 11,
    "lines.linewidth": 1.2,
    "image.cmap": "viridis",
}

#: A coordinate of the tool pose whose whole excursion is below this (m) does not move: it is drawn as constant.
CONSTANT_TOLERANCE_M = 1e-9


def styled(fn):
    """Run ``fn`` (a figure builder) under :data:`STYLE` (its axes keep the style's formatters)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import matplotlib

        with matplotlib.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _series(name, values, ndim: int, n: int | None = None) -> np.ndarray:
    a = np.asarray(values, float)
    if a.ndim != ndim or (n is not None and a.shape[0] != n):
        want = f"{ndim}-D" + ("" if n is None else f" with {n} rows (one per sample of t)")
        raise InvalidArgumentError(f"{name} must be {want}; got shape {a.shape}")
    return a


def _points(name, features, n_t: int) -> np.ndarray:
    f = _series(name, features, 2, n_t)
    if f.shape[1] % 3 or f.shape[1] == 0:
        raise InvalidArgumentError(
            f"{name} must have 3 columns per point ([u_l, u_r, v] of eqs. 3.21-3.25); got {f.shape[1]}"
        )
    return f.reshape(n_t, f.shape[1] // 3, 3)


def _moves(a, tol: float = 1e-9) -> bool:
    """``a`` (samples x ...) changes over the run by more than ``tol``."""
    change = np.abs(np.asarray(a, float) - np.asarray(a, float)[-1])
    change = change[np.isfinite(change)]  # undetected samples (NaN) do not count
    return bool(change.size and change.max() > tol)


def _positive(a):
    """``a`` with non-positive entries NaN (a log axis shows a gap, not a clipped value)."""
    a = np.asarray(a, float).copy()
    with np.errstate(invalid="ignore"):
        a[~(a > 0)] = np.nan
    return a


def _band_marker(ax, t, values, band, unit):
    """The band's line and, if the run enters it for good, the time it does (``time_in_band`` of the metrics)."""
    ax.axhline(band, color="r", ls="--", lw=0.9, label=f"{band:g} {unit} band")
    t_in = time_in_band(t, values, band)
    if t_in is not None and np.isfinite(t_in):
        ax.axvline(t_in, color="r", ls=":", lw=0.9, label=f"within the band from t = {t_in:.3g} s")
    return t_in


# -- image plane ---------------------------------------------------------------------------------------
@styled
def image_plane_figure(features, desired, *, image_size, names=None, title: str = ""):
    """Every point's path in the left (u_l, v) and right (u_r, v) image: start (circle), target (star, the final
    desired features; a moving desired path dotted), the image border ``image_size`` = (width, height) px.

    ``features`` / ``desired``: (samples, 3 n) as logged, [u_l, u_r, v] per point (eqs. 3.21-3.25); NaN
    (not detected, out of view) leaves a gap. ``names``: one label per point. The view reaches at most half an
    image beyond the border (a point far out of view leaves it).
    """
    from matplotlib.patches import Rectangle

    d0 = np.asarray(desired, float)
    f = _points("features", features, len(np.asarray(features)))
    d = _points("desired", d0, len(d0))
    n = f.shape[1]
    if d.shape[1] != n:
        raise InvalidArgumentError(f"desired has {d.shape[1]} points, features {n}")
    names = [f"P{i + 1}" for i in range(n)] if names is None else list(names)
    if len(names) != n:
        raise InvalidArgumentError(f"names must give one label per point ({n}); got {names!r}")
    w, h = (int(v) for v in image_size)
    if w <= 0 or h <= 0:
        raise InvalidArgumentError(f"image_size must be (width, height) > 0 px; got {image_size!r}")
    moving = _moves(d)
    fig = _figure((12, 4.8))
    axes = fig.subplots(1, 2)
    for ax, (lens, col) in zip(axes, (("left", 0), ("right", 1))):
        ax.add_patch(Rectangle((-0.5, -0.5), w, h, fill=False, ec="0.25", lw=1.0, label=f"image border ({w} x {h} px)"))
        for i in range(n):
            color = f"C{i}"
            u, v = f[:, i, col], f[:, i, 2]
            ax.plot(u, v, "-", color=color, label=names[i])
            seen = np.flatnonzero(np.isfinite(u) & np.isfinite(v))
            if seen.size:
                ax.plot(u[seen[0]], v[seen[0]], "o", color=color, mfc="none", ms=8, mew=1.5)
            ax.plot(d[-1, i, col], d[-1, i, 2], "*", color=color, ms=13, mec="k", mew=0.6)
            if moving:
                ax.plot(d[:, i, col], d[:, i, 2], ":", color=color, lw=0.9)
        ax.plot([], [], "o", color="0.3", mfc="none", ms=8, label="start (first detection)")
        ax.plot([], [], "*", color="0.3", ms=12, label="target s*")
        if moving:
            ax.plot([], [], ":", color="0.3", label="desired s*(t) (planned move)")
        uu = np.r_[-0.5, w - 0.5, f[:, :, col].ravel(), d[:, :, col].ravel()]
        vv = np.r_[-0.5, h - 0.5, f[:, :, 2].ravel(), d[:, :, 2].ravel()]
        # the image and the paths, but no more than half an image beyond its border (a point far out of view)
        u0, u1 = max(np.nanmin(uu), -0.5 - w / 2), min(np.nanmax(uu), w - 0.5 + w / 2)
        v0, v1 = max(np.nanmin(vv), -0.5 - h / 2), min(np.nanmax(vv), h - 0.5 + h / 2)
        pad = 0.03 * max(u1 - u0, v1 - v0)
        ax.set_xlim(u0 - pad, u1 + pad)
        ax.set_ylim(v1 + pad, v0 - pad)  # v grows downwards, as in the image
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel(f"u_{lens[0]} (px)")
        ax.set_ylabel("v (px)")
        ax.set_title(f"{lens} image (u_{lens[0]}, v)")
        ax.legend(loc="best", ncol=2)
    fig.suptitle(title or "image-plane trajectories")
    return fig


# -- errors ---------------------------------------------------------------------------------------------
@styled
def feature_error_figure(t, features, desired, *, band_px: float = 0.5, title: str = ""):
    """The feature error against the final target on a log scale: its norm over all coordinates and its largest
    coordinate (the measure of the 0.5 px band, section 7.2; ``time_to_0_5px_s``), and, when the desired features
    follow a planned move, the loop's own error against them."""
    t = _series("t", t, 1)
    f = _series("features", features, 2, len(t))
    d = _series("desired", desired, 2, len(t))
    e = f - d[-1]
    fig = _figure((9, 4.2))
    ax = fig.subplots()
    with np.errstate(invalid="ignore"):
        largest = np.abs(e).max(axis=1)
    ax.semilogy(t, _positive(np.linalg.norm(e, axis=1)), label=f"||s - s*|| (all {f.shape[1]} coordinates)")
    ax.semilogy(t, _positive(largest), label="max_i |s_i - s*_i| (the band's measure)")
    if _moves(d):
        ax.semilogy(t, _positive(np.linalg.norm(f - d, axis=1)), "--", label="||s - s*(t)|| (the loop's error)")
    _band_marker(ax, t, largest, band_px, "px")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("feature error (px)")
    ax.legend(loc="best")
    ax.set_title("against the final target s* (log scale)")
    fig.suptitle(title or "feature error")
    return fig


@styled
def pose_error_figure(t, position_m, orientation_deg: dict, *, band_mm: float = 1.0, what: str = "", title: str = ""):
    """Position error (mm, log scale, the 1 mm band of ``time_to_1mm_s``) and orientation error(s) (deg, log scale)
    of ``what`` (e.g. "tool end effector") against its target; ``orientation_deg``: {label: series}."""
    t = _series("t", t, 1)
    p_mm = _series("position_m", position_m, 1, len(t)) * 1e3
    fig = _figure((9, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.semilogy(t, _positive(p_mm), label="||p - p_target||")
    _band_marker(ax1, t, p_mm, band_mm, "mm")
    ax1.set_ylabel("position error (mm)")
    ax1.set_title(f"{what} position" if what else "position")
    ax1.legend(loc="best")
    for label, values in orientation_deg.items():
        ax2.semilogy(t, _positive(_series(label, values, 1, len(t))), label=label)
    ax2.set_ylabel("orientation error (deg)")
    ax2.set_xlabel("t (s)")
    ax2.set_title(f"{what} orientation" if what else "orientation")
    ax2.legend(loc="best")
    fig.suptitle(title or "pose error")
    return fig


# -- joints ---------------------------------------------------------------------------------------------
@styled
def joint_angles_figure(t, q, q_target, joint_limits, *, robot: str = "robot", title: str = ""):
    """Each joint (deg) against its target and its range (Table A.2, ``joint_limits`` (6, 2) rad): a limit is
    drawn where it falls in the panel, and each panel says how close the run came to one."""
    t = _series("t", t, 1)
    q = np.rad2deg(_series("q", q, 2, len(t)))
    n = q.shape[1]
    target = np.rad2deg(np.broadcast_to(np.asarray(q_target, float), (n,)))
    lim = np.rad2deg(np.asarray(joint_limits, float))
    if lim.shape != (n, 2):
        raise InvalidArgumentError(f"joint_limits must be ({n}, 2) (lower, upper) per joint; got {lim.shape}")
    fig = _figure((12, 6))
    axes = fig.subplots(2, (n + 1) // 2, sharex=True, squeeze=False).ravel()
    for j, ax in enumerate(axes[:n]):
        ax.plot(t, q[:, j], color=f"C{j}", label=f"q{j + 1}")
        ax.axhline(target[j], color="k", ls="--", lw=0.8, label="target")
        lo, hi = np.nanmin(np.r_[q[:, j], target[j]]), np.nanmax(np.r_[q[:, j], target[j]])
        pad = max(0.08 * (hi - lo), 0.25)
        y0, y1 = lo - pad, hi + pad
        drawn = False
        for bound in lim[j]:
            if y0 - pad <= bound <= y1 + pad:  # a limit near the motion: in the panel (one far away is named only)
                ax.axhline(bound, color="r", lw=1.2, label=None if drawn else "joint limit (Table A.2)")
                y0, y1, drawn = min(y0, bound - pad), max(y1, bound + pad), True
        ax.set_ylim(y0, y1)
        margin = float(np.nanmin(np.minimum(q[:, j] - lim[j, 0], lim[j, 1] - q[:, j])))
        ax.set_title(
            f"q{j + 1}: range [{lim[j, 0]:g}, {lim[j, 1]:g}] deg, closest {margin:.3g} deg",
            color="r" if margin < 0 else "k",
        )
        ax.set_ylabel("angle (deg)")
        ax.legend(loc="upper right")
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[-((n + 1) // 2) :]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title or f"{robot} joint angles")
    return fig


@styled
def joint_error_figure(t, q, q_target, *, zoom_deg: float = 0.5, robot: str = "robot", title: str = ""):
    """q - q_target (deg) of every joint, in full and zoomed to +-``zoom_deg`` (how the run settles)."""
    t = _series("t", t, 1)
    q = _series("q", q, 2, len(t))
    e = np.rad2deg(q - np.asarray(q_target, float))
    fig = _figure((9, 6))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for j in range(e.shape[1]):
        ax1.plot(t, e[:, j], color=f"C{j}", label=f"q{j + 1}")
        ax2.plot(t, e[:, j], color=f"C{j}", label=f"q{j + 1}")
    ax1.set_ylabel("q - q_target (deg)")
    ax1.set_title(f"{robot} joint error")
    ax1.legend(loc="best", ncol=6)
    ax2.set_ylim(-zoom_deg, zoom_deg)
    ax2.set_ylabel("q - q_target (deg)")
    ax2.set_xlabel("t (s)")
    ax2.set_title(f"zoomed to +-{zoom_deg:g} deg")
    fig.suptitle(title or f"{robot} joint error")
    return fig


@styled
def inner_loop_step_figure(t, q, q_reference, *, tau: float, title: str = ""):
    """Section 5.1's step: both robots' joints (deg; ``q`` (samples, 12), camera robot first) against the
    T_inner step response of eq. (5.8) (dashed, ``q_reference``)."""
    t = _series("t", t, 1)
    q = np.rad2deg(_series("q", q, 2, len(t)))
    ref = np.rad2deg(_series("q_reference", q_reference, 2, len(t)))
    if q.shape[1] != 12 or ref.shape != q.shape:
        raise InvalidArgumentError(f"q and q_reference must be (samples, 12): both robots; got {q.shape}, {ref.shape}")
    fig = _figure((9, 6.5))
    axes = fig.subplots(2, 1, sharex=True)
    for k, (ax, robot) in enumerate(zip(axes, ("camera robot", "tool robot"))):
        for j in range(6):
            ax.plot(t, q[:, 6 * k + j], color=f"C{j}", label=f"q{j + 1}")
            ax.plot(t, ref[:, 6 * k + j], "--", color=f"C{j}", lw=0.8)
        ax.plot([], [], "--", color="0.3", lw=0.8, label=f"T_inner step (tau = {tau:g} s)")
        ax.set_ylabel("joint angle (deg)")
        ax.set_title(f"{robot}: MultibodyPlant (solid) and T_inner of eq. 5.8 (dashed)")
        ax.legend(ncol=4, loc="best")
    axes[1].set_xlabel("t (s)")
    fig.suptitle(title or "inner-loop step response (section 5.1)")
    return fig


@styled
def joint_velocities_figure(
    t, q_dot, speed_limit, *, enforced: bool, limits_name: str = "", robot: str = "robot", title: str = ""
):
    """Joint velocities (deg/s) and |q_dot_j| as a fraction of each axis' speed limit (``speed_limit`` rad/s):
    enforced by the drives when the run has ``limits``, else the IRB 4600's axis speeds for reference."""
    t = _series("t", t, 1)
    qd = np.rad2deg(_series("q_dot", q_dot, 2, len(t)))
    n = qd.shape[1]
    limit = np.rad2deg(np.broadcast_to(np.asarray(speed_limit, float), (n,)))
    if not np.all(limit > 0):
        raise InvalidArgumentError(f"speed_limit must be > 0 per joint (rad/s); got {speed_limit!r}")
    fig = _figure((9, 6.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for j in range(n):
        ax1.plot(t, qd[:, j], color=f"C{j}", label=f"q{j + 1}")
        ax2.plot(t, np.abs(qd[:, j]) / limit[j], color=f"C{j}", label=f"q{j + 1} (limit {limit[j]:g} deg/s)")
    ax1.set_ylabel("joint velocity (deg/s)")
    ax1.set_title(f"{robot} joint velocities")
    ax1.legend(loc="best", ncol=3)
    how = f"{limits_name} limits, enforced by the drives" if enforced else "IRB 4600 axis speeds, not enforced (ideal)"
    ax2.axhline(1.0, color="r", lw=1.2, label=f"speed limit ({how})")
    ax2.set_ylabel("|q_dot| / speed limit (-)")
    ax2.set_xlabel("t (s)")
    ax2.set_ylim(bottom=0)
    ax2.set_title(f"against the axis speed limits (peak {np.nanmax(np.abs(qd) / limit):.3g} of the limit)")
    ax2.legend(loc="best", ncol=2)
    fig.suptitle(title or f"{robot} joint velocities")
    return fig


# -- the Jacobian, the damping and the switch -------------------------------------------------------------
@styled
def jacobian_figure(
    t,
    sigma_min,
    damping,
    *,
    lambda_max: float,
    delta: float,
    sigma_th: float,
    measure=None,
    dls_measure: str = "features",
    active_source=None,
    markers_valid=None,
    title: str = "",
):
    """The feature Jacobian's sigma_min / sigma_1 (= 1 / cond(J)) and the measure eq. (6.34) damps on (with its
    sigma_th and sigma_th + delta), the damping lambda (lambda_max, eq. 6.35), and the switch's active source
    (tool runs, section 6.1.3: 1 measured, 0 estimated) or the markers detected (visual runs)."""
    t = _series("t", t, 1)
    s = _series("sigma_min", sigma_min, 1, len(t))
    lam = _series("damping", damping, 1, len(t))
    panels = 3 if active_source is not None or markers_valid is not None else 2
    fig = _figure((9, 2.4 * panels + 0.6))
    axes = fig.subplots(panels, 1, sharex=True)
    ax = axes[0]
    ax.semilogy(t, _positive(s), label="sigma_min / sigma_1 of J (1 / cond J)")
    if measure is not None and dls_measure != "features":
        ax.semilogy(
            t, _positive(_series("measure", measure, 1, len(t))), "--", label=f"{dls_measure} measure (damped on)"
        )
    ax.axhspan(sigma_th, sigma_th + delta, color="r", alpha=0.12, label="lambda ramps (eq. 6.34)")
    ax.axhline(sigma_th, color="r", lw=0.8, label=f"sigma_th = {sigma_th:g}: lambda = lambda_max below")
    ax.set_ylabel("normalised singular value (-)")
    ax.set_title(f"Jacobian conditioning (eq. 6.34 damps on the {dls_measure} measure)")
    ax.legend(loc="best")
    ax = axes[1]
    ax.plot(t, lam, label="lambda")
    ax.axhline(lambda_max, color="r", ls="--", lw=0.8, label=f"lambda_max = {lambda_max:g} (eq. 6.35)")
    ax.set_ylabel("DLS damping lambda (-)")
    ax.set_ylim(-0.05 * max(lambda_max, np.nanmax(lam), 1e-12), 1.1 * max(lambda_max, np.nanmax(lam), 1e-12))
    ax.set_title("damped least squares (eq. 6.33)")
    ax.legend(loc="best")
    if active_source is not None:
        ax = axes[2]
        a = _series("active_source", active_source, 1, len(t))
        ax.step(t, a, where="post", label="active source")
        ax.set_yticks([0, 1], ["estimated", "measured"])
        ax.set_ylim(-0.2, 1.2)
        ax.set_ylabel("fed-back features")
        ax.set_title(f"bumpless switch (section 6.1.3): {int(np.sum(np.abs(np.diff(a)) > 0.5))} switch(es)")
        ax.legend(loc="best")
    elif markers_valid is not None:
        ax = axes[2]
        v = _series("markers_valid", markers_valid, 2, len(t))
        ax.step(t, np.sum(v > 0.5, axis=1), where="post", label="markers detected")
        ax.set_ylim(-0.3, v.shape[1] + 0.3)
        ax.set_yticks(range(v.shape[1] + 1))
        ax.set_ylabel(f"markers (of {v.shape[1]})")
        ax.set_title("markers detected in both images")
        ax.legend(loc="best")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title or "Jacobian, damping and switch")
    return fig


# -- Fig. 7.1's pose response, Figs. 7.5-7.8's features --------------------------------------------------
@styled
def tool_pose_figure(t, X, X_target, *, title: str = ""):
    """Fig. 7.1: the ee position X, Y, Z (m, V-bar) against the target, and its path in 3-D with the tool axis.
    A coordinate whose excursion over the run is below :data:`CONSTANT_TOLERANCE_M` is drawn as the constant it
    is (its floating-point noise is not a response), and says so."""
    t = _series("t", t, 1)
    X = np.asarray(X, float)
    if X.shape != (len(t), 4, 4):
        raise InvalidArgumentError(f"X must be ({len(t)}, 4, 4) poses; got {X.shape}")
    X_target = np.asarray(X_target, float)
    p, p_target = X[:, :3, 3], X_target[:3, 3]
    fig = _figure((12, 8.5))
    for k, axis in enumerate("XYZ"):
        ax = fig.add_subplot(2, 2, k + 1)
        excursion = float(np.ptp(p[:, k]))
        if excursion < CONSTANT_TOLERANCE_M:
            value = float(np.mean(p[:, k]))
            ax.plot(t, np.full_like(t, value), "b-", label="end effector (constant)")
            lo, hi = min(value, p_target[k]), max(value, p_target[k])
            ax.set_ylim(lo - 1e-3, hi + 1e-3)
            ax.text(
                0.02,
                0.05,
                f"does not move: {axis} = {value:.6f} m (excursion {excursion:.1e} m, rounding)",
                transform=ax.transAxes,
                fontsize=7,
            )
        else:
            ax.plot(t, p[:, k], "b-", label="end effector")
        ax.axhline(p_target[k], color="r", ls="--", label="target")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{axis} (m, V-bar)")
        ax.set_title(f"({'abc'[k]}) {axis} of the tool ee")
        ax.legend(loc="best")
    ax = fig.add_subplot(2, 2, 4, projection="3d")
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "b-", label="ee path")
    ax.scatter(*p[0], marker="o", color="b", label="start")
    ax.scatter(*p_target, marker="*", s=120, color="r", label="target")
    step = max(1, len(t) // 15)
    a = X[::step, :3, 2] * 0.1
    ax.quiver(p[::step, 0], p[::step, 1], p[::step, 2], a[:, 0], a[:, 1], a[:, 2], color="k", label="tool axis")
    at = X_target[:3, 2] * 0.1
    ax.quiver(*p_target, *at, color="r")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_zlabel("Z (m)")
    ax.set_title("(d) tool pose in V-bar", pad=12)
    ax.legend(loc="upper left", fontsize=6)
    fig.suptitle(title or "end-effector pose response (cf. Fig. 7.1)")
    return fig


@styled
def feature_coordinates_figure(t, features, desired, *, names=None, title: str = ""):
    """Figs. 7.5-7.8: each point's u_l, u_r, v (px) against time, with the desired features (dashed)."""
    t = _series("t", t, 1)
    f = _points("features", features, len(t))
    d = _points("desired", desired, len(t))
    n = f.shape[1]
    names = [f"P{i + 1}" for i in range(n)] if names is None else list(names)
    fig = _figure((12, 2.6 * n + 0.6))
    axes = fig.subplots(n, 3, sharex=True, squeeze=False)
    for i in range(n):
        for j, coord in enumerate(("u_l", "u_r", "v")):
            ax = axes[i, j]
            ax.plot(t, f[:, i, j], "b-", label="measured s")
            ax.plot(t, d[:, i, j], "r--", label="desired s*")
            ax.set_title(f"{names[i]} {coord}")
            ax.set_ylabel(f"{coord} (px)")
            if i == 0 and j == 0:
                ax.legend(loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(title or "features against time")
    return fig


# -- chapter 4's search ----------------------------------------------------------------------------------
def _projected_minimum(nodes, values, a: int, b: int, resolution: float):
    """The lattice of ``nodes`` projected on axes (a, b): the smallest value over the third axis per cell."""
    P = np.asarray(nodes, float)
    origin = P[:, [a, b]].min(axis=0)
    idx = np.rint((P[:, [a, b]] - origin) / resolution).astype(int)
    img = np.full(idx.max(axis=0) + 1, np.inf)
    np.minimum.at(img, (idx[:, 0], idx[:, 1]), np.asarray(values, float))
    img[np.isinf(img)] = np.nan
    extent = (
        origin[0] - resolution / 2,
        origin[0] + (img.shape[0] - 0.5) * resolution,
        origin[1] - resolution / 2,
        origin[1] + (img.shape[1] - 0.5) * resolution,
    )
    return img, extent


@styled
def search_map_figure(nodes, pictures_needed, path, *, resolution: float, title: str = ""):
    """The search over the noise field: the operational space's nodes (V-bar, m) seen from above (X, Y) and from
    the side (X, Z), coloured by N (pictures needed, the fewest over the hidden axis), the visited nodes and the
    moves between them, the start (circle), the global minimum (star) and the result (cross)."""
    from matplotlib.colors import LogNorm

    P = _series("nodes", nodes, 2)
    if P.shape[1] != 3:
        raise InvalidArgumentError(f"nodes must be (n, 3) positions in V-bar; got {P.shape}")
    N = _series("pictures_needed", pictures_needed, 1, len(P))
    path = [int(k) for k in path]
    if not path or min(path) < 0 or max(path) >= len(P):
        raise InvalidArgumentError(f"path must be a non-empty list of node indices in [0, {len(P)}); got {path!r}")
    if not resolution > 0:
        raise InvalidArgumentError(f"resolution must be > 0 m (the grid spacing); got {resolution!r}")
    best = np.flatnonzero(N == N.min())
    norm = LogNorm(vmin=max(N.min(), 1), vmax=max(N.max(), N.min() + 1))
    fig = _figure((13, 5.2))
    axes = fig.subplots(1, 2)
    image = None
    for ax, (a, b, view) in zip(axes, ((0, 1, "from above"), (0, 2, "from the side"))):
        img, extent = _projected_minimum(P, N, a, b, resolution)
        image = ax.imshow(img.T, origin="lower", extent=extent, norm=norm, aspect="equal", interpolation="nearest")
        q = P[path][:, [a, b]]
        ax.plot(q[:, 0], q[:, 1], "-", color="w", lw=0.8, alpha=0.8)
        for k in range(len(q) - 1):
            if np.linalg.norm(q[k + 1] - q[k]) > 1e-12:
                ax.annotate(
                    "",
                    xy=q[k + 1],
                    xytext=q[k],
                    arrowprops=dict(arrowstyle="->", color="w", lw=0.9, shrinkA=0, shrinkB=0),
                )
        ax.plot(q[:, 0], q[:, 1], "o", ms=3.5, color="orange", mec="k", mew=0.4, ls="none", label="visited nodes")
        ax.plot(*q[0], "o", ms=11, mfc="none", mec="c", mew=2.2, label=f"start (node {path[0]})")
        ax.plot(
            P[best, a],
            P[best, b],
            "*",
            ms=18,
            color="gold",
            mec="k",
            mew=0.6,
            ls="none",
            label=f"global minimum N = {N.min():g}",
        )
        ax.plot(*q[-1], "X", ms=8, color="r", mec="k", mew=0.6, label=f"result (node {path[-1]}, N = {N[path[-1]]:g})")
        names = "XYZ"
        ax.set_xlabel(f"{names[a]}_V (m)")
        ax.set_ylabel(f"{names[b]}_V (m)")
        ax.set_title(f"{view}: fewest pictures over {names[3 - a - b]}_V")
        ax.grid(False)
        ax.legend(loc="upper right", fontsize=6)
    fig.colorbar(image, ax=list(axes), label="N, pictures needed = ceil((sigma / sigma_target)^2)")
    fig.suptitle(title or "camera search over the noise field")
    return fig


@styled
def search_iterations_figure(
    pictures,
    energy_step,
    energy_remaining,
    *,
    energy_bound: float,
    energy_threshold: float,
    global_min_pictures: int | None = None,
    guarded=None,
    title: str = "",
):
    """Per step of the search's path (0: the start): N measured at the node reached and the best so far, and the
    energy of each move with the budget left (W s), E_T below which the moves are guarded (eq. 4.9)."""
    N = _series("pictures", pictures, 1)
    k = np.arange(len(N))
    e_step = _series("energy_step", energy_step, 1, len(N))
    e_left = _series("energy_remaining", energy_remaining, 1, len(N))
    fig = _figure((9, 6.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(k, N, "o-", ms=3.5, label="N at the node reached")
    ax1.step(k, np.minimum.accumulate(N), where="post", color="k", lw=0.9, label="best so far")
    if global_min_pictures is not None:
        ax1.axhline(global_min_pictures, color="gold", ls="--", label=f"global minimum N = {global_min_pictures}")
    ax1.set_yscale("log")
    ax1.set_ylabel("pictures needed N (-)")
    ax1.set_title(f"N per step ({len(N) - 1} moves)")
    ax1.legend(loc="best")
    ax2.bar(k, e_step, color="C1", alpha=0.7, label="energy of the move (W s)")
    ax2.plot(k, e_left, "C0.-", label="budget left E_bound (W s)")
    ax2.axhline(energy_bound, color="k", ls=":", lw=0.9, label=f"initial E_bound = {energy_bound:g} W s")
    ax2.axhline(energy_threshold, color="r", ls="--", lw=0.9, label=f"E_T = {energy_threshold:g} W s (eqs. 4.7-4.10)")
    if guarded is not None:
        g = np.asarray(guarded, bool)
        if g.shape != N.shape:
            raise InvalidArgumentError(f"guarded must have one flag per step ({len(N)}); got shape {g.shape}")
        if g.any():
            ax2.plot(k[g], e_left[g], "rv", ms=5, ls="none", label="guarded move (eq. 4.9)")
    ax2.set_xlabel("step along the path (0: start)")
    ax2.set_ylabel("energy (W s)")
    ax2.set_title("energy per move and the budget left")
    ax2.legend(loc="best")
    fig.suptitle(title or "camera search per step")
    return fig
