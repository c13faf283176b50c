"""Spot detection: subpixel centroids, area, roundness, polarity, bad input."""

import numpy as np
import pytest

from labkit.vision import (
    Camera,
    DotGrid,
    detect_grid,
    detect_spots,
    projected_spot_centroids,
    render,
    target_pose,
)

CAM = Camera.pal()
SPOT = DotGrid.single_spot(0.01)


def _single(pose, **kw):
    frame = render(CAM, SPOT, pose, **kw)
    spots = detect_spots(frame.image, kw.get("polarity", "dark"))
    assert len(spots) == 1
    return spots, projected_spot_centroids(CAM, SPOT, pose)[0]


@pytest.mark.parametrize("seed", range(5))
def test_centroid_is_subpixel_accurate_under_noise_and_blur(seed):
    rng = np.random.default_rng(seed)
    pose = target_pose(0.5, tilt=rng.uniform(0, 0.7), tilt_axis=rng.uniform(0, 6.3),
                       offset=rng.uniform(-0.05, 0.05, 2))
    spots, truth = _single(pose, rng=rng, noise=2.0, blur=0.8, supersample=8)
    assert np.linalg.norm(spots.centroids[0] - truth) < 0.05


def test_area_and_roundness_of_a_tilted_spot():
    tilt = 0.6
    spots, _ = _single(target_pose(0.5, tilt=tilt), supersample=8)
    radius_px = CAM.fx * SPOT.radius / 0.5
    assert spots.areas[0] == pytest.approx(np.pi * radius_px**2 * np.cos(tilt), rel=0.03)
    assert spots.roundness[0] == pytest.approx(np.cos(tilt), abs=0.02)
    # Blur and pixel size widen the second moments a little, so the contrast read
    # from them is a few per cent short.
    assert spots.contrast[0] == pytest.approx(220 - 30, rel=0.08)


def test_bright_spots_on_black():
    pose = target_pose(0.5, offset=(0.01, 0.02))
    spots, truth = _single(pose, polarity="bright", supersample=8)
    assert np.linalg.norm(spots.centroids[0] - truth) < 0.01
    # A dark-spot search of the same image finds no spot.
    assert len(detect_spots(render(CAM, SPOT, pose, polarity="bright").image, "dark")) == 0


def test_illumination_gradient_does_not_pull_the_centroid():
    pose = target_pose(0.5, tilt=0.3, offset=(0.06, 0.04))
    flat, truth = _single(pose, supersample=8)
    lit, _ = _single(pose, supersample=8, illumination=(0.6, -0.4))
    assert np.linalg.norm(lit.centroids[0] - truth) < 0.01
    assert np.linalg.norm(lit.centroids[0] - flat.centroids[0]) < 0.01


def test_dark_edge_line_of_a_sharpening_camera_is_ignored():
    # An undershoot darker than the spot just inside one side of its edge (as in the
    # ViSP photographs) must not pull the centroid towards it.
    pose = target_pose(0.5)
    frame = render(CAM, SPOT, pose, supersample=8)
    img = frame.image.copy()
    v, u = np.nonzero(img == 30)
    top = v <= v.min() + 1
    img[v[top], u[top]] = 0
    plain = detect_spots(frame.image).centroids[0]
    assert np.linalg.norm(detect_spots(img).centroids[0] - plain) < 0.02


def test_spot_cut_by_the_border_is_left_out_and_counted():
    # The second spot's centre lies 3 px inside the right edge, its disc partly out.
    frame = render(CAM, DotGrid(1, 2, 0.03, 0.01), target_pose(0.5, offset=(0.1837, 0.0)))
    assert frame.inside.tolist() == [True, False]
    spots = detect_spots(frame.image)
    assert len(spots) == 1 and spots.at_border == 1


@pytest.mark.parametrize("value", [0, 255, 128])
def test_blank_or_saturated_image_has_no_spots(value):
    spots = detect_spots(np.full((576, 768), value, np.uint8))
    assert len(spots) == 0 and spots.image_contrast == 0


def test_bad_images_raise_clear_errors():
    with pytest.raises(TypeError, match="uint8"):
        detect_spots(np.zeros((100, 100), np.float32))
    with pytest.raises(TypeError, match="numpy array"):
        detect_spots([[0, 1], [2, 3]])
    with pytest.raises(ValueError, match="2-D"):
        detect_spots(np.zeros((100, 100, 3), np.uint8))
    with pytest.raises(ValueError, match="empty"):
        detect_spots(np.zeros((0, 100), np.uint8))
    with pytest.raises(ValueError, match="polarity"):
        detect_spots(np.zeros((100, 100), np.uint8), "grey")
    with pytest.raises(ValueError, match="downsample"):
        detect_spots(np.zeros((100, 100), np.uint8), downsample=0)


@pytest.mark.parametrize("option, value, error", [
    ("downsample", 2.5, TypeError), ("downsample", True, TypeError), ("downsample", 4.0, TypeError), ("min_area", float("nan"), ValueError),
    ("min_area", -1.0, ValueError), ("max_area", 5.0, ValueError), ("min_roundness", 2.0, ValueError),
    ("min_roundness", "round", TypeError), ("margin", -5.0, ValueError), ("margin", float("inf"), ValueError),
])
def test_bad_options_raise_clear_errors(option, value, error):
    # max_area=5 is below the default min_area of 12 px².
    with pytest.raises(error, match=option):
        detect_spots(np.full((100, 100), 200, np.uint8), **{option: value})
    with pytest.raises(error, match=option):
        detect_grid(np.full((100, 100), 200, np.uint8), **{option: value})


def test_the_first_look_at_every_second_pixel_estimates_the_full_moments():
    from labkit.vision.moments import gather, moment_matrix, moments_from_sums

    rng = np.random.default_rng(11)
    R = 17
    for k in range(12):
        pose = target_pose(0.5, tilt=rng.uniform(0, 0.8), tilt_axis=rng.uniform(0, np.pi),
                           offset=tuple(rng.uniform(-0.05, 0.05, 2)))
        frame = render(CAM, SPOT, pose, rng=rng, noise=2.0, blur=0.8)
        # A window centre up to 2 px off the spot, as the shrunk image gives it.
        ic = np.rint(frame.centres + rng.uniform(-2, 2, (1, 2))).astype(np.intp)
        full, sub = gather(frame.image, ic, R), gather(frame.image, ic, R, 2)
        side = 2 * (R + 2) + 1
        # Every second pixel of every second row, the centre among them.
        np.testing.assert_array_equal(sub, full.reshape(side, side)[1::2, 1::2].reshape(1, -1))
        a = moments_from_sums(full @ moment_matrix(R), ic)
        b = moments_from_sums(sub @ moment_matrix(R, step=2), ic)
        assert np.abs(b.centroids - a.centroids).max() < 0.1
        assert np.sqrt(b.axes[0, 0]) == pytest.approx(np.sqrt(a.axes[0, 0]), abs=0.1)
        assert b.mass[0] == pytest.approx(a.mass[0], rel=0.03)
