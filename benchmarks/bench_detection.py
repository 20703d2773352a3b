"""Detection accuracy benchmark: detected [u_l, u_r, v] of rendered markers against the analytic projection.

A seeded set of random in-view poses of both robots (camera robot q-bar_V +- 3 deg per joint;
tool robot over a bolt placed at random in the workpiece's reach, the tool 1.2 ... 2.4 m from
the camera, tilted up to 10 deg), with R1..R3 and the tool markers I1, I2, I3: by default the
reference scene's "constellation" layout (three off-axis markers, nothing in front of them);
``--layout dissertation`` puts I1, I2 on the shaft (section 6.1's layout) with its off-axis I3.
Partly occluded markers are kept and reported apart (visible fraction from the label image < 0.9).

Estimators, side by side on the same poses (1080p units):

- ``circle``: the detector's iso-contour circle fit on the point-sampled VTK render (today's loop);
- ``silhouette-k1``: the silhouette centre on the point-sampled render;
- ``silhouette-k{K}``: the silhouette centre on pixel-area integrated windows (K x K rays per pixel).

Per pose and marker the error is one number per coordinate, so the figures are per pose: the
RMS over poses of each coordinate of each marker, the per-pose disparity error's RMS and 95th
percentile. Goals (the perception issue): every coordinate <= 0.05 px RMS; disparity <= 0.035 px
RMS and <= 0.07 px at 95 % of the poses. Then the same at sigma = 2, 5, 10 grey levels, single
frames and N = 10 averaged frames, next to the Cramer-Rao bound of a centre estimate computed from
the noise-free window (sigma / sqrt(sum over pixels and channels of (dI/du)^2)).

Usage::

    .venv/bin/python benchmarks/bench_detection.py [--poses 120] [--k 5] [--layout dissertation] [--json results/bench_detection.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vsdrake.camera import ZED2  # noqa: E402
from vsdrake.diagrams.rendered_features import sphere_detector_params  # noqa: E402
from vsdrake.diagrams.scene import CellHandles, scene_plant, set_scene_positions  # noqa: E402
from vsdrake.diagrams.stereo_rig import LENSES, build_stereo_rig  # noqa: E402
from vsdrake.kinematics import UnreachablePoseError, inverse_kinematics  # noqa: E402
from vsdrake.maps import ToolModel, VisualModel, h_map, points_in_camera_visual, psi, tool_points_in_camera  # noqa: E402
from vsdrake.models.scene import TOOL_LAYOUTS, load_scene  # noqa: E402
from vsdrake.vision import (  # noqa: E402
    REFERENCE_MARKERS,
    TOOL_MARKERS,
    DetectorParams,
    add_image_noise,
    average_images,
    detect_stereo_features,
)

MARKERS = REFERENCE_MARKERS + TOOL_MARKERS
#: Bolt positions: the workpiece's reach around the reference bolt (m, in V-bar).
BOLT_X, BOLT_Y = (2.65, 3.1), (-0.25, 0.25)
GOALS = {"coordinate_rms": 0.05, "disparity_rms": 0.035, "disparity_p95": 0.07}


def _rotation(axis_angle):
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(axis_angle).as_matrix()


class PoseSet:
    """Renders of seeded random poses, one cell (diagram) per bolt position.

    ``layout``: a key of ``TOOL_LAYOUTS`` for the tool markers (default: the reference scene's);
    I3 is always included.
    """

    def __init__(self, n_poses: int, seed: int = 0, *, k: int = 5, n_bolts: int = 5, layout: str | None = None):
        self.k = int(k)
        self.rng = np.random.default_rng(seed)
        base = load_scene()
        if layout is not None:
            base = replace(base, tool=base.tool.with_layout(layout))
        self.layout = base.tool.layout
        self.poses = []
        per_bolt = int(np.ceil(n_poses / n_bolts))
        for b in range(n_bolts):
            bolt = [self.rng.uniform(*BOLT_X), self.rng.uniform(*BOLT_Y), 0.0]
            scene = replace(base, bolt=bolt, tool=replace(base.tool, use_third_marker=True))
            self._render_group(scene, min(per_bolt, n_poses - len(self.poses)))

    def _render_group(self, scene, n):
        diagram = build_stereo_rig(
            scene, camera=ZED2, export_label_images=True, supersample=self.k, supersample_markers=len(MARKERS)
        )
        context = diagram.CreateDefaultContext()
        handles = CellHandles.from_plant(scene_plant(diagram))
        labels = [int(f.body().index()) for f in handles.reference_markers_frames + handles.tool_markers]
        visual = VisualModel.from_scene(scene, camera=ZED2)
        target = scene.X_TTe_target
        made, tries = 0, 0
        while made < n and tries < 60 * n:
            tries += 1
            q_V = scene.q_V_nominal() + np.deg2rad(self.rng.uniform(-3, 3, 6))
            X = target.copy()
            X[:3, :3] = _rotation(np.deg2rad(10) * self.rng.uniform(-1, 1, 3)) @ X[:3, :3]
            X[:3, 3] += [self.rng.uniform(-0.6, 0.1), self.rng.uniform(-0.2, 0.2), self.rng.uniform(0.03, 0.6)]
            try:
                q_T = inverse_kinematics(X)
            except UnreachablePoseError:
                continue
            tool = ToolModel.from_scene(scene, q_V=q_V, camera=ZED2)
            p_C = np.vstack([points_in_camera_visual(q_V, visual), tool_points_in_camera(q_T, tool)])
            dist = np.linalg.norm(p_C[3:], axis=1)
            if not (1.2 <= dist.min() and dist.max() <= 2.4):
                continue
            radius = ZED2.f_u * scene.marker_diameter / 2 / p_C[:, 2]
            if not np.all(ZED2.visible(p_C, margin_px=float(radius.max()) + 3)):
                continue
            truth = np.vstack(
                [psi(q_V, visual, allow_behind=True).reshape(-1, 3), h_map(q_T, tool, allow_behind=True).reshape(-1, 3)]
            )
            set_scene_positions(diagram, context, q_V=q_V, q_T=q_T)
            diagram.GetInputPort("predicted_features").FixValue(context, truth.ravel())
            images = {}
            for lens in LENSES:
                images[lens] = np.array(diagram.GetOutputPort(f"{lens}.rgb_image").Eval(context).data[:, :, :3])
                images[lens + ".point"] = np.array(
                    diagram.GetOutputPort(f"{lens}.point_sampled_rgb_image").Eval(context).data[:, :, :3]
                )
                lab = np.array(diagram.GetOutputPort(f"{lens}.label_image").Eval(context).data[:, :, 0])
                images[lens + ".visible"] = np.array([np.count_nonzero(lab == i) for i in labels]) / (np.pi * radius**2)
            visible = np.minimum(images[LENSES[0] + ".visible"], images[LENSES[1] + ".visible"])
            self.poses.append(
                dict(
                    q_V=q_V,
                    q_T=q_T,
                    truth=truth,
                    p_C=p_C,
                    images=images,
                    visible=visible,
                    bolt=np.asarray(scene.bolt, float),
                )
            )
            made += 1
        if made < n:
            raise RuntimeError(f"only {made} of {n} poses in view after {tries} tries")


def detect(pose, method: str, *, noise: float = 0.0, frames: int = 1, rng=None):
    """Features of every marker by ``method`` ('circle', 'silhouette-k1', 'silhouette-kK', 'sphere-kK')."""
    point = method in ("circle", "silhouette-k1")
    left, right = (pose["images"][lens + (".point" if point else "")] for lens in LENSES)
    if noise > 0:
        left, right = (
            average_images([add_image_noise(img, noise, rng) for _ in range(frames)]) for img in (left, right)
        )
    refine = {"circle": "circle", "silhouette-k1": "silhouette"}.get(method, method.split("-")[0])
    params = sphere_detector_params() if refine == "sphere" else DetectorParams(refine=refine)
    prediction = pose["truth"] + 0.6  # a tracking prediction off by 0.6 px
    return detect_stereo_features(left, right, MARKERS, prediction, ZED2, params, roi=True).features


def error_table(poses, errors, *, min_visible: float = 0.9):
    """Per-marker figures: coordinate RMS over poses, disparity RMS and 95th percentile, valid fraction."""
    out = {}
    for j, m in enumerate(MARKERS):
        vis = np.array([p["visible"][j] >= min_visible for p in poses])
        e = errors[vis, j]
        ok = np.all(np.isfinite(e), axis=1)
        e = e[ok]
        if len(e) == 0:
            out[m.name] = {"poses": int(vis.sum()), "valid_fraction": float(ok.mean()) if len(ok) else float("nan")}
            out[m.name].update(
                {
                    key: float("nan")
                    for key in (
                        "rms_u_l",
                        "rms_u_r",
                        "rms_v",
                        "mean_u_l",
                        "mean_u_r",
                        "mean_v",
                        "disparity_rms",
                        "disparity_p95",
                        "max_abs",
                    )
                }
            )
            continue
        d = np.abs(e[:, 0] - e[:, 1])
        out[m.name] = {
            "poses": int(vis.sum()),
            "valid_fraction": float(ok.mean()) if len(ok) else float("nan"),
            "rms_u_l": float(np.sqrt(np.mean(e[:, 0] ** 2))),
            "rms_u_r": float(np.sqrt(np.mean(e[:, 1] ** 2))),
            "rms_v": float(np.sqrt(np.mean(e[:, 2] ** 2))),
            "mean_u_l": float(e[:, 0].mean()),
            "mean_u_r": float(e[:, 1].mean()),
            "mean_v": float(e[:, 2].mean()),
            "disparity_rms": float(np.sqrt(np.mean(d**2))),
            "disparity_p95": float(np.percentile(d, 95)),
            "max_abs": float(np.abs(e).max()),
        }
    return out


def cramer_rao(pose, sigma: float, frames: int = 1):
    """CRB (px) of the u centre of each marker in the left integrated image: sigma_eff / sqrt(sum (dI/du)^2)."""
    img = pose["images"][LENSES[0]].astype(float)
    out = []
    for u, _, v in pose["truth"]:
        x, y = int(round(u)), int(round(v))
        w = img[y - 12 : y + 13, x - 12 : x + 13]
        gu = 0.5 * (w[:, 2:] - w[:, :-2])
        out.append(sigma / np.sqrt(frames) / np.sqrt(np.sum(gu**2)))
    return np.array(out)


def run(
    n_poses: int = 120,
    seed: int = 0,
    k: int = 5,
    noise_poses: int = 30,
    sigmas=(2.0, 5.0, 10.0),
    frames=10,
    layout: str | None = None,
):
    t0 = time.perf_counter()
    ps = PoseSet(n_poses, seed, k=k, layout=layout)
    render_s = time.perf_counter() - t0
    methods = ("circle", "silhouette-k1", f"silhouette-k{k}", f"sphere-k{k}")
    result = {
        "poses": len(ps.poses),
        "k": k,
        "seed": seed,
        "tool_layout": ps.layout,
        "render_s": render_s,
        "goals": GOALS,
        "noise_free": {},
        "noisy": {},
        "occluded": {},
    }
    visible = np.array([p["visible"] for p in ps.poses])
    result["visible_fraction_median"] = dict(zip([m.name for m in MARKERS], np.median(visible, axis=0).tolist()))
    for method in methods:
        errors = np.array([detect(p, method) - p["truth"] for p in ps.poses])
        result["noise_free"][method] = error_table(ps.poses, errors)
        result["occluded"][method] = error_table(ps.poses, errors, min_visible=-1.0)
    rng = np.random.default_rng(seed + 1)
    sub = ps.poses[:noise_poses]
    for sigma in sigmas:
        for n in (1, frames):
            key = f"sigma{sigma:g}_N{n}"
            errors = np.array([detect(p, f"sphere-k{k}", noise=sigma, frames=n, rng=rng) - p["truth"] for p in sub])
            table = error_table(sub, errors)
            crb = np.sqrt(np.mean(np.array([cramer_rao(p, sigma, n) for p in sub]) ** 2, axis=0))
            for j, m in enumerate(MARKERS):
                table[m.name]["crb_u"] = float(crb[j])
            result["noisy"][key] = table
    result["total_s"] = time.perf_counter() - t0
    return result


def _print(result):
    k = result["k"]
    print(
        f"{result['poses']} poses (seed {result['seed']}, tool layout {result['tool_layout']}), renders {result['render_s']:.0f} s; fully visible markers only"
    )
    print("median visible fraction:", {n: round(v, 2) for n, v in result["visible_fraction_median"].items()})
    print(
        f"{'method':16s} {'marker':6s} {'n':>4s} {'valid':>6s} {'u_l':>7s} {'u_r':>7s} {'v':>7s} {'disp':>7s} {'d p95':>7s}  goal"
    )
    for method, table in result["noise_free"].items():
        for name, r in table.items():
            ok = (
                max(r["rms_u_l"], r["rms_u_r"], r["rms_v"]) <= GOALS["coordinate_rms"]
                and r["disparity_rms"] <= GOALS["disparity_rms"]
                and r["disparity_p95"] <= GOALS["disparity_p95"]
            )
            print(
                f"{method:16s} {name:6s} {r['poses']:4d} {r['valid_fraction']:6.2f} {r['rms_u_l']:7.3f} {r['rms_u_r']:7.3f} "
                f"{r['rms_v']:7.3f} {r['disparity_rms']:7.3f} {r['disparity_p95']:7.3f}  {'met' if ok else 'NOT met'}"
            )
    print("\nall poses, occluded markers included (sphere-k%d):" % k)
    for name, r in result["occluded"][f"sphere-k{k}"].items():
        print(
            f"  {name:6s} n {r['poses']:4d} valid {r['valid_fraction']:.2f} max coord RMS "
            f"{max(r['rms_u_l'], r['rms_u_r'], r['rms_v']):.3f} disp RMS {r['disparity_rms']:.3f}"
        )
    print(f"\nnoise (sphere-k{k}): u_l RMS / CRB of u (px)")
    for key, table in result["noisy"].items():
        print(f"  {key:14s} " + "  ".join(f"{n} {r['rms_u_l']:.3f}/{r['crb_u']:.3f}" for n, r in table.items()))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=120, help="random poses (default 120)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--k", type=int, default=5, help="rays per pixel side of the integrated windows (default 5)")
    parser.add_argument("--noise-poses", type=int, default=30, help="poses of the noise study (default 30)")
    parser.add_argument(
        "--layout", choices=sorted(TOOL_LAYOUTS), help="tool marker layout (default: the reference scene's)"
    )
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    args = parser.parse_args(argv)
    if args.poses < 1 or args.k < 2 or args.noise_poses < 1:
        parser.error("--poses and --noise-poses must be >= 1 and --k >= 2")
    result = run(args.poses, args.seed, args.k, min(args.noise_poses, args.poses), layout=args.layout)
    _print(result)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
