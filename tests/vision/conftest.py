"""Shared fixtures of the vision tests: the rendered cell at seeded random poses.

Rendering a 1920 x 1080 stereo pair takes ~0.3 s, so the rig and the pose set are
built once per session.
"""

from dataclasses import dataclass, replace

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.diagrams.scene import CellHandles, scene_plant, set_scene_positions
from vsdrake.diagrams.stereo_rig import build_stereo_rig, stereo_images
from vsdrake.kinematics import inverse_kinematics
from vsdrake.maps import ToolModel, VisualModel, h_map, points_in_camera_visual, psi, tool_points_in_camera
from vsdrake.models.scene import load_scene

#: Poses: q-bar_V and the tool's hover pose (tip HOVER m above the bolt head, the approach phase;
#: at q_T_target itself the tip touches the bolt and random joint offsets would push I2 into it),
#: each joint perturbed by U(-PERTURB_DEG, PERTURB_DEG).
HOVER = 0.05
PERTURB_DEG = 3.0
N_POSES = 24


@dataclass
class Render:
    q_V: np.ndarray
    q_T: np.ndarray
    left: np.ndarray  # (H, W, 3) uint8
    right: np.ndarray
    truth: np.ndarray  # (6, 3): analytic [u_l, u_r, v] of R1..R3, I1..I3
    p_C: np.ndarray  # (6, 3): marker centres in the camera frame (m)
    pixels: np.ndarray  # (2, 6): rendered pixels of each marker in the left / right label image


class Renderer:
    """The cell with I3 and the stereo rig at one resolution; renders poses."""

    def __init__(self, camera):
        scene = load_scene()
        self.scene = replace(scene, tool=replace(scene.tool, use_third_marker=True))
        self.camera = camera
        self.diagram = build_stereo_rig(self.scene, camera=camera, export_label_images=True)
        self.context = self.diagram.CreateDefaultContext()
        handles = CellHandles.from_plant(scene_plant(self.diagram))
        frames = handles.reference_markers_frames + handles.tool_markers
        self.labels = [int(f.body().index()) for f in frames]
        self.visual_model = VisualModel.from_scene(self.scene, camera=camera)
        X = self.scene.X_TTe_target.copy()
        X[2, 3] += HOVER
        self.q_T_hover = inverse_kinematics(X)

    def features(self, q_V, q_T):
        tool_model = ToolModel.from_scene(self.scene, q_V=q_V, camera=self.camera)
        p_C = np.vstack([points_in_camera_visual(q_V, self.visual_model), tool_points_in_camera(q_T, tool_model)])
        f = np.vstack(
            [
                psi(q_V, self.visual_model, allow_behind=True).reshape(-1, 3),
                h_map(q_T, tool_model, allow_behind=True).reshape(-1, 3),
            ]
        )
        return f, p_C

    def render(self, q_V, q_T) -> Render:
        f, p_C = self.features(q_V, q_T)
        set_scene_positions(self.diagram, self.context, q_V=q_V, q_T=q_T)
        (left, right), (lab_l, lab_r) = stereo_images(self.diagram, self.context, labels=True)
        pixels = np.array([[np.count_nonzero(lab == i) for i in self.labels] for lab in (lab_l, lab_r)])
        return Render(np.asarray(q_V), np.asarray(q_T), left, right, f, p_C, pixels)

    def fully_visible(self, r: Render, fraction: float = 0.5) -> bool:
        """Every marker analytically visible and at least ``fraction`` of its disc rendered in both lenses."""
        radius = self.camera.f_u * self.scene.marker_diameter / 2 / r.p_C[:, 2]
        if not np.all(self.camera.visible(r.p_C, margin_px=float(radius.max()) + 2)):
            return False
        return bool(np.all(r.pixels >= fraction * np.pi * radius**2))

    def random_poses(self, n, seed, max_tries=200):
        rng = np.random.default_rng(seed)
        q_V0, q_T0 = self.scene.q_V_nominal(), self.q_T_hover
        out = []
        for _ in range(max_tries):
            q_V = q_V0 + np.deg2rad(rng.uniform(-PERTURB_DEG, PERTURB_DEG, 6))
            q_T = q_T0 + np.deg2rad(rng.uniform(-PERTURB_DEG, PERTURB_DEG, 6))
            f, p_C = self.features(q_V, q_T)
            if not np.all(self.camera.visible(p_C, margin_px=6)):
                continue
            r = self.render(q_V, q_T)
            if self.fully_visible(r):
                out.append(r)
            if len(out) == n:
                return out
        raise RuntimeError(f"only {len(out)} of {n} poses with every marker in view")


@pytest.fixture(scope="session")
def renderer():
    r = Renderer(ZED2)
    r.render(r.scene.q_V_nominal(), r.q_T_hover)
    return r


@pytest.fixture(scope="session")
def poses(renderer):
    """N_POSES seeded random poses with every marker in view and rendered (1920 x 1080)."""
    return renderer.random_poses(N_POSES, seed=2024)


@pytest.fixture(scope="session")
def nominal_render(renderer):
    return renderer.render(renderer.scene.q_V_nominal(), renderer.q_T_hover)
