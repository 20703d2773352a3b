"""Image noise (eqs. 1.1-1.2), the noise field, averaging (eqs. 1.4-1.5) and N^C (section 2.3)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.vision import NoiseField, NoiseWell, add_image_noise, average_images, averaged_sigma, pictures_needed

FLAT = np.full((200, 300, 3), 120, np.uint8)


def test_gaussian_noise_has_the_requested_sigma_and_is_reproducible():
    noisy = add_image_noise(FLAT, 8.0, 42)
    assert noisy.dtype == np.uint8 and noisy.shape == FLAT.shape
    residual = noisy.astype(float) - 120
    # 8-bit rounding adds 1/12 to the variance.
    assert residual.std() == pytest.approx(np.sqrt(64 + 1 / 12), rel=0.01)
    assert abs(residual.mean()) < 0.05
    assert np.array_equal(noisy, add_image_noise(FLAT, 8.0, 42))
    assert not np.array_equal(noisy, add_image_noise(FLAT, 8.0, 43))
    assert np.array_equal(add_image_noise(FLAT, 0.0, 1), FLAT)


def test_float_output_alpha_channel_and_clipping():
    x = add_image_noise(FLAT.astype(float), 5.0, np.random.default_rng(1), quantize=False)
    assert x.dtype == np.float64 and (x - 120).std() == pytest.approx(5.0, rel=0.01)
    rgba = np.dstack([FLAT, np.full(FLAT.shape[:2], 255, np.uint8)])
    out = add_image_noise(rgba, 10.0, 3)
    assert out.shape == rgba.shape and np.all(out[..., 3] == 255)
    dark = add_image_noise(np.zeros((50, 50), np.uint8), 20.0, 0)
    assert dark.min() == 0 and dark.max() <= 255  # clipped, as a camera's 8-bit output


def test_poisson_gaussian_variance_is_a_w_plus_sigma_squared():
    # Eq. (1.2): Var = a w (photon noise) + sigma^2 (read noise).
    for level in (40.0, 160.0):
        img = np.full((300, 300), level)
        x = add_image_noise(img, 3.0, 5, poisson_gain=0.5, quantize=False)
        assert x.var() == pytest.approx(0.5 * level + 9.0, rel=0.03)
        assert x.mean() == pytest.approx(level, abs=0.1)


def test_noise_field_has_two_minima_and_validates():
    field = NoiseField.two_wells(base_sigma=12.0)
    grid = np.stack(np.meshgrid(np.linspace(1.2, 2.0, 81), np.linspace(-0.3, 0.6, 91), indexing="ij"), -1)
    p = np.concatenate([grid, np.full(grid.shape[:2] + (1,), 1.4)], -1)
    s = field.sigma(p)
    assert s.shape == (81, 91)
    # Local minima on the grid: lower than all 8 neighbours.
    core = s[1:-1, 1:-1]
    neighbours = np.stack(
        [s[1 + i : s.shape[0] - 1 + i, 1 + j : s.shape[1] - 1 + j] for i in (-1, 0, 1) for j in (-1, 0, 1) if i or j]
    )
    assert np.count_nonzero(np.all(core < neighbours, axis=0)) == 2
    assert field.sigma([1.6, 0.0, 1.45]) == pytest.approx(
        12.0
        - 6.0
        - 9.0 * np.exp(-0.5 * (0.05**2 + 0.35**2 + 0.1**2) / 0.12**2)
        + 6.0 * np.exp(-0.5 * (0.15**2 + 0.45**2) / 0.2**2),
        rel=1e-9,
    )
    assert NoiseField.constant(4.0)([9, 9, 9]) == 4.0
    assert (
        NoiseField(base_sigma=1.0, wells=[{"center": (0, 0, 0), "depth": 5.0, "width": 1.0}], min_sigma=0.5)([0, 0, 0])
        == 0.5
    )
    with pytest.raises(ValueError, match="base_sigma must be a finite number >= 0"):
        NoiseField(base_sigma=-1.0)
    with pytest.raises(ValueError, match="width must be > 0 m"):
        NoiseWell((0, 0, 0), 1.0, 0.0)
    with pytest.raises(ValueError, match="center must be three finite numbers"):
        NoiseWell((0, 0), 1.0, 1.0)
    with pytest.raises(ValueError, match=r"p_WC must be finite with shape \(\.\.\., 3\)"):
        field.sigma([1.0, 2.0])


@pytest.mark.parametrize(
    "args, kwargs, error, match",
    [
        ((np.zeros((4, 4), bool), 1.0, 0), {}, TypeError, "uint8 or float"),
        ((np.zeros((4, 4, 2)), 1.0, 0), {}, ValueError, r"shape \(H, W\)"),
        ((FLAT, -1.0, 0), {}, ValueError, "sigma must be a finite number >= 0"),
        ((FLAT, 1.0, 0), {"poisson_gain": 0.0}, ValueError, "poisson_gain must be > 0"),
        ((FLAT, 1.0, None), {}, ValueError, "seed"),
    ],
)
def test_bad_noise_arguments(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        add_image_noise(*args, **kwargs)


def test_averaging_reduces_sigma_as_one_over_sqrt_n():
    # Eq. (1.5): the residual of the mean of N frames at one pose is sigma / sqrt(N).
    rng = np.random.default_rng(7)
    truth = np.tile(np.linspace(20, 230, 256), (128, 1))
    sigma = 10.0
    measured = {}
    for n in (1, 4, 16, 64):
        frames = [add_image_noise(truth, sigma, rng, quantize=False) for _ in range(n)]
        measured[n] = float((average_images(frames) - truth).std())
    print("\nresidual sigma vs N:", {n: round(v, 3) for n, v in measured.items()})
    for n, s in measured.items():
        assert s == pytest.approx(averaged_sigma(sigma, n), rel=0.03)
    assert_allclose([measured[n] * np.sqrt(n) for n in measured], sigma, rtol=0.03)


def test_average_images_inputs():
    a = np.zeros((3, 4), np.uint8)
    b = np.full((3, 4), 255, np.uint8)
    assert_allclose(average_images([a, b]), 127.5)  # float, not re-quantised
    assert_allclose(average_images(np.stack([a, b, b])), 170.0)
    with pytest.raises(ValueError, match="at least one frame"):
        average_images([])
    with pytest.raises(ValueError, match="same shape"):
        average_images([a, np.zeros((4, 3))])
    with pytest.raises(TypeError, match="uint8 or float"):
        average_images([a.astype(bool)])


def test_pictures_needed():
    assert pictures_needed(10.0, 5.0) == 4
    assert pictures_needed(10.0, 3.0) == 12  # (10/3)^2 = 11.1 -> 12
    assert pictures_needed(0.3, 0.1) == 9  # no round-off to 10
    assert pictures_needed(2.0, 5.0) == 1  # already below the target: one picture
    assert pictures_needed(0.0, 1.0) == 1
    for bad in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="sigma_target must be a finite number > 0"):
            pictures_needed(5.0, bad)
    with pytest.raises(ValueError, match="sigma must be a finite number >= 0"):
        pictures_needed(-1.0, 1.0)
    with pytest.raises(ValueError, match="integer >= 1"):
        averaged_sigma(1.0, 0)
