"""Synthetic images: anti-aliased, seeded, with the exposure's motion."""

import numpy as np
import pytest

from labkit.vision import Camera, DotGrid, projected_spot_centroids, render, spot_coverage, target_pose

CAM = Camera.pal()
SPOT = DotGrid.single_spot(0.01)


def _moments(weights):
    v, u = np.mgrid[: weights.shape[0], : weights.shape[1]]
    m0 = weights.sum()
    return m0, np.array([(weights * u).sum() / m0, (weights * v).sum() / m0])


def test_coverage_area_and_centroid_are_exact_for_a_frontal_spot():
    pose = target_pose(0.5, offset=(0.0123, -0.0071))
    cov = spot_coverage(CAM, SPOT, pose, supersample=8).astype(np.float64)
    area, c = _moments(cov)
    radius_px = CAM.fx * SPOT.radius / 0.5
    assert area == pytest.approx(np.pi * radius_px**2, rel=2e-3)
    np.testing.assert_allclose(c, CAM.project_object(SPOT.centres(), pose)[0], atol=5e-3)


def test_tilted_spot_centroid_is_the_area_centroid_of_its_image():
    pose = target_pose(0.5, tilt=0.7, tilt_axis=0.4, offset=(0.03, 0.02))
    cov = spot_coverage(CAM, SPOT, pose, supersample=8).astype(np.float64)
    _, c = _moments(cov)
    np.testing.assert_allclose(c, projected_spot_centroids(CAM, SPOT, pose)[0], atol=5e-3)


def test_dark_and_bright_polarity_and_grey_levels():
    pose = target_pose(0.5)
    dark = render(CAM, SPOT, pose, white=200, black=40)
    bright = render(CAM, SPOT, pose, white=200, black=40, polarity="bright")
    u, v = np.rint(dark.centres[0]).astype(int)
    assert dark.image[v, u] == 40 and dark.image[0, 0] == 200
    assert bright.image[v, u] == 200 and bright.image[0, 0] == 40


def test_noise_is_seeded_and_has_the_requested_spread():
    pose = target_pose(0.5)
    a = render(CAM, SPOT, pose, rng=np.random.default_rng(5), noise=2.0).image
    b = render(CAM, SPOT, pose, rng=np.random.default_rng(5), noise=2.0).image
    np.testing.assert_array_equal(a, b)
    assert np.std(a[:100, :100].astype(float)) == pytest.approx(2.0, rel=0.05)
    with pytest.raises(TypeError, match="Generator"):
        render(CAM, SPOT, pose, noise=1.0)


def test_motion_smears_the_spot_along_the_image_velocity():
    pose = target_pose(0.5)
    v, T = 0.25, 0.02  # m/s along x, s: 0.25 * 0.02 / 0.5 * 960 = 9.6 px of smear
    still = 220 - render(CAM, SPOT, pose).image.astype(float)
    moving = 220 - render(CAM, SPOT, pose, velocity=[v, 0, 0, 0, 0, 0], exposure=T).image.astype(float)
    smear = CAM.fx * v * T / 0.5

    def var_u(img):
        u = np.arange(img.shape[1])
        w = img.sum(axis=0)
        mean = (w * u).sum() / w.sum()
        return (w * (u - mean) ** 2).sum() / w.sum()

    # A box of length L convolved in adds L²/12 to the variance along the motion.
    assert var_u(moving) - var_u(still) == pytest.approx(smear**2 / 12, rel=0.05)
    # The camera moves +x, so the still spot moves -x in the image: over the exposure
    # it was to the right of where it is at the time stamp.
    assert _moments(moving)[1][0] - _moments(still)[1][0] == pytest.approx(CAM.fx * v * T / 0.5 / 2, abs=0.05)


def test_truth_and_visibility_of_a_partial_view():
    frame = render(CAM, DotGrid(), target_pose(0.5, offset=(0.19, 0.0)))
    assert frame.inside.sum() < 25 and frame.inside.any()
    assert np.isfinite(frame.centres).all()


def test_bad_arguments():
    with pytest.raises(ValueError, match="polarity"):
        render(CAM, SPOT, target_pose(0.5), polarity="grey")
    with pytest.raises(ValueError, match=">= 0"):
        render(CAM, SPOT, target_pose(0.5), blur=-1)
    with pytest.raises(ValueError, match="spacing"):
        DotGrid(5, 5, spacing=0.01, diameter=0.02)


def test_render_checks_its_scalars_by_name():
    cam, spot, pose = Camera.pal(), DotGrid.single_spot(), target_pose(0.5, 0.3)
    nan = float("nan")
    for kwargs, message in [
        (dict(noise=nan, rng=np.random.default_rng(0)), "noise must be finite"),
        (dict(blur=nan), "blur must be finite"),
        (dict(exposure=nan, velocity=[1, 0, 0, 0, 0, 0]), "exposure must be finite"),
        (dict(illumination=(1,)), "illumination must be"),
        (dict(illumination=(-1.5, 0.6)), "unlit or negative"),
        (dict(white=300), "8-bit grey levels"),
        (dict(supersample=2.7), "supersample must be an integer"),
        (dict(polarity="grey"), "polarity"),
    ]:
        with pytest.raises((TypeError, ValueError), match=message):
            render(cam, spot, pose, **kwargs)


def test_a_strong_but_positive_illumination_gradient_is_allowed():
    # Darker on the right: 1 - 1.8 * 0.5 = 0.1 at the right edge, still lit.
    frame = render(Camera.pal(), DotGrid.single_spot(), target_pose(0.5, 0.3), illumination=(-1.8, 0.0))
    assert frame.image[:, -1].mean() < 0.2 * frame.image[:, 0].mean()

