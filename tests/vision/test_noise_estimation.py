"""Noise-level estimation (Algorithm 1, Chen, Zhu & Heng 2015) against the truth and side by side
with skimage.restoration.estimate_sigma, on skimage's bundled natural images and on a rendered
scene image (issue "Vision": relative error <= 10 % for sigma >= 5, mean signed bias reported,
goal: better than skimage on most (image, sigma) cases)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from vsdrake.vision import algorithm1_sigma, estimate_noise_sigma, noise_eigenvalues, pictures_needed

SIGMAS = (1, 2, 5, 10, 20, 40)
NATURAL = ("camera", "astronaut", "coffee", "chelsea")  # bundled in the scikit-image wheel


def _skimage():
    """scikit-image (a test extra; its estimate_sigma needs PyWavelets): the bundled images and the peer."""
    pytest.importorskip("pywt")
    data = pytest.importorskip("skimage.data")
    restoration = pytest.importorskip("skimage.restoration")
    return data, restoration.estimate_sigma


def _images(nominal_render):
    data, _ = _skimage()
    imgs = {name: getattr(data, name)() for name in NATURAL}
    imgs["rendered scene"] = nominal_render.left  # 1920 x 1080 VTK render of the cell
    return imgs


def _skimage_sigma(x):
    _, estimate_sigma = _skimage()
    return float(estimate_sigma(x, channel_axis=-1 if x.ndim == 3 else None, average_sigmas=True))


@pytest.fixture(scope="module")
def comparison(nominal_render):
    """Rows (image, sigma, ours, literal Algorithm 1, skimage) with Gaussian noise added in float
    (no clipping or rounding, so the truth is exactly sigma)."""
    rng = np.random.default_rng(11)
    rows = []
    for name, img in _images(nominal_render).items():
        for sigma in SIGMAS:
            x = img.astype(float) + rng.normal(0.0, sigma, img.shape)
            rows.append(
                (name, sigma, estimate_noise_sigma(x), estimate_noise_sigma(x, weak_texture=False), _skimage_sigma(x))
            )
    return rows


def test_relative_error_and_bias_against_skimage(comparison):
    print("\nimage            sigma   vsdrake (err %)   Alg. 1 as printed   skimage (err %)")
    for name, s, ours, lit, sk in comparison:
        print(
            f"{name:15s} {s:5g} {ours:9.3f} ({100 * (ours - s) / s:+6.1f}) {lit:9.3f} ({100 * (lit - s) / s:+6.1f})"
            f" {sk:9.3f} ({100 * (sk - s) / s:+6.1f})"
        )
    rel = {
        k: np.array([(r[i] - r[1]) / r[1] for r in comparison if r[1] >= 5])
        for k, i in (("ours", 2), ("lit", 3), ("sk", 4))
    }
    bias = {k: 100 * v.mean() for k, v in rel.items()}
    wins = sum(abs(r[2] - r[1]) < abs(r[4] - r[1]) for r in comparison)
    print(
        f"sigma >= 5: max |rel. error| vsdrake {100 * np.abs(rel['ours']).max():.1f} %, Algorithm 1 as printed "
        f"{100 * np.abs(rel['lit']).max():.1f} %, skimage {100 * np.abs(rel['sk']).max():.1f} %; mean signed bias "
        f"vsdrake {bias['ours']:+.2f} %, Algorithm 1 as printed {bias['lit']:+.2f} %, skimage {bias['sk']:+.2f} %"
    )
    print(f"vsdrake closer to the truth than skimage in {wins} of {len(comparison)} (image, sigma) cases")
    assert np.abs(rel["ours"]).max() <= 0.10  # the requirement, sigma >= 5
    assert abs(bias["ours"]) <= 3.0
    assert wins > len(comparison) / 2  # the goal
    # Algorithm 1 exactly as printed fails the requirement on textured images (errata V4).
    assert np.abs(rel["lit"]).max() > 0.10


def test_low_noise_levels_are_reported(comparison):
    # sigma = 1, 2: the images' own grain and texture dominate (no requirement; numbers shown above).
    for name, s, ours, lit, sk in comparison:
        if s < 5 and name == "rendered scene":  # a render has no grain: accurate even at sigma = 1
            assert ours == pytest.approx(s, rel=0.15)


def test_uint8_grey_colour_and_float_inputs_agree():
    data, _ = _skimage()
    rng = np.random.default_rng(3)
    img = 30 + 0.75 * data.astronaut()  # keep clear of 0 and 255: clipping would shrink the noise
    noisy = np.clip(np.rint(img + rng.normal(0, 10, img.shape)), 0, 255)
    as_uint8, as_float = noisy.astype(np.uint8), noisy.astype(np.float64)
    assert estimate_noise_sigma(as_uint8) == pytest.approx(estimate_noise_sigma(as_float), rel=1e-5)
    # Units follow the data: an image scaled to [0, 1] gives sigma / 255.
    assert estimate_noise_sigma(as_float / 255) == pytest.approx(estimate_noise_sigma(as_float) / 255, rel=1e-4)
    per_channel = estimate_noise_sigma(as_float, average=False)
    assert per_channel.shape == (3,)
    assert_allclose(per_channel, 10, rtol=0.1)
    assert estimate_noise_sigma(as_float) == pytest.approx(per_channel.mean())
    rgba = np.dstack([as_uint8, np.full(img.shape[:2], 255, np.uint8)])
    assert estimate_noise_sigma(rgba) == pytest.approx(estimate_noise_sigma(as_uint8))
    assert estimate_noise_sigma(as_float, channels="joint") == pytest.approx(10, rel=0.1)
    grey = as_float[..., 1]
    assert estimate_noise_sigma(grey) == pytest.approx(10, rel=0.1)
    # The stride subsamples patches without biasing the estimate.
    assert estimate_noise_sigma(grey, stride=1) == pytest.approx(estimate_noise_sigma(grey, stride=4), rel=0.05)


def test_algorithm1_on_pure_noise_and_its_median_rule():
    rng = np.random.default_rng(0)
    x = rng.normal(0, 7.0, (400, 400))
    lam = noise_eigenvalues(x, patch_size=7, stride=1)
    assert lam.shape == (49,) and np.all(np.diff(lam) >= 0)
    assert algorithm1_sigma(lam) == pytest.approx(7.0, rel=0.02)
    # Step 7 is the "as many above as below" median test: a spectrum of 40 equal noise
    # eigenvalues and 9 large signal ones returns the noise level exactly.
    assert algorithm1_sigma(np.r_[np.full(40, 4.0), np.linspace(50, 500, 9)]) == pytest.approx(2.0)
    assert estimate_noise_sigma(x) == pytest.approx(7.0, rel=0.03)
    assert estimate_noise_sigma(np.zeros((64, 64))) == 0.0


@pytest.mark.parametrize(
    "image, error, match",
    [
        (np.zeros((64, 64), bool), TypeError, "dtype bool"),
        (np.zeros((64, 64), complex), TypeError, "dtype complex"),
        (np.zeros((64, 64, 2)), ValueError, r"grey \(H, W\) or colour"),
        (np.zeros((4, 64, 64, 3)), ValueError, r"grey \(H, W\) or colour"),
        (np.full((64, 64), np.nan), ValueError, "non-finite"),
        (np.zeros((5, 64)), ValueError, "smaller than one 7 x 7 patch"),
        (np.zeros((12, 12)), ValueError, "only .* patches for 49 dimensions"),
    ],
)
def test_bad_images_are_rejected(image, error, match):
    with pytest.raises(error, match=match):
        estimate_noise_sigma(image)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"patch_size": 1}, "patch_size must be an integer >= 2"),
        ({"stride": 0}, "stride must be an integer >= 1"),
        ({"channels": "mean"}, r"channels must be one of \['joint', 'separate'\]"),
    ],
)
def test_bad_options_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        estimate_noise_sigma(np.zeros((64, 64)), **kwargs)


def test_pictures_needed_from_the_estimate(nominal_render):
    # Section 2.3: N^C = ceil((sigma_a / sigma_target)^2) from the estimated sigma of one frame.
    rng = np.random.default_rng(8)
    noisy = np.clip(nominal_render.left + rng.normal(0, 12.0, nominal_render.left.shape), 0, 255)
    sigma_a = estimate_noise_sigma(noisy)
    assert sigma_a == pytest.approx(12.0, rel=0.05)
    assert pictures_needed(sigma_a, 3.0) in (15, 16, 17)  # (12 / 3)^2 = 16 with the true sigma
