#!/usr/bin/env python
"""The noise the rendered loop leaves, against the Cramer-Rao bound (issue 11, item 3).

Reads a ``vsdrake run full-sequence --out DIR`` result: stage 2 runs on noisy rendered images
(the found node's sigma, a running mean of N frames). Over the last 0.5 s of stage 2 it takes

- the measurement error: the fed-back features (detector, held frame carried by the encoders)
  minus the analytic projection at the true joints, per coordinate;
- the loop's true feature error: the analytic projection at the true joints minus the target;

and their standard deviations (the jitter; the means are the bias). Beside them, the CRB of a
centre estimate at that sigma for the markers at the final pose, from a noise-free integrated
render (``benchmarks/bench_detection.cramer_rao``: sigma / sqrt(N) / sqrt(sum (dI/du)^2) of the
left window), for one averaged image. Samples 1/30 s apart share most of their frames (running
mean), so the standard deviations are indicative, not independent estimates.

Usage::

    python tools/noise_vs_crb.py DIR
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_detection as bench  # noqa: E402

from vsdrake.camera import ZED2  # noqa: E402
from vsdrake.maps import VisualModel, psi  # noqa: E402
from vsdrake.models.scene import load_scene  # noqa: E402


def analyse(out: Path) -> dict:
    stage = out / "stage2_camera_adjustment"
    metrics = json.loads((stage / "metrics.json").read_text())
    d = np.genfromtxt(stage / "timeseries.csv", delimiter=",", names=True)
    t = d[d.dtype.names[0]]
    q = np.stack([d[f"camera_robotstate{i}"] for i in range(6)], axis=1)
    measured = np.stack([d[f"image_features{i}"] for i in range(9)], axis=1)
    desired = np.stack([d[f"desired_features{i}"] for i in range(9)], axis=1)
    scene = load_scene()
    model = VisualModel.from_scene(scene)
    last = t >= t[-1] - 0.5
    true = psi(q[last], model, allow_behind=True)
    meas_err = measured[last] - true
    loop_err = true - desired[last]
    sigma = metrics["averaging"]["image_noise_sigma"]
    frames = metrics["averaging"]["average_frames_used"]
    # the CRB at the final pose, from a noise-free integrated render
    diagram = bench.build_stereo_rig(scene, camera=ZED2, supersample=5, supersample_markers=3)
    context = diagram.CreateDefaultContext()
    q_T = scene.q_T_target()
    bench.set_scene_positions(diagram, context, q_V=q[-1], q_T=q_T)
    truth = psi(q[-1], model).reshape(3, 3)
    diagram.GetInputPort("predicted_features").FixValue(context, truth.ravel())
    images = {
        lens: np.array(diagram.GetOutputPort(f"{lens}.rgb_image").Eval(context).data[:, :, :3]) for lens in bench.LENSES
    }
    crb = bench.cramer_rao({"images": images, "truth": truth}, sigma, frames)
    return {
        "sigma_grey_levels": sigma,
        "frames_averaged": frames,
        "samples_last_0_5_s": int(last.sum()),
        "measurement_error_std_px": np.round(meas_err.std(axis=0), 4).tolist(),
        "measurement_error_mean_px": np.round(meas_err.mean(axis=0), 4).tolist(),
        "loop_true_error_std_px": np.round(loop_err.std(axis=0), 4).tolist(),
        "loop_true_error_mean_px": np.round(loop_err.mean(axis=0), 4).tolist(),
        "crb_u_px_per_marker": np.round(crb, 4).tolist(),
    }


if __name__ == "__main__":
    print(json.dumps(analyse(Path(sys.argv[1])), indent=1))
