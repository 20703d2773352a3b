"""Rendered mode: N from the rendered stereo pair, eq. (1.1)'s noise and Algorithm 1, against fast mode."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.diagrams.rendered_environment import RenderedEnvironment
from vsdrake.search.algorithm import FieldEnvironment, dissertation_field, field_sigma, validated_sigma
from vsdrake.search.environment import estimate_pictures_from_images
from vsdrake.vision import add_image_noise

#: Six nodes spread over the N range of the two-minima field (sigma 3.0 ... 11.5 at sigma_target = 1).
QUANTILES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)


@pytest.fixture(scope="module")
def fast(space):
    return FieldEnvironment(space.nodes, dissertation_field(space.nodes), 1.0)


@pytest.fixture(scope="module")
def probe_nodes(fast):
    order = np.argsort(fast.sigma)
    return [int(order[round(q * (len(order) - 1))]) for q in QUANTILES]


@pytest.fixture(scope="module")
def rendered(space):
    return RenderedEnvironment(space.nodes, space.q, dissertation_field(space.nodes), 1.0, seed=3)


def _relative_sigma_errors(env, nodes):
    # the 8-bit camera rounds: the image's noise is sqrt(sigma^2 + 1/12) (errata V6)
    return np.array(
        [env.records[k]["sigma_estimated"] / np.hypot(env.records[k]["sigma_field"], 12**-0.5) - 1 for k in nodes]
    )


def test_rendered_n_agrees_with_fast_n(rendered, fast, probe_nodes):
    N_r = np.array([rendered.pictures_needed(k) for k in probe_nodes])
    N_f = fast.N[probe_nodes]
    assert N_f[0] == 10 and N_f[-1] == 133  # global minimum ... the field's largest N
    err = _relative_sigma_errors(rendered, probe_nodes)
    print("\nfast N", N_f.tolist(), "rendered N", N_r.tolist(), "sigma error %", np.round(100 * err, 2).tolist())
    # measured (480 x 270, seed 3): N_r - N_f = 0, -1, -3, -2, -3, -3; sigma error -1.4 % mean (-0.8 ... -2.0 %):
    # the weak-texture selection of the default estimator truncates the noise distribution (errata S-R1)
    assert np.all(np.abs(N_r - N_f) <= 1 + 0.04 * N_f)
    assert -0.02 <= err.mean() <= -0.005 and np.abs(err).max() <= 0.025
    assert N_r[0] == 10  # the global minimum keeps its N
    assert np.all(np.diff(N_r) >= 0)  # the ranking of the probe nodes survives the estimation


def test_literal_algorithm_1_is_unbiased_on_the_flat_cell(space, fast, probe_nodes):
    env = RenderedEnvironment(
        space.nodes, space.q, dissertation_field(space.nodes), 1.0, seed=3, estimator_options={"weak_texture": False}
    )
    N_r = np.array([env.pictures_needed(k) for k in probe_nodes])
    N_f = fast.N[probe_nodes]
    err = _relative_sigma_errors(env, probe_nodes)
    print("\nliteral Algorithm 1: rendered N", N_r.tolist(), "sigma error %", np.round(100 * err, 2).tolist())
    # measured: sigma error +1.6 % at sigma = 3 (edges of the plate and the robot base leak in), +0.2 ... +0.8 %
    # elsewhere, +0.45 % mean: the cell seen from above is mostly flat floor
    assert np.all(np.abs(N_r - N_f) <= 1 + 0.02 * N_f)
    assert abs(err.mean()) <= 0.006 and np.abs(err).max() <= 0.02


def test_rendered_camera_sits_at_the_node(rendered, space, probe_nodes):
    from vsdrake.diagrams.scene import CellHandles, scene_plant

    plant = scene_plant(rendered.diagram)
    camera = CellHandles.from_plant(plant).camera
    for k in probe_nodes[:3]:
        rendered.render(k)
        pctx = plant.GetMyContextFromRoot(rendered.context)
        X_WC = camera.CalcPoseInWorld(pctx)
        assert_allclose(X_WC.translation(), space.nodes[k], atol=1e-9)
        assert_allclose(X_WC.rotation().matrix(), space.R_VC, atol=1e-9)  # looking straight down (4.3.3)


def test_measurement_does_not_depend_on_the_visiting_order(space, rendered, probe_nodes):
    env = RenderedEnvironment(space.nodes, space.q, dissertation_field(space.nodes), 1.0, seed=3)
    k = probe_nodes[2]
    assert env.pictures_needed(k) == rendered.pictures_needed(k)
    assert env.records[k]["sigma_estimated"] == rendered.records[k]["sigma_estimated"]


def test_pictures_from_images_hand_case():
    flat = np.full((200, 300, 3), 128, np.uint8)
    noisy = [add_image_noise(flat, 5.0, np.random.default_rng(i)) for i in range(2)]
    sigma, N = estimate_pictures_from_images(noisy, 2.0, weak_texture=False)
    assert_allclose(sigma, np.hypot(5.0, 12**-0.5), rtol=0.02)
    assert N == int(np.ceil((sigma / 2.0) ** 2))  # ceil((5 / 2)^2 + ...) = 7


def test_bad_input(space):
    nodes, q = space.nodes, space.q
    field = dissertation_field(nodes)
    with pytest.raises(ValueError, match="sigma_target must be a finite number > 0"):
        RenderedEnvironment(nodes, q, field, 0.0)
    with pytest.raises(ValueError, match=r"q must be \(401, 6\)"):
        RenderedEnvironment(nodes, q[:10], field, 1.0)
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        RenderedEnvironment(nodes, q, field, 1.0, seed=-1)
    nan_env = RenderedEnvironment(nodes, q, lambda p: np.full(len(p), np.nan), 1.0)
    with pytest.raises(ValueError, match="invalid sigma nan at node 0"):
        nan_env.pictures_needed(5)
    with pytest.raises(ValueError, match="invalid sigma -2.0"):
        validated_sigma([1.0, -2.0], [[0, 0, 0], [1, 0, 0]])
    with pytest.raises(TypeError, match="NoiseField or a callable"):
        field_sigma(3.0, nodes[:2])
    with pytest.raises(ValueError, match="sigma_target"):
        estimate_pictures_from_images([np.zeros((50, 50), np.uint8)], -1.0)
    with pytest.raises(ValueError, match="at least one image"):
        estimate_pictures_from_images([], 1.0)
