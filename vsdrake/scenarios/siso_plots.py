"""Plots of a chapter-5 SISO family (Figs. 5.16-5.21): the responses per method and zeta, and the switch.

Pure functions of the family's responses, in the shared style of :mod:`vsdrake.scenarios.plots`.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np

from vsdrake.scenarios.plots import styled
from vsdrake.scenarios.siso_response import SisoResponse

__all__ = ["plot_family", "plot_switch"]


def _method_title(m: str) -> str:
    return {
        "ml": "(a) model linearisation, feedback only",
        "fl": "(b) feedback linearisation",
        "ml_ff": "(c) model linearisation, feedback + feedforward",
        "fl_ff": "feedback linearisation + feedforward",
    }[m]


@styled
def plot_family(config, responses: list[SisoResponse], *, what: str = "y", t_max: float | None = None):
    """One panel per method, one curve per zeta (like Figs. 5.16-5.21). Returns a matplotlib Figure."""
    from matplotlib.figure import Figure

    methods = list(dict.fromkeys(r.method for r in responses))
    fig = Figure(figsize=(8, 2.6 * len(methods)), layout="constrained")
    axes = fig.subplots(len(methods), 1, squeeze=False)[:, 0]
    for ax, m in zip(axes, methods):
        for r in (r for r in responses if r.method == m):
            if what == "X":
                y = r.signals["camera_and_tool.p_VI"][:, 0]
                target = config.L_VT - config.L_t * math.cos(math.radians(config.q_T_target_deg))
            else:
                y, target = r.y, r.y_final
            label = f"ζ = {r.zeta:g}" + (" (diverged)" if r.terminated else "")
            ax.plot(r.t, y, label=label)
        ax.axhline(target, color="k", ls="--", lw=0.8, label="target")
        ax.set_title(_method_title(m))
        ax.set_ylabel("X~_I1^V (m)" if what == "X" else config.output_name)
        if t_max:
            ax.set_xlim(0, t_max)
        ax.set_xlabel("t (s)")
        ax.legend(ncol=3)
    fig.suptitle(textwrap.fill(f"{config.name}: {config.description}", 100))
    return fig


@styled
def plot_switch(config, r: SisoResponse, *, t_max: float | None = None):
    """Measured and estimated features, the switch output and the active source (tool case 2)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    meas = r.signals["camera_and_tool.image_features"].copy()
    meas[r.signals["camera_and_tool.view_margin"] < 0] = np.nan  # not measurable out of view
    ax1.plot(r.t, meas, label="measured p^ (in view)")
    ax1.plot(r.t, r.signals["estimator.estimated_features"], "--", label="estimated p~ = H(q_T)")
    ax1.plot(r.t, r.signals["feedback.image_features"], "k", lw=1, label="switch output (fed back)")
    for e in r.switch_events:
        ax1.axvline(e[0], color="r", lw=0.6, ls=":")
    ax1.set_ylabel("v_I1 (mm)")
    ax1.set_title("features: measured, estimated and fed back (red: switch events)")
    ax1.legend()
    ax2.plot(r.t, r.signals["switch.active_source"], label="active source (1 measured, 0 estimated)")
    ax2.plot(r.t, np.rad2deg(r.signals["camera_and_tool.view_margin"]) / 10, label="view margin / 10 (deg)")
    ax2.axhline(0.0, color="k", lw=0.6)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("source (-), margin / 10 (deg)")
    ax2.set_title("the switch's source and how far I1 is inside the view")
    ax2.legend()
    if t_max:
        ax2.set_xlim(0, t_max)
    fig.suptitle(f"{config.name}, {r.method}, ζ = {r.zeta:g}: bumpless switch (section 5.5)")
    return fig
