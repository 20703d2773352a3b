"""Pixel-area integration (vsdrake.vision.supersampling) and the silhouette centre, against analytic images.

Independent computation: a sphere is ray-cast analytically through the virtual camera's rays
(exact hit test, Lambertian shading under a headlight that a centroid of the colour score
would be biased by), binned into sensor pixels, and the silhouette centre is compared with
the projection of the sphere's centre (StereoCamera.project). No renderer is involved.
"""

import numpy as np
import pytest

from vsdrake.camera import ZED2
from vsdrake.vision import (
    bin_window,
    marker_window_half_size,
    silhouette_center,
    sphere_image_centre_offset,
    window_geometry,
)
from vsdrake.vision.supersampling import virtual_rays

RHO = 0.006  # marker radius (m)


def _sphere_image(rays, centre, background=(150.0, 150.0, 150.0)):
    """RGB of each ray: a pure red Lambertian sphere (headlight along +z) over a grey background."""
    d = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    dp = d @ centre
    disc = dp**2 - centre @ centre + RHO**2
    hit = disc > 0
    t = dp - np.sqrt(np.where(hit, disc, 0.0))
    normal_z = (t * d[:, 2] - centre[2]) / RHO
    shade = np.clip(-normal_z, 0.0, 1.0)
    img = np.tile(np.asarray(background, float), (len(d), 1))
    img[hit] = np.column_stack([255 * shade[hit], np.zeros(hit.sum()), np.zeros(hit.sum())])
    return img


def _sensor_window(centre, k):
    u, v = ZED2.f_u * centre[0] / centre[2] + ZED2.c_u, ZED2.f_v * centre[1] / centre[2] + ZED2.c_v
    half = marker_window_half_size(ZED2, centre[2], 2 * RHO)
    g = window_geometry(ZED2, u + 0.37, v - 0.41, half, k)  # a window centred off the marker
    virtual = _sphere_image(virtual_rays(g.R_LV, g.size, g.focal), centre).reshape(g.size, g.size, 3)
    window = bin_window(g, virtual)
    return g, window, (u, v)


def test_every_pixel_gets_about_k_squared_samples():
    for k in (2, 3, 5):
        g = window_geometry(ZED2, 1500.2, 200.7, 10, k)
        assert g.width == g.height == 21
        assert g.counts.min() >= k * k and g.counts.max() <= 2 * k * k


def test_binning_a_constant_image_returns_it():
    g = window_geometry(ZED2, 300.0, 900.0, 8, 3)
    out = bin_window(g, np.full((g.size, g.size, 3), 77.0))
    np.testing.assert_allclose(out, 77.0, atol=1e-12)


def test_window_is_clipped_to_the_image_and_rejects_outside():
    g = window_geometry(ZED2, 2.0, 1079.0, 8, 2)
    assert (g.x0, g.y0) == (0, 1071) and g.width == 11 and g.height == 9
    with pytest.raises(ValueError, match="outside"):
        window_geometry(ZED2, -50.0, 500.0, 8, 2)
    with pytest.raises(ValueError, match="samples_per_pixel"):
        window_geometry(ZED2, 500.0, 500.0, 8, 0)


@pytest.mark.parametrize("k, tol", [(5, 0.015), (8, 0.012)])
def test_silhouette_centre_of_an_integrated_sphere_is_its_projection(k, tol):
    rng = np.random.default_rng(11)
    errors = []
    for _ in range(40):
        z = rng.uniform(1.2, 2.4)
        centre = np.array([rng.uniform(-0.5, 0.5) * z, rng.uniform(-0.3, 0.3) * z, z])
        g, window, (u, v) = _sensor_window(centre, k)
        radius = ZED2.f_u * RHO / z
        found = silhouette_center(window, "red", u - g.x0 + 0.6, v - g.y0 - 0.5, radius)
        uf, vf = found[0] + g.x0, found[1] + g.y0
        du, dv = sphere_image_centre_offset(ZED2, uf, vf, z, 2 * RHO)
        errors.append([uf - du - u, vf - dv - v])
    errors = np.array(errors)
    rms = np.sqrt(np.mean(errors**2, axis=0))
    # Area centroid of a disc sampled by k x k rays per pixel: measured 0.011 / 0.013 px (u / v) at
    # k = 5 and 0.0065 / 0.011 px at k = 8 (~0.06 px / k); the per-coordinate goal is 0.05 px.
    assert np.all(rms <= tol), rms
    assert np.all(np.abs(errors.mean(axis=0)) <= 0.005)  # no bias


def test_point_sampling_is_the_floor_that_integration_removes():
    # k = 1 (one ray per pixel, like the renderer): the silhouette is a 0/1 pattern and the
    # centroid error is ~0.08 px RMS (docs/errata.md V10); integration over 5 x 5 cuts it >= 4x.
    rng = np.random.default_rng(3)
    err = {1: [], 5: []}
    for _ in range(40):
        z = rng.uniform(1.6, 2.1)
        centre = np.array([rng.uniform(-0.3, 0.3) * z, rng.uniform(-0.2, 0.2) * z, z])
        for k in err:
            g, window, (u, v) = _sensor_window(centre, k)
            found = silhouette_center(window, "red", u - g.x0, v - g.y0, ZED2.f_u * RHO / z)
            err[k].append(np.hypot(found[0] + g.x0 - u, found[1] + g.y0 - v))
    rms = {k: float(np.sqrt(np.mean(np.square(e)))) for k, e in err.items()}
    assert 0.04 <= rms[1] <= 0.2, rms
    assert rms[5] <= rms[1] / 4, rms


def test_sphere_centre_offset_is_second_order_and_radial():
    du, dv = sphere_image_centre_offset(ZED2, ZED2.c_u + 300, ZED2.c_v, 1.9, 0.012)
    # f tan(theta) sec^2(theta) alpha^2 with tan(theta) = 300 / f_u, alpha = 0.006 / D
    t = 300 / ZED2.f_u
    alpha = np.arcsin(0.006 / (1.9 * np.sqrt(1 + t * t)))
    assert du == pytest.approx(ZED2.f_u * t * (1 + t * t) * alpha**2, rel=0.02)
    assert abs(dv) < 1e-12 and 0.002 < du < 0.006
    assert sphere_image_centre_offset(ZED2, ZED2.c_u, ZED2.c_v, 1.9, 0.012) == (0.0, 0.0)


def test_supersample_is_refused_for_model_features_and_bad_values():
    from vsdrake.diagrams.rendered_features import check_feature_options
    from vsdrake.systems.vision import SupersampledStereoWindows

    with pytest.raises(ValueError, match="supersample apply to features='rendered' only"):
        check_feature_options("model", None, None, 5)
    with pytest.raises(ValueError, match="samples_per_pixel must be an integer >= 2"):
        SupersampledStereoWindows(ZED2, ((None, None), (None, None)), 3, samples_per_pixel=1)


def _with_arm(rays, centre, direction, arm_radius=0.002, length=0.04, albedo=230.0):
    """The sphere image plus a grey Lambertian cylinder (headlight) from the sphere's centre along ``direction``."""
    img = _sphere_image(rays, centre)
    d = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    a = direction / np.linalg.norm(direction)
    b = d @ a
    dc = d @ centre
    s = np.clip((b * dc - a @ centre) / np.maximum(1 - b**2, 1e-12), 0.0, length)  # closest point on the arm
    t = dc + s * b
    closest = t[:, None] * d - (centre + s[:, None] * a)
    on_arm = np.linalg.norm(closest, axis=1) < arm_radius
    hit_sphere = (dc**2 - centre @ centre + RHO**2) > 0  # the sphere hides the arm's root
    normal = closest / np.maximum(np.linalg.norm(closest, axis=1, keepdims=True), 1e-12)
    grey = albedo * np.clip(-normal[:, 2], 0.0, 1.0)  # dark at the arm's rims, bright on its ridge
    show = on_arm & ~hit_sphere
    img[show] = grey[show, None]
    return img


def test_sphere_fit_resists_a_shaded_arm_that_biases_the_centroid():
    from vsdrake.vision import sphere_silhouette_fit

    rng = np.random.default_rng(5)
    err_fit, err_centroid = [], []
    for _ in range(25):
        z = rng.uniform(1.5, 2.2)
        centre = np.array([rng.uniform(-0.4, 0.4) * z, rng.uniform(-0.25, 0.25) * z, z])
        u, v = ZED2.f_u * centre[0] / z + ZED2.c_u, ZED2.f_v * centre[1] / z + ZED2.c_v
        g = window_geometry(ZED2, u, v, marker_window_half_size(ZED2, z, 2 * RHO), 5)
        arm = np.array(
            [np.cos(rng.uniform(0, 2 * np.pi)), np.sin(rng.uniform(0, 2 * np.pi)), 0.3]
        )  # away from the camera
        virtual = _with_arm(virtual_rays(g.R_LV, g.size, g.focal), centre, arm).reshape(g.size, g.size, 3)
        window = bin_window(g, virtual)
        c = silhouette_center(window, "red", u - g.x0, v - g.y0, ZED2.f_u * RHO / z, margin=2.5)
        err_centroid.append(np.hypot(c[0] + g.x0 - u, c[1] + g.y0 - v))
        # the fit works in the window's own pixel frame: shift the camera's principal point with it
        from dataclasses import replace

        cam = replace(ZED2, c_u=ZED2.c_u - g.x0, c_v=ZED2.c_v - g.y0)
        f = sphere_silhouette_fit(window, "red", c[0], c[1], z, cam, 2 * RHO)
        err_fit.append(np.hypot(f[0] + g.x0 - u, f[1] + g.y0 - v))
    rms_fit, rms_centroid = (float(np.sqrt(np.mean(np.square(e)))) for e in (err_fit, err_centroid))
    print(f"\nwith an arm: sphere fit {rms_fit:.4f} px, centroid {rms_centroid:.4f} px (2-D RMS)")
    # Measured (seed 5): centroid 0.35 px, sphere fit 0.06 px. A shaded 4 mm arm with black rims is
    # harsher than the rendered arms (tests/vision/test_detection_bias.py: 0.01-0.02 px there).
    assert rms_centroid >= 0.2
    assert rms_fit <= 0.08 and rms_fit <= rms_centroid / 4


@pytest.mark.parametrize("camera", [ZED2, ZED2.scaled(960, 540)])
def test_fast_sphere_model_is_bit_equal_to_the_formula(camera):
    """The sphere fit's model with its exact shortcuts (whole pixels and sub-samples decided by their cosine,
    arccos on the edge ramp only; ~10x faster) returns the formula's numbers to the last bit: near and far
    markers, anywhere in the image, starts up to 2 px off, and a sub-pixel marker (the formula's own path)."""
    from vsdrake.vision.detection import _sphere_coverage_model, _SphereCoverageModel

    rng = np.random.default_rng(7)
    for trial in range(25):
        depth = rng.uniform(0.5, 2.5) if trial else 400.0  # trial 0: a 0.02 px marker
        r_px = camera.f_u * 0.006 / depth
        u0, v0 = rng.uniform(0.05, 0.95) * camera.width, rng.uniform(0.05, 0.95) * camera.height
        h = int(np.ceil(r_px + 5))
        yy, xx = np.mgrid[int(v0) - h : int(v0) + h + 1, int(u0) - h : int(u0) + h + 1].astype(float)
        model = _SphereCoverageModel(xx.ravel(), yy.ravel(), camera, depth, 0.006)
        for u, v in zip(u0 + rng.uniform(-2, 2, 4), v0 + rng.uniform(-2, 2, 4)):
            exact = _sphere_coverage_model(u, v, xx.ravel(), yy.ravel(), camera, depth, 0.006)
            np.testing.assert_array_equal(model(u, v), exact)
