"""Vision benchmarks, measured side by side in one run.

- Stereo-pair render time (two VTK RgbdSensors) at 1920 x 1080 and 960 x 540.
- Marker detection time per stereo frame (R1..R3 and the reference scene's tool markers,
  I1..I3 of the constellation layout), full frame and with region-of-interest tracking. Goal: <= 30 ms with ROI at 1080p.
- Noise estimation at 1080p: vsdrake's Algorithm 1 against
  ``skimage.restoration.estimate_sigma``. Goal: <= 200 ms and within 4x of skimage.

Usage::

    .venv/bin/python benchmarks/bench_vision.py [--repeat 10] [--json results/bench_vision.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vsdrake.camera import ZED2  # noqa: E402
from vsdrake.diagrams.scene import set_scene_positions  # noqa: E402
from vsdrake.diagrams.stereo_rig import build_stereo_rig, stereo_images  # noqa: E402
from vsdrake.maps import ToolModel, VisualModel, h_map, psi  # noqa: E402
from vsdrake.models.scene import load_scene  # noqa: E402
from vsdrake.vision import (  # noqa: E402
    REFERENCE_MARKERS,
    TOOL_MARKERS,
    add_image_noise,
    detect_stereo_features,
    estimate_noise_sigma,
)


def _best_and_mean(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * min(times), 1000 * float(np.mean(times))


def bench_render(camera, repeat, scene):
    diagram = build_stereo_rig(scene, camera=camera)
    context = diagram.CreateDefaultContext()
    stereo_images(diagram, context)  # warm up the renderer
    q_V0 = scene.q_V_nominal()
    rng = np.random.default_rng(0)
    times = []
    for _ in range(repeat):
        set_scene_positions(diagram, context, q_V=q_V0 + np.deg2rad(rng.uniform(-1, 1, 6)))  # a new frame each time
        t0 = time.perf_counter()
        pair = stereo_images(diagram, context)
        times.append(time.perf_counter() - t0)
    return 1000 * min(times), 1000 * float(np.mean(times)), pair


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10, help="repetitions per timing (default 10)")
    parser.add_argument("--json", type=Path, help="write the results to this JSON file")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    scene = load_scene()
    markers = REFERENCE_MARKERS + TOOL_MARKERS[: len(scene.tool.p_TeI)]
    result = {}
    pairs = {}
    for cam, key in ((ZED2, "1080p"), (ZED2.scaled(960, 540), "540p")):
        best, mean, pair = bench_render(cam, args.repeat, scene)
        result[f"render_pair_{key}_ms"] = mean
        result[f"render_pair_{key}_best_ms"] = best
        pairs[key] = (cam, pair)
    for key, (cam, (left, right)) in pairs.items():
        nominal = np.concatenate(
            [
                psi(scene.q_V_nominal(), VisualModel.from_scene(scene, camera=cam)),
                h_map(scene.q_T_target(), ToolModel.from_scene(scene, camera=cam)),
            ]
        )
        noisy = (add_image_noise(left, 5.0, 1), add_image_noise(right, 5.0, 2))
        det = detect_stereo_features(*noisy, markers, nominal, cam)
        result[f"detect_{key}_all_found"] = bool(det.valid.all())
        tracked = np.where(np.isfinite(det.flat_features), det.flat_features, nominal)
        for mode, roi in (("full", False), ("roi", True)):
            best, mean = _best_and_mean(
                lambda: detect_stereo_features(*noisy, markers, tracked, cam, roi=roi), args.repeat
            )
            result[f"detect_{key}_{mode}_ms"] = mean
            result[f"detect_{key}_{mode}_best_ms"] = best
    left = pairs["1080p"][1][0]
    noisy = add_image_noise(left, 10.0, 3)
    result["noise_sigma_true"] = 10.0
    result["noise_estimate_vsdrake"] = estimate_noise_sigma(noisy)
    for name, fn in (
        ("noise_vsdrake_colour", lambda: estimate_noise_sigma(noisy)),
        ("noise_vsdrake_grey", lambda: estimate_noise_sigma(noisy[..., 1])),
    ):
        fn()
        result[f"{name}_best_ms"], result[f"{name}_ms"] = _best_and_mean(fn, args.repeat)
    try:
        from skimage.restoration import estimate_sigma
    except ImportError:  # scikit-image is a test/bench extra
        estimate_sigma = None
    if estimate_sigma is not None:
        result["noise_estimate_skimage"] = float(estimate_sigma(noisy, channel_axis=-1, average_sigmas=True))
        for name, fn in (
            ("noise_skimage_colour", lambda: estimate_sigma(noisy, channel_axis=-1, average_sigmas=True)),
            ("noise_skimage_grey", lambda: estimate_sigma(noisy[..., 1])),
        ):
            fn()
            result[f"{name}_best_ms"], result[f"{name}_ms"] = _best_and_mean(fn, args.repeat)
        for kind in ("colour", "grey"):
            result[f"noise_ratio_vsdrake_over_skimage_{kind}"] = (
                result[f"noise_vsdrake_{kind}_ms"] / result[f"noise_skimage_{kind}_ms"]
            )

    rows = [
        ("Stereo-pair render, 1920 x 1080", f"{result['render_pair_1080p_ms']:.0f} ms", ""),
        ("Stereo-pair render, 960 x 540", f"{result['render_pair_540p_ms']:.0f} ms", ""),
        ("Detection, full frame, 1080p", f"{result['detect_1080p_full_ms']:.1f} ms", ""),
        (
            "Detection, ROI tracking, 1080p",
            f"{result['detect_1080p_roi_ms']:.1f} ms",
            "goal <= 30 ms " + ("met" if result["detect_1080p_roi_ms"] <= 30 else "NOT met"),
        ),
        ("Detection, full frame, 540p", f"{result['detect_540p_full_ms']:.1f} ms", ""),
        ("Detection, ROI tracking, 540p", f"{result['detect_540p_roi_ms']:.1f} ms", ""),
        (
            "Noise estimation, 1080p colour (vsdrake)",
            f"{result['noise_vsdrake_colour_ms']:.0f} ms",
            "goal <= 200 ms " + ("met" if result["noise_vsdrake_colour_ms"] <= 200 else "NOT met"),
        ),
        ("Noise estimation, 1080p grey (vsdrake)", f"{result['noise_vsdrake_grey_ms']:.0f} ms", ""),
    ]
    if estimate_sigma is not None:
        for kind in ("colour", "grey"):
            ratio = result[f"noise_ratio_vsdrake_over_skimage_{kind}"]
            rows.append(
                (
                    f"Noise estimation, 1080p {kind} (skimage)",
                    f"{result[f'noise_skimage_{kind}_ms']:.0f} ms",
                    f"vsdrake/skimage = {ratio:.2f}x (goal <= 4x " + ("met)" if ratio <= 4 else "NOT met)"),
                )
            )
    print(f"{'What':44s} {'mean':>10s}  note")
    for what, value, note in rows:
        print(f"{what:44s} {value:>10s}  {note}")
    print(
        f"sigma = 10 frame: vsdrake estimates {result['noise_estimate_vsdrake']:.3f}"
        + (f", skimage {result['noise_estimate_skimage']:.3f}" if estimate_sigma is not None else "")
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
