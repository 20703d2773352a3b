"""Write docs/gallery.md and its figures (docs/gallery/*.png) from real runs, so readers see results without
running anything. Regenerate after a change that moves a figure: ``.venv/bin/python tools/make_gallery.py``
(about two minutes; model features, the catalog's default durations).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import cv2

import vsdrake

REPO = Path(__file__).resolve().parents[1]
GALLERY = REPO / "docs" / "gallery"

#: (scenario, options, [(plot file, gallery name, caption)], what to quote from the metrics)
RUNS = [
    (
        "tool-scenario-1",
        {},
        [
            (
                "image_plane.png",
                "tool1-image-plane.png",
                "the tool markers I1-I3 in both lenses, from start (circle) to target (star)",
            ),
            ("pose_error.png", "tool1-pose-error.png", "tool position and orientation error (log scale, 1 mm band)"),
            ("tool_pose.png", "tool1-tool-pose.png", "end-effector pose response (cf. Fig. 7.1)"),
            ("joint_velocities.png", "tool1-joint-velocities.png", "joint speeds against the IRB 4600's axis speeds"),
        ],
        ("settling_time_s", "final_position_error_mm", "final_orientation_error_deg"),
    ),
    (
        "visual-scenario-2",
        {},
        [
            (
                "image_plane.png",
                "visual2-image-plane.png",
                "R1-R3 in both lenses (feedforward + feedback, cf. Fig. 7.7)",
            ),
            ("feature_error.png", "visual2-feature-error.png", "feature error norm (log scale, 0.5 px band)"),
        ],
        ("settling_time_s", "final_feature_error_px"),
    ),
    (
        "siso-visual-case1",
        {},
        [("responses.png", "siso-visual1-responses.png", "the SISO step-response family (cf. Fig. 5.16)")],
        (),
    ),
    (
        "camera-search",
        {},
        [
            ("search_path.png", "search-path.png", "Algorithm 1's path over the noise field (cf. Fig. 4.16)"),
            ("search_iterations.png", "search-iterations.png", "N and the energy per iteration"),
        ],
        ("iterations", "energy_used_ws", "reached_global_minimum"),
    ),
    (
        "inner-loop-step",
        {},
        [("joints.png", "inner-loop-joints.png", "section 5.1's step on both robots against T_inner (eq. 5.8)")],
        ("settling_time_s", "overshoot_pct"),
    ),
]


def _quote(metrics: dict, keys) -> str:
    parts = []
    for key in keys:
        value = metrics.get(key)
        parts.append(f"`{key}` = {value:.4g}" if isinstance(value, float) else f"`{key}` = {value}")
    return "; ".join(parts)


def _still(video: Path, target: Path, which: str) -> None:
    cap = cv2.VideoCapture(str(video))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.set(cv2.CAP_PROP_POS_FRAMES, 0 if which == "first" else max(0, n - 1))
    ok, frame = cap.read()
    if not ok:
        raise RuntimeError(f"cannot read the {which} frame of {video}")
    cv2.imwrite(str(target), frame)


def main() -> None:
    if GALLERY.exists():
        shutil.rmtree(GALLERY)
    GALLERY.mkdir(parents=True)
    lines = [
        "# Gallery",
        "",
        "Key figures of vsdrake's runs, made by `tools/make_gallery.py` from real runs (model features, the",
        "catalog's defaults) and committed so the repository shows results without running anything. Each",
        "section says how to make the same figures yourself; the numbers quoted are that run's `metrics.json`.",
        "",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for name, options, figures, keys in RUNS:
            out = Path(tmp) / name
            video = out / "run.mp4" if name == "tool-scenario-1" else None
            result = vsdrake.run(name, out=out, video=video, **options)
            lines += [f"## {name}", "", result.metrics.get("description", "") or vsdrake.list_scenarios()[name], ""]
            if keys:
                lines += [f"Measured: {_quote(result.metrics, keys)}.", ""]
            lines += [f"`vsdrake run {name} --out results/{name}`", ""]
            for plot, target, caption in figures:
                shutil.copy(out / plot, GALLERY / target)
                lines += [f"![{caption}](gallery/{target})", "", f"*{caption}*", ""]
            if video is not None:
                for which in ("first", "last"):
                    target = f"tool1-video-{which}.png"
                    _still(video, GALLERY / target, which)
                    caption = (
                        f"the {which} frame of `--video run.mp4` (the fixed viewpoint frames both robots and the bolt)"
                    )
                    lines += [f"![{caption}](gallery/{target})", "", f"*{caption}*", ""]
    (REPO / "docs" / "gallery.md").write_text("\n".join(lines).rstrip() + "\n")
    print(f"wrote {REPO / 'docs' / 'gallery.md'} and {len(list(GALLERY.glob('*.png')))} figures")


if __name__ == "__main__":
    main()
