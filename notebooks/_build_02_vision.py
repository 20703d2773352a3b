"""Write notebooks/02_vision.ipynb (without outputs).

The notebook source lives here so that it can be reviewed as plain Python: each
code cell is a raw string, exactly as it appears in the notebook.
Regenerate with ``.venv/bin/python notebooks/_build_02_vision.py``.
"""

from pathlib import Path

from _nbbuild import code, md, write_notebook

NOTEBOOK = Path(__file__).resolve().with_name("02_vision.ipynb")

CELLS = [
    md(
        """
        # Vision: the rendered stereo pair, noise, averaging, σ estimation and marker detection

        The dissertation's red "HIL" blocks (Figs. 2.4–2.8) replace the camera model with real
        images. vsdrake renders them: two Drake `RgbdSensor`s on the ZED 2's lens frames, VTK,
        headless (`vsdrake.diagrams.stereo_rig`). This notebook walks the image path:

        1. the rendered stereo pair and the markers in it;
        2. image noise (eqs. 1.1–1.2) whose σ depends on where the camera is (a `NoiseField`
           with two wells, chapter 4), at two camera positions;
        3. averaging N frames (eqs. 1.4–1.5) and N^C = ⌈(σ/σ_target)²⌉ (section 2.3);
        4. the estimated σ (Algorithm 1, Chen, Zhu & Heng 2015) against the truth;
        5. the detected markers overlaid, against the analytic model.

        Deviations from the dissertation (the half-pixel shift of Drake's VTK renders, the
        weak-texture patches of the σ estimator, the tool-marker layout, ...) are in
        [docs/errata.md](../docs/errata.md), section 8.
        """
    ),
    code(
        r'''
        import os

        import matplotlib.pyplot as plt
        import numpy as np
        from pydrake.geometry import StartMeshcat

        from vsdrake.camera import ZED2
        from vsdrake.diagrams.scene import set_scene_positions
        from vsdrake.diagrams.stereo_rig import build_stereo_rig, stereo_images
        from vsdrake.kinematics import inverse_kinematics
        from vsdrake.maps import ToolModel, VisualModel, h_map, psi
        from vsdrake.models.scene import load_scene, look_at
        from vsdrake.vision import (REFERENCE_MARKERS, TOOL_MARKERS, NoiseField, add_image_noise, average_images,
                                    detect_stereo_features, estimate_noise_sigma, pictures_needed)

        # The CI smoke test sets VSDRAKE_SMOKE=1: fewer samples.
        running_as_notebook = os.environ.get("VSDRAKE_SMOKE") != "1"

        SCENE = load_scene()
        Q_V, Q_T = SCENE.q_V_nominal(), SCENE.q_T_target()
        # R1..R3 red; the tool markers green: I1..I3 of the reference scene's "constellation" layout
        MARKERS = REFERENCE_MARKERS + TOOL_MARKERS[: len(SCENE.tool.p_TeI)]


        def model_features(q_V=Q_V, q_T=Q_T, camera=ZED2):
            """The analytic [u_l, u_r, v] of R1..R3 and the tool markers (Psi and H)."""
            return np.vstack([psi(q_V, VisualModel.from_scene(SCENE, camera=camera)).reshape(-1, 3),
                              h_map(q_T, ToolModel.from_scene(SCENE, q_V=q_V, camera=camera)).reshape(-1, 3)])
        '''
    ),
    code(
        r"""
        meshcat = StartMeshcat()
        """
    ),
    md(
        """
        ## 1. The rendered stereo pair

        `build_stereo_rig` is the cell of `docs/scene.md` plus the rig; it exports
        `camera_left.rgb_image` and `camera_right.rgb_image`. Meshcat shows the same scene.
        """
    ),
    code(
        r"""
        diagram = build_stereo_rig(SCENE, meshcat)
        context = diagram.CreateDefaultContext()
        diagram.ForcedPublish(context)
        LEFT, RIGHT = stereo_images(diagram, context)
        F_MODEL = model_features()


        def show_pair(left, right, features=None, title=""):
            fig, axes = plt.subplots(1, 2, figsize=(14, 4.2))
            for ax, img, col, name in ((axes[0], left, 0, "left"), (axes[1], right, 1, "right")):
                ax.imshow(img)
                if features is not None:
                    ax.plot(features[:, col], features[:, 2], "o", mfc="none", mec="yellow", ms=12)
                ax.set_title(f"{name} lens {title}")
                ax.set_axis_off()
            plt.tight_layout()


        show_pair(LEFT, RIGHT, F_MODEL, "(yellow: analytic marker positions)")
        """
    ),
    md("The same cell in Meshcat, inline:"),
    code(
        r"""
        import vsdrake

        vsdrake.show(meshcat)
        """
    ),
    md(
        """
        The markers are 12 mm spheres about 1.9 m away: 6–7 px across. Zoomed in (each crop
        ±12 px around the analytic centre, left lens):
        """
    ),
    code(
        r"""
        def show_crops(img, features, names, half=12, col=0, title=""):
            fig, axes = plt.subplots(1, len(names), figsize=(2.2 * len(names), 2.4))
            for ax, f, name in zip(axes, features, names):
                u, v = int(round(f[col])), int(round(f[2]))
                ax.imshow(img[v - half : v + half + 1, u - half : u + half + 1], interpolation="nearest",
                          extent=(u - half - 0.5, u + half + 0.5, v + half + 0.5, v - half - 0.5))
                ax.plot(f[col], f[2], "+", color="yellow", ms=10)
                ax.set_title(name)
                ax.set_axis_off()
            fig.suptitle(title)
            plt.tight_layout()


        show_crops(LEFT, F_MODEL, [m.name for m in MARKERS], title="left lens, + = analytic centre")
        """
    ),
    md(
        """
        The tool markers are the reference scene's "constellation" layout (docs/scene.md): I1, I2, I3
        sit 50 mm off the screwdriver's axis on thin arms, on the side facing the camera, so no part
        of the tool hides a disc, and three non-collinear markers make all six tool joints observable.
        The dissertation's two on-axis markers (`TOOL_LAYOUTS["dissertation"]`) are partly hidden by
        the Ø 8 mm shaft, which runs through them (docs/errata.md V3).

        ## 2. Noise at two camera positions

        The noise level depends on where the camera is: illumination wells lower it, the shade of
        a machine raises it (chapter 4). `NoiseField.two_wells()` has two minima; below, its σ
        over a horizontal plane through the nominal camera centre, and the image at two camera
        positions: the nominal one and the deeper well, both looking at the bolt.
        """
    ),
    code(
        r"""
        FIELD = NoiseField.two_wells(base_sigma=12.0)
        P_NOMINAL = np.asarray(SCENE.camera.position, float)
        P_WELL = np.array([1.55, 0.35, 1.35])


        def noise_field_map():
            x, y = np.meshgrid(np.linspace(1.2, 2.0, 161), np.linspace(-0.3, 0.7, 201))
            s = FIELD.sigma(np.stack([x, y, np.full_like(x, 1.4)], axis=-1))
            plt.figure(figsize=(6, 4.5))
            plt.contourf(x, y, s, 20, cmap="viridis")
            plt.colorbar(label="σ (grey levels)")
            for p, name in ((P_NOMINAL, "nominal"), (P_WELL, "well")):
                plt.plot(p[0], p[1], "w*", ms=14)
                plt.annotate(f"{name}: σ = {FIELD.sigma(p):.1f}", p[:2], color="w", xytext=(5, 5), textcoords="offset points")
            plt.xlabel("x (m)"); plt.ylabel("y (m)"); plt.title("NoiseField.two_wells() at z = 1.4 m")


        noise_field_map()
        """
    ),
    code(
        r'''
        def camera_joints(p_WC):
            """q_V that puts the camera centre at p_WC looking at the scene's look-at point."""
            X_VC = look_at(p_WC, SCENE.camera.look_at)
            return inverse_kinematics(X_VC @ np.linalg.inv(SCENE.X_EC), q_prev=Q_V)


        def noise_at_two_positions(seed=0):
            rng = np.random.default_rng(seed)
            fig, axes = plt.subplots(1, 2, figsize=(12, 4))
            images = {}
            for ax, p, name in zip(axes, (P_NOMINAL, P_WELL), ("nominal", "well")):
                q_V = camera_joints(p)
                set_scene_positions(diagram, context, q_V=q_V)
                left, right = stereo_images(diagram, context)
                sigma = FIELD.sigma(p)
                noisy = add_image_noise(left, sigma, rng)
                f = model_features(q_V=q_V)
                u, v = int(f[3, 0]), int(f[3, 2])
                ax.imshow(noisy[v - 60 : v + 60, u - 100 : u + 100], interpolation="nearest")
                ax.set_title(f"{name} camera at {np.round(p, 2)} m: σ = {sigma:.1f}")
                ax.set_axis_off()
                images[name] = (q_V, left, right, sigma)
            set_scene_positions(diagram, context, q_V=Q_V)
            plt.tight_layout()
            return images


        IMAGES = noise_at_two_positions()
        '''
    ),
    md(
        """
        ## 3. Averaging N frames at one pose

        With the camera held still, the mean of N noisy frames keeps the image and divides the
        noise by √N (eq. 1.5). To reach σ_target the camera needs N^C = ⌈(σ/σ_target)²⌉ frames
        (section 2.3), which is what makes the low-noise well worth moving to.
        """
    ),
    code(
        r"""
        def averaging_demo(sigma=12.0, sigma_target=2.0, n_max=64 if running_as_notebook else 16, seed=1):
            rng = np.random.default_rng(seed)
            crop = LEFT[400:700, 800:1200].astype(float)
            ns = [n for n in (1, 2, 4, 8, 16, 32, 64) if n <= n_max]
            frames = [add_image_noise(crop, sigma, rng, quantize=False) for _ in range(max(ns))]
            residual = [np.std(average_images(frames[:n]) - crop) for n in ns]
            plt.figure(figsize=(6, 4))
            plt.loglog(ns, residual, "o-", label="measured")
            plt.loglog(ns, sigma / np.sqrt(ns), "k--", label="σ / √N (eq. 1.5)")
            plt.axhline(sigma_target, color="g", lw=0.8)
            plt.xlabel("N frames averaged"); plt.ylabel("residual σ (grey levels)"); plt.legend()
            for name, (_, _, _, s) in IMAGES.items():
                print(f"{name}: σ = {s:.2f} -> N^C = pictures_needed(σ, {sigma_target}) = {pictures_needed(s, sigma_target)}")


        averaging_demo()
        """
    ),
    md(
        """
        ## 4. Estimating σ from one frame

        `estimate_noise_sigma` is Algorithm 1 (Fig. 1.7): PCA of the image patches, dropping the
        largest eigenvalues until the mean of the rest equals their median; vsdrake runs it on
        weakly textured patches (Liu et al. 2013), because textured images otherwise read as noisy
        (errata V4). Side by side with scikit-image's wavelet estimator, if installed:
        """
    ),
    code(
        r"""
        def sigma_estimates(seed=2):
            rng = np.random.default_rng(seed)
            sigmas = [1, 2, 5, 10, 20, 40] if running_as_notebook else [2, 10, 40]
            try:
                from skimage.restoration import estimate_sigma
            except ImportError:
                estimate_sigma = None
            ours, theirs = [], []
            for s in sigmas:
                x = LEFT.astype(float) + rng.normal(0, s, LEFT.shape)
                ours.append(estimate_noise_sigma(x))
                if estimate_sigma is not None:
                    theirs.append(estimate_sigma(x, channel_axis=-1, average_sigmas=True))
            plt.figure(figsize=(5, 4.5))
            plt.plot(sigmas, sigmas, "k--", label="truth")
            plt.plot(sigmas, ours, "o", label="vsdrake (Algorithm 1)")
            if theirs:
                plt.plot(sigmas, theirs, "x", label="skimage estimate_sigma")
            plt.xscale("log"); plt.yscale("log"); plt.xlabel("true σ"); plt.ylabel("estimated σ"); plt.legend()
            for s, a in zip(sigmas, ours):
                print(f"σ = {s:3g}: vsdrake {a:6.2f} ({100 * (a - s) / s:+.1f} %)")


        sigma_estimates()
        """
    ),
    md(
        """
        ## 5. Detected markers

        `detect_stereo_features`: colour mask → `HoughCircles` → robust sub-pixel circle fit →
        stereo pairs on equal v with positive disparity → identities against the predicted
        features. Here on a noisy frame (σ of the nominal position), with the analytic model's
        features at the nominal poses as the prediction:
        """
    ),
    code(
        r"""
        def detection_demo(seed=3):
            rng = np.random.default_rng(seed)
            _, left, right, sigma = IMAGES["nominal"]
            noisy_l, noisy_r = add_image_noise(left, sigma, rng), add_image_noise(right, sigma, rng)
            det = detect_stereo_features(noisy_l, noisy_r, MARKERS, F_MODEL, ZED2)
            show_crops(noisy_l, np.where(det.valid[:, None], det.features, F_MODEL), [m.name for m in MARKERS],
                       title=f"left lens, σ = {sigma:.1f}: + = detected centre")
            print("marker   detected [u_l, u_r, v]         model                 error (px)")
            for m, f, g, ok in zip(MARKERS, det.features, F_MODEL, det.valid):
                print(f"{m.name:4s} {'ok ' if ok else '-- '} {np.round(f, 2)}  {np.round(g, 2)}  {np.round(f - g, 3)}")
            return det


        DETECTION = detection_demo()
        """
    ),
    md(
        """
        **Takeaway:** rendered and analytic features agree to about a tenth of a pixel (tests:
        `tests/vision/test_render_agreement.py`), so every controller can run on either, through
        the same `image_features` / `features_valid` ports
        (`vsdrake.diagrams.stereo_rig.add_feature_source(..., features="rendered")`).
        """
    ),
]


if __name__ == "__main__":
    write_notebook(CELLS, NOTEBOOK)
