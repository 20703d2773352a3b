"""Rendered mode of the camera search: N at a node from the Vision pipeline (section 2.3, Fig. 2.3's "take a picture").

At node k the camera robot takes the node's IK solution q_k (so the camera centre C is at the
node p_VC, looking down as in section 4.3.3); the ZED 2 rig's two ``RgbdSensor``s render the
cell with VTK; each lens image gets eq. (1.1)'s Gaussian noise of sigma = field(p_VC) (8-bit,
rounded and clipped, as a camera delivers it); Algorithm 1 (:func:`estimate_noise_sigma`)
estimates sigma_a from each image; the two estimates are averaged, and

    N^C = ceil((sigma_a / sigma_target)^2)                                  (section 2.3)

Fast mode (:class:`~vsdrake.search.algorithm.FieldEnvironment`) uses field(p_VC) itself.
What separates the two is the estimator's error plus the 8-bit rounding (which adds 1/12 to
sigma^2; errata V6): measured in ``tests/search/test_environment.py`` and stated in
docs/errata.md section 12.
"""

from __future__ import annotations

import time

import numpy as np

from vsdrake.diagrams.scene import set_scene_positions
from vsdrake.diagrams.stereo_rig import build_stereo_rig, stereo_images
from vsdrake.errors import InvalidArgumentError
from vsdrake.models.scene import load_scene
from vsdrake.progress import report as progress_report
from vsdrake.search.algorithm import field_sigma
from vsdrake.search.environment import default_search_camera, estimate_pictures_from_images
from vsdrake.vision.noise import add_image_noise

__all__ = ["RenderedEnvironment"]


class RenderedEnvironment:
    """N at a node from rendered, noised images and Algorithm 1 (``pictures_needed(index)``).

    Parameters
    ----------
    nodes : (m, 3) camera centres p_VC (m, V-bar = W).
    q : (m, 6) camera-robot joint angles that put the camera there (``OperationalSpace.q``).
    field : NoiseField or callable p -> sigma
    sigma_target : float, > 0
    scene : Scene, optional
        The cell (default ``models/scene.yaml``).
    camera : StereoCamera, optional
        Rig intrinsics/resolution (default ``ZED2.scaled(480, 270)``).
    q_tool : (6,), optional
        Tool-robot joints during the search (default ``scene.q_T_target()``).
    seed : int
        Noise seed; the noise of lens l at node k is drawn from ``default_rng([seed, k, l])``,
        so a node's measurement does not depend on the visiting order.
    estimator_options : dict, optional
        Keyword arguments of :func:`estimate_noise_sigma`.

    Attributes
    ----------
    records : dict
        node -> {"sigma_field", "sigma_estimated", "N", "render_s", "estimate_s"}.
    """

    def __init__(
        self,
        nodes,
        q,
        field,
        sigma_target: float,
        *,
        scene=None,
        camera=None,
        q_tool=None,
        seed: int = 0,
        estimator_options: dict | None = None,
    ):
        if not (np.isfinite(sigma_target) and sigma_target > 0):
            raise InvalidArgumentError(f"sigma_target must be a finite number > 0; got {sigma_target!r}")
        if int(seed) != seed or seed < 0:
            raise InvalidArgumentError(f"seed must be an integer >= 0; got {seed!r}")
        self.nodes = np.asarray(nodes, float)
        self.q = np.asarray(q, float)
        if self.q.shape != (len(self.nodes), 6):
            raise InvalidArgumentError(
                f"q must be ({len(self.nodes)}, 6), one IK solution per node; got {self.q.shape}"
            )
        self.field = field
        self.sigma_target = float(sigma_target)
        self.scene = load_scene() if scene is None else scene
        self.camera = default_search_camera() if camera is None else camera
        self.q_tool = self.scene.q_T_target() if q_tool is None else np.asarray(q_tool, float)
        self.seed = int(seed)
        self.estimator_options = dict(estimator_options or {})
        self.diagram = build_stereo_rig(self.scene, camera=self.camera)
        self.context = self.diagram.CreateDefaultContext()
        self.records: dict = {}

    def render(self, index: int):
        """Noise-free (left, right) RGB images (H, W, 3) uint8 with the camera at node ``index``."""
        set_scene_positions(self.diagram, self.context, q_V=self.q[index], q_T=self.q_tool)
        return stereo_images(self.diagram, self.context)

    def pictures_needed(self, index: int) -> int:
        index = int(index)
        if index in self.records:
            return self.records[index]["N"]
        sigma = float(field_sigma(self.field, self.nodes[index])[0])
        t0 = time.perf_counter()
        clean = self.render(index)
        t1 = time.perf_counter()
        noisy = [
            add_image_noise(img, sigma, np.random.default_rng([self.seed, index, lens]))
            for lens, img in enumerate(clean)
        ]
        sigma_a, N = estimate_pictures_from_images(noisy, self.sigma_target, **self.estimator_options)
        self.records[index] = {
            "sigma_field": sigma,
            "sigma_estimated": sigma_a,
            "N": int(N),
            "render_s": t1 - t0,
            "estimate_s": time.perf_counter() - t1,
        }
        progress_report(
            f"rendered node {index}: sigma {sigma_a:.3g} (field {sigma:.3g}), N = {int(N)} "
            f"[{len(self.records)} node(s) rendered]"
        )
        return int(N)
