"""Plots of the MIMO runs (cf. Figs. 7.1, 7.5-7.8), written next to their metrics."""

from __future__ import annotations

import numpy as np

from vsdrake.scenarios.mimo_metrics import tool_poses
from vsdrake.scenarios.output import save_figure

__all__ = ["plot_tool_run", "plot_visual_run"]


def plot_tool_run(out, series, dut, scenario, name: str):
    """The tool run's pose response and joint / feature errors (cf. Fig. 7.1), titled ``name``."""
    import matplotlib.pyplot as plt

    scene = dut.scene
    t = series["t"]
    X = tool_poses(series["tool_robot.state"][:, :6], scene.X_VT, dut.plant_tool_params)
    X_target = scene.X_VT @ dut.X_TTe_target
    fig = plt.figure(figsize=(11, 8))
    for k, axis in enumerate("XYZ"):
        ax = fig.add_subplot(2, 2, k + 1)
        ax.plot(t, X[:, k, 3], "b-", label="end effector")
        ax.axhline(X_target[k, 3], color="r", label="target")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{axis} (m, V-bar)")
        ax.grid(True)
        ax.legend()
    ax = fig.add_subplot(2, 2, 4, projection="3d")
    p = X[:, :3, 3]
    ax.plot(p[:, 0], p[:, 1], p[:, 2], "b-")
    ax.scatter(*p[0], marker="o", color="b")
    ax.scatter(*X_target[:3, 3], marker="*", s=120, color="r")
    step = max(1, len(t) // 15)
    a = X[::step, :3, 2] * 0.1
    ax.quiver(p[::step, 0], p[::step, 1], p[::step, 2], a[:, 0], a[:, 1], a[:, 2], color="k")
    at = X_target[:3, 2] * 0.1
    ax.quiver(*X_target[:3, 3], *at, color="r")
    ax.set_title("tool pose (Fig. 7.1 d)")
    fig.suptitle(f"{name}: end-effector pose response (cf. Fig. 7.1)")
    save_figure(out, fig, "tool_pose.png")

    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(t, np.rad2deg(series["tool_robot.state"][:, :6] - dut.q_T_target))
    axs[0].set_ylabel("q - q_target (deg)")
    axs[0].set_ylim(-2, 2)
    axs[0].grid(True)
    axs[1].plot(t, series["image_features"] - series["desired_features"])
    axs[1].set_ylabel("feature error (px)")
    axs[1].set_xlabel("t (s)")
    axs[1].set_ylim(-20, 20)
    axs[1].grid(True)
    save_figure(out, fig, "joints_and_features.png")


def plot_visual_run(out, series, name, scenario):
    """Feature trajectories of R1..R3 against their targets (cf. Figs. 7.5-7.8)."""
    import matplotlib.pyplot as plt

    t = series["t"]
    f = series["image_features"].reshape(len(t), 3, 3)
    f_des = series["desired_features"][-1].reshape(3, 3)
    fig, axs = plt.subplots(3, 3, figsize=(12, 8), sharex=True)
    for i in range(3):
        for j, coord in enumerate(("u_l", "u_r", "v")):
            ax = axs[i, j]
            ax.plot(t, f[:, i, j], "b-")
            ax.axhline(f_des[i, j], color="r")
            ax.set_title(f"R{i + 1} {coord} (px)")
            ax.grid(True)
    for ax in axs[-1]:
        ax.set_xlabel("t (s)")
    mode = "feedforward + feedback" if scenario.feedforward else "feedback only"
    fig.suptitle(f"{name} ({mode}): reference-point features (blue) and targets (red)")
    save_figure(out, fig, "features.png")
