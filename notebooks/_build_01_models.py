"""Write notebooks/01_models.ipynb (without outputs).

The notebook source lives here so that it can be reviewed as plain Python: each
code cell is a raw string, exactly as it appears in the notebook.
Regenerate with ``.venv/bin/python notebooks/_build_01_models.py``.
"""

from pathlib import Path

from _nbbuild import code, md, write_notebook

NOTEBOOK = Path(__file__).resolve().with_name("01_models.ipynb")

CELLS = [
    md(
        """
        # Models: FK/IK branches, singularities and the camera maps

        This notebook exercises the model layer of vsdrake on the reference two-robot cell
        (`models/scene.yaml`): an ABB IRB 4600 carrying a ZED 2 stereo camera watches a
        second IRB 4600 holding a screwdriver.

        1. the cell in Meshcat at its nominal poses;
        2. forward kinematics against the dissertation's numbers (Table 7.2, section 5.1);
        3. all eight analytic IK branches of one pose, animated on the tool robot;
        4. the Table 3.2 rules at the wrist singularity q5 = 0;
        5. the camera maps Ψ (camera on robot) and H (camera and tool): stereo images and
           Jacobian singular values;
        6. what 0.5 px of feature noise does to the inverse maps φ and ħ.

        Where vsdrake deviates from the dissertation (IK with `atan2`, one stereo sign
        convention, Kabsch instead of a pseudo-inverse, the rank-5 tool model, ...), the
        reason and its test are in [docs/errata.md](../docs/errata.md).
        """
    ),
    code(
        r"""
        import dataclasses
        import os

        import matplotlib.pyplot as plt
        import numpy as np
        from IPython.display import Markdown, display
        from pydrake.geometry import StartMeshcat

        from vsdrake.diagrams.scene import build_scene, record_scene_animation, set_scene_positions
        from vsdrake.kinematics import BRANCH_NAMES, all_ik_solutions, forward_kinematics, ik_branches, inverse_kinematics
        from vsdrake.maps import ToolModel, VisualModel, camera_pose, h_jacobian, h_map, hbar, phi, psi, psi_jacobian
        from vsdrake.maps import tool_points_in_camera
        from vsdrake.models.scene import load_scene

        # The CI smoke test sets VSDRAKE_SMOKE=1: shorter animations, fewer samples.
        running_as_notebook = os.environ.get("VSDRAKE_SMOKE") != "1"

        SCENE = load_scene()
        Q_V = SCENE.q_V_nominal()  # q-bar_V: camera robot at the nominal camera pose
        Q_T = SCENE.q_T_target()  # tool robot with the screwdriver tip on the bolt
        VISUAL_MODEL = VisualModel.from_scene(SCENE)  # Psi: q_V -> features of R1..R3
        TOOL_MODEL = ToolModel.from_scene(SCENE)  # H: q_T -> features of I1, I2, I3 (the constellation)
        np.set_printoptions(precision=4, suppress=True)
        """
    ),
    code(
        r"""
        meshcat = StartMeshcat()
        """
    ),
    md(
        """
        ## 1. The cell in Meshcat

        Both robots at their nominal poses: the camera robot at q̄_V (camera 1.9 m from the
        bolt, looking at it), the tool robot at the bolt. Red spheres are the reference
        markers R1..R3 on the floor, green ones the tool markers I1, I2.
        """
    ),
    code(
        r'''
        def show_cell():
            """Build the scene diagram with Meshcat, set the nominal poses and publish."""
            diagram = build_scene(SCENE, meshcat)
            context = diagram.CreateDefaultContext()
            set_scene_positions(diagram, context, q_V=Q_V, q_T=Q_T)
            diagram.ForcedPublish(context)
            print("q_V nominal (deg):", np.rad2deg(Q_V))
            print("q_T target  (deg):", np.rad2deg(Q_T))
            return diagram, context


        diagram, context = show_cell()
        '''
    ),
    md("Meshcat inline (the live server: section 3's animation replays here too):"),
    code(
        r"""
        import vsdrake

        vsdrake.show(meshcat)
        """
    ),
    md(
        """
        ## 2. Forward kinematics

        The D-H model of Table 3.1 with the Table A.1 lengths. ABB's home pose q = 0 puts the
        `ee` frame at [1.27, 0, 1.57] m (Table 7.2); section 5.1's reference joints
        q_R = [30, 60, −45, 15, 45, 90]° give d = [1.7157, 1.0191, 0.7518] m.
        """
    ),
    code(
        r'''
        def check_forward_kinematics():
            """Print FK of the two poses the dissertation gives numbers for."""
            for label, q_deg, expected in (
                ("q = 0 (Table 7.2)", np.zeros(6), [1.27, 0.0, 1.57]),
                ("q_R (section 5.1)", [30, 60, -45, 15, 45, 90], [1.7157, 1.0191, 0.7518]),
            ):
                X = forward_kinematics(np.deg2rad(q_deg))
                err = np.abs(X[:3, 3] - expected).max()
                print(f"{label}: d = {X[:3, 3]} m (dissertation {expected}, max diff {err:.1e} m)")
            print("R at q = 0:\n", forward_kinematics(np.zeros(6))[:3, :3])


        check_forward_kinematics()
        '''
    ),
    md(
        """
        ## 3. All eight IK branches of one pose

        `ik_branches` solves 4 arm (shoulder right/left × elbow above/below) × 2 wrist
        (q5 > 0 / q5 < 0) configurations in closed form; a branch that is out of reach or
        violates the Table A.2 limits is NaN. The pose is the tool robot's target (tip on
        the bolt, tool vertical); the four "left" branches would need q2 below its −90° limit.
        """
    ),
    code(
        r'''
        def ik_branch_table(X_TE):
            """Display the eight IK branches of X_TE (deg) and return them (rad; NaN rows are invalid)."""
            branches = ik_branches(X_TE)
            q = np.rad2deg(branches)
            rows = ["| # | branch | q1 | q2 | q3 | q4 | q5 | q6 |", "|---|---|" + "---:|" * 6]
            for k, (name, q_k) in enumerate(zip(BRANCH_NAMES, q)):
                rows.append(f"| {k} | {name} | " + " | ".join("NaN" if np.isnan(v) else f"{v:.2f}" for v in q_k) + " |")
            display(Markdown("Joint angles in degrees:\n\n" + "\n".join(rows)))
            valid = all_ik_solutions(X_TE)
            print(f"all_ik_solutions: {len(valid)} distinct valid branches; FK of each reproduces the pose to "
                  f"{np.abs(forward_kinematics(valid) - X_TE).max():.1e}")
            return branches


        branches = ik_branch_table(forward_kinematics(Q_T))
        '''
    ),
    md(
        """
        The tool robot cycles through the valid branches (camera robot fixed at q̄_V); each
        branch is held for a moment with the tool on the bolt, and the moves between branches
        are minimum-jerk joint interpolations. The recording replays from Meshcat's
        *Animations* menu.
        """
    ),
    code(
        r'''
        def animate_ik_branches(branches, *, hold=1.0, move=1.5, fps=30.0):
            """Record the tool robot holding each valid IK branch in turn, then returning to the first."""
            valid = np.flatnonzero(np.isfinite(branches).all(axis=1))
            n_hold, n_move = max(1, round(hold * fps)), max(2, round(move * fps))
            blend = np.linspace(0.0, 1.0, n_move, endpoint=False)[:, None]
            blend = blend**3 * (10 - 15 * blend + 6 * blend**2)  # zero velocity and acceleration at the ends
            frames = []
            for k, k_next in zip(valid, np.roll(valid, -1)):
                print(f"t = {len(frames) / fps:4.1f} s: branch {k} {BRANCH_NAMES[k]}")
                q_a, q_b = branches[k], branches[k_next]
                frames += [q_a] * n_hold + list(q_a + blend * (q_b - q_a))
            frames.append(branches[valid[0]])
            q_T = np.array(frames)
            times = np.arange(len(q_T)) / fps
            record_scene_animation(diagram, meshcat, times, np.tile(Q_V, (len(q_T), 1)), q_T, context=context)


        if running_as_notebook:
            animate_ik_branches(branches)
        else:
            animate_ik_branches(branches, hold=0.2, move=0.3, fps=10.0)
        '''
    ),
    md(
        """
        ## 4. Singularities: the Table 3.2 rules

        At q5 = 0 joints 4 and 6 are parallel: a pose fixes only q4 + q6. Table 3.2 resolves
        this in two ways:

        * **estimation** (a previous estimate `q_prev` exists, eqs. 3.79–3.80): keep
          q4 = q4_prev, and otherwise choose the branch nearest `q_prev`;
        * **target generation** (no `q_prev`, eqs. 3.77–3.78): q4 = 0, q6 = δ, and the
          right-above q5 > 0 branch.

        Below, a joint path crosses q5 = 0; its poses are fed one by one to
        `inverse_kinematics(X, q_prev=...)`. The estimate follows the path through the
        singularity (at the singular sample q4 stays put and q6 takes up the difference);
        without `q_prev` every pose after the crossing flips to the q5 > 0 wrist and q4, q6
        jump by 180°.
        """
    ),
    code(
        r'''
        def wrist_singularity_demo(n_samples):
            """Estimate a joint path through q5 = 0 from its poses and plot q4, q5, q6."""
            s = np.linspace(0.0, 1.0, n_samples)[:, None]
            q_a, q_b = np.deg2rad([0, 50, -10, 20, 30, 60]), np.deg2rad([10, 60, 0, 60, -30, 100])
            q_true = q_a + s * (q_b - q_a)
            q_true[n_samples // 2, 4] = 0.0  # the middle sample is exactly singular
            q_est, q_prev = [], q_true[0]
            for X in forward_kinematics(q_true):
                q_prev = inverse_kinematics(X, q_prev=q_prev)
                q_est.append(q_prev)
            q_est = np.array(q_est)
            q_no_prev = np.array([inverse_kinematics(X) for X in forward_kinematics(q_true)])
            fig, axes = plt.subplots(1, 3, figsize=(13, 3.4), sharex=True)
            for ax, j in zip(axes, (3, 4, 5)):
                ax.plot(s, np.rad2deg(q_true[:, j]), "k-", lw=4, alpha=0.25, label="true")
                ax.plot(s, np.rad2deg(q_est[:, j]), "C0.-", label="estimated with q_prev")
                ax.plot(s, np.rad2deg(q_no_prev[:, j]), "C3x", ms=5, label="no q_prev (target rule)")
                ax.axvline(0.5, color="gray", ls=":")
                ax.set(title=f"q{j + 1}", xlabel="path parameter s (q5 = 0 at s = 0.5)", ylabel="deg")
            axes[0].legend(fontsize=8)
            fig.tight_layout()
            plt.show()
            regular = np.arange(n_samples) != n_samples // 2
            print(f"max |q_est - q_true| off the singular sample: "
                  f"{np.rad2deg(np.abs(q_est - q_true)[regular]).max():.1e} deg")
            k = n_samples // 2
            print(f"at q5 = 0: q4 + q6 true {np.rad2deg(q_true[k, 3] + q_true[k, 5]):.3f} deg, "
                  f"estimated {np.rad2deg(q_est[k, 3] + q_est[k, 5]):.3f} deg (only the sum is observable)")


        wrist_singularity_demo(41 if running_as_notebook else 21)
        '''
    ),
    code(
        r'''
        def target_rule_at_singularity():
            """Target generation at a singular pose: q4 = 0 and q6 = q4 + q6 of the pose."""
            q_singular = np.deg2rad([0, 50, -10, 40, 0, 80])
            q_target = inverse_kinematics(forward_kinematics(q_singular))
            print("joints that made the pose (deg):", np.rad2deg(q_singular))
            print("target joints, no q_prev (deg):", np.rad2deg(q_target))
            print("same pose:", np.allclose(forward_kinematics(q_target), forward_kinematics(q_singular)))


        target_rule_at_singularity()
        '''
    ),
    md(
        """
        ## 5. Camera maps Ψ and H

        Ψ(q_V) stacks the stereo features [u_l, u_r, v] of the reference markers R1..R3 seen
        from the camera robot (9 values); H(q_T) stacks those of the tool markers I1, I2 seen
        from the static camera at q̄_V (6 values). Pixel origin top left, so v grows
        downwards; the left lens is at x = −b/2, so u_l − u_r > 0.
        """
    ),
    code(
        r'''
        def plot_stereo_images():
            """Left and right images of the reference scene: R1..R3 from Psi, I1, I2 from H."""
            camera = VISUAL_MODEL.camera
            p_R = psi(Q_V, VISUAL_MODEL).reshape(-1, 3)
            p_I = h_map(Q_T, TOOL_MODEL).reshape(-1, 3)
            fig, axes = plt.subplots(1, 2, figsize=(13, 3.9))
            for ax, column, title in zip(axes, (0, 1), ("left image", "right image")):
                for points, color, prefix in ((p_R, "red", "R"), (p_I, "green", "I")):
                    ax.scatter(points[:, column], points[:, 2], c=color, s=30)
                    for k, p in enumerate(points):
                        ax.annotate(f"{prefix}{k + 1}", (p[column], p[2]), xytext=(5, -9 if prefix == "I" and k else 4),
                                    textcoords="offset points", color=color)
                ax.set(xlim=(0, camera.width), ylim=(camera.height, 0), aspect="equal", title=title,
                       xlabel="u (px)", ylabel="v (px)")
            fig.tight_layout()
            plt.show()
            print("disparities u_l - u_r (px): R", p_R[:, 0] - p_R[:, 1], " I", p_I[:, 0] - p_I[:, 1])


        plot_stereo_images()
        '''
    ),
    md(
        """
        The Jacobians' singular values say how well the features determine the joints.
        J_Ψ (9×6) has full rank. With the dissertation's tool layout (section 6.1) J_H (6×6) has
        one zero singular value: both tool markers lie on the tool axis, which is joint 6's axis,
        so turning joint 6 moves no marker (errata M2; `hbar` keeps q6 from its prior). The
        reference scene's "constellation" layout (three off-axis markers, errata V11) makes J_H
        9×6 with rank 6.
        """
    ),
    code(
        r'''
        def plot_jacobian_singular_values():
            """Bar chart of the singular values of J_Psi, J_H and J_H with the third marker."""
            scene_diss = dataclasses.replace(SCENE, tool=SCENE.tool.with_layout("dissertation"))
            jacobians = {
                "J_Psi (9x6)": psi_jacobian(Q_V, VISUAL_MODEL),
                "J_H, dissertation I1 I2 (6x6)": h_jacobian(Q_T, ToolModel.from_scene(scene_diss)),
                "J_H, constellation I1 I2 I3 (9x6)": h_jacobian(Q_T, TOOL_MODEL),
            }
            fig, ax = plt.subplots(figsize=(8, 3.6))
            floor = 0.1  # a zero singular value is drawn as a stub at the bottom of the log axis
            for i, (name, J) in enumerate(jacobians.items()):
                sv = np.linalg.svd(J, compute_uv=False)
                rank = np.linalg.matrix_rank(J, tol=1e-9 * sv[0])
                x = np.arange(1, 7) + 0.27 * (i - 1)
                ax.bar(x, np.maximum(sv, floor * 1.5), width=0.27, label=f"{name}: rank {rank}")
                for xk, v in zip(x, sv):
                    if v < 1e-6 * sv[0]:
                        ax.annotate("0", (xk, floor * 1.6), ha="center", va="bottom")
                print(f"{name:22s} shape {J.shape}, rank {rank}, singular values {sv}")
            ax.set(yscale="log", ylim=(floor, 1e4), xlabel="singular value index",
                   ylabel="px / rad", title="Jacobian singular values at the nominal poses")
            ax.legend(fontsize=8)
            fig.tight_layout()
            plt.show()


        plot_jacobian_singular_values()
        '''
    ),
    md(
        """
        ## 6. Feature noise → pose error

        Monte-Carlo through the inverse maps: add 0.5 px i.i.d. noise to the exact features,
        estimate q_V with φ (triangulate, Kabsch, IK, Levenberg-Marquardt) and q_T with ħ,
        and measure the camera position error and the tool-axis direction error.
        """
    ),
    code(
        r'''
        def noise_to_pose_error(n_draws, sigma_px=0.5, seed=0):
            """Histograms of camera position (mm) and tool-axis (deg) errors under pixel noise."""
            rng = np.random.default_rng(seed)
            f_R, f_I = psi(Q_V, VISUAL_MODEL), h_map(Q_T, TOOL_MODEL)
            q_V = [phi(f_R + sigma_px * rng.standard_normal(f_R.shape), VISUAL_MODEL, q_prev=Q_V) for _ in range(n_draws)]
            q_T = [hbar(f_I + sigma_px * rng.standard_normal(f_I.shape), TOOL_MODEL, q_prior=Q_T) for _ in range(n_draws)]
            p_C_true, a_true = camera_pose(Q_V, VISUAL_MODEL)[:3, 3], forward_kinematics(Q_T)[:3, 2]
            camera_mm = 1e3 * np.linalg.norm(camera_pose(np.array(q_V), VISUAL_MODEL)[:, :3, 3] - p_C_true, axis=1)
            axis_deg = np.rad2deg(np.arccos(np.clip(forward_kinematics(np.array(q_T))[:, :3, 2] @ a_true, -1, 1)))
            fig, axes = plt.subplots(1, 2, figsize=(11, 3.3))
            for ax, errors, color, label in ((axes[0], camera_mm, "C3", "camera position error (mm)"),
                                             (axes[1], axis_deg, "C2", "tool-axis error (deg)")):
                ax.hist(errors, bins=30, color=color, alpha=0.8)
                ax.set(xlabel=label, ylabel="draws",
                       title=f"median {np.median(errors):.1f}, RMS {np.sqrt(np.mean(errors**2)):.1f} ({n_draws} draws)")
            fig.tight_layout()
            plt.show()
            p_CI = tool_points_in_camera(Q_T, TOOL_MODEL)
            sigma_Z = p_CI[:, 2].mean() ** 2 * np.sqrt(2) * sigma_px / (TOOL_MODEL.camera.f_u * TOOL_MODEL.camera.baseline)
            print(f"I2 is {1e3 * (p_CI[1, 2] - p_CI[0, 2]):.0f} mm deeper than I1; stereo depth noise per marker "
                  f"sigma_Z = Z^2 sigma_d / (f_u b) = {1e3 * sigma_Z:.0f} mm")
            print(f"{sigma_px} px: camera position {np.median(camera_mm):.1f} mm median; tool axis "
                  f"{np.median(axis_deg):.1f} deg median, but {np.mean(axis_deg > 20):.0%} of draws are > 20 deg off.")


        noise_to_pose_error(300 if running_as_notebook else 40)
        '''
    ),
    md(
        """
        **Takeaway:** the three reference markers, spread over half a metre, locate the camera to
        about a centimetre; the two tool markers do not fix the tool axis. Most draws are within a
        few degrees, but a sizeable fraction land tens of degrees or ~90° off, because the depth
        difference between I1 and I2 is of the order of the stereo depth noise: the axis can tilt
        towards or away from the camera with little change in the image. Image averaging
        (section 2.3) or a wider marker layout is needed (errata M3).
        """
    ),
]


if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
