"""The local threshold: blobs told from a background that changes across the image.

Scenes are rendered (:func:`labkit.vision.render`) with the light falling off towards
the template, so that the paper around it is darker than the spots are elsewhere: one
threshold for the whole image cannot separate the two, a threshold that follows the
local background can. The truth is the projection of the spots' edges
(:func:`labkit.vision.projected_spot_centroids`).
"""

import numpy as np
import pytest

from labkit.vision import (
    Camera,
    DotGrid,
    GridNotFound,
    _fast,
    detect_grid,
    detect_spots,
    grid_rotations,
    projected_spot_centroids,
    random_target_pose,
    render,
    target_pose,
)
from labkit.vision.spots import LOCAL_TILE

CAM = Camera.pal()
GRID = DotGrid()


def _shaded_scenes(seed, n, strength):
    """Grids anywhere in the view (wholly inside it), lit by a gradient of ``strength``
    (the brightness changes by that fraction of itself across the image) that darkens
    towards them."""
    rng = np.random.default_rng(seed)
    scenes = []
    while len(scenes) < n:
        pose = random_target_pose(rng, rng.uniform(0.5, 1.0), np.radians(35), 0.12)
        centre = CAM.project_object(np.zeros((1, 3)), pose)[0] - [CAM.width / 2, CAM.height / 2]
        away = -centre / (np.abs(centre).sum() + 1e-9) * strength * 0.999
        frame = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8, illumination=tuple(away))
        if frame.inside.all():
            scenes.append((frame.image, projected_spot_centroids(CAM, GRID, pose)))
    return scenes


def _found(scenes, **options):
    """How many grids are found, and the largest error of those found, px."""
    count, worst = 0, 0.0
    for image, truth in scenes:
        try:
            points = detect_grid(image, (5, 5), **options)
        except GridNotFound:
            continue
        count += 1
        # In the template's order, up to the quarter turns no image can tell apart.
        worst = max(worst, min(float(np.abs(points[perm] - truth).max()) for perm in grid_rotations((5, 5))))
    return count, worst


def test_a_template_in_the_shadow_of_a_brighter_scene_is_found_where_one_threshold_fails():
    scenes = _shaded_scenes(7, 20, 1.7)
    local, worst = _found(scenes)
    one, _ = _found(scenes, threshold="global")
    assert local == len(scenes)
    # Every grid found is the template's, in its order, to a tenth of a pixel.
    assert worst < 0.1
    # (The scenes are the hard case: one threshold loses most of them.)
    assert one <= 12


def test_an_evenly_lit_frame_gives_the_same_spots_with_either_threshold():
    rng = np.random.default_rng(3)
    for _ in range(6):
        pose = random_target_pose(rng, rng.uniform(0.4, 0.9), np.radians(40), 0.04)
        image = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8).image
        local, one = detect_spots(image), detect_spots(image, threshold="global")
        assert len(local) == len(one) == 25
        a = local.centroids[np.lexsort(local.centroids.T)]
        b = one.centroids[np.lexsort(one.centroids.T)]
        # Blobs only choose the measuring windows: the centroids are the same moments.
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_a_spot_wider_than_the_threshold_neighbourhood_is_one_blob():
    # The planar case close up: a spot 3 neighbourhoods across, whose inside has no
    # contrast of its own and takes its threshold from its edge's blocks.
    diameter_px = 3 * 3 * LOCAL_TILE
    single = DotGrid.single_spot(0.05)
    distance = CAM.fx * single.diameter / diameter_px
    frame = render(CAM, single, target_pose(distance), rng=np.random.default_rng(0), noise=2.0, blur=0.8)
    for threshold in ("local", "global"):
        spots = detect_spots(frame.image, threshold=threshold)
        assert len(spots) == 1
        np.testing.assert_allclose(spots.centroids[0], frame.centres[0], atol=0.05)
        assert spots.areas[0] == pytest.approx(np.pi * (diameter_px / 2) ** 2, rel=0.05)


def test_light_changing_smoothly_over_plain_paper_makes_no_spot():
    v, u = np.mgrid[0:576, 0:768]
    gentle = (120 + 60 * u / 767 * (0.5 + 0.5 * v / 575)).astype(np.uint8)
    steep = (40 + 200 * u / 767 * (0.5 + 0.5 * v / 575)).astype(np.uint8)
    for polarity in ("dark", "bright"):
        spots = detect_spots(gentle, polarity)
        # Less than the contrast of a spot across any block's neighbourhood: no level at all.
        assert len(spots) == 0 and spots.at_border == 0 and np.isnan(spots.threshold)
        # A steep one splits each neighbourhood in two; the halves are bands, not spots.
        assert len(detect_spots(steep, polarity)) == 0


def test_the_local_threshold_lies_between_the_spots_and_the_paper_around_them():
    scenes = _shaded_scenes(11, 4, 1.5)
    for image, truth in scenes:
        spots = detect_spots(image)
        # The median of the local levels: below the shaded paper, above the darkest spot.
        u, v = np.rint(truth).astype(int).T
        inside = (u > 0) & (v > 0) & (u < CAM.width) & (v < CAM.height)
        assert image[v[inside], u[inside]].max() < spots.threshold < 255


@pytest.mark.parametrize("polarity", ["dark", "bright"])
def test_the_compiled_and_the_reference_blobs_are_the_same_under_uneven_light(polarity):
    rng = np.random.default_rng(5)
    for strength in (0.0, 1.0, 1.8):
        pose = random_target_pose(rng, rng.uniform(0.5, 1.0), np.radians(35), 0.12)
        gx = strength * rng.uniform(-1, 1)
        image = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8, polarity=polarity,
                       illumination=(gx, (strength - abs(gx)) * 0.99)).image
        answers = []
        for enabled in (True, False):
            _fast.ENABLED = enabled
            try:
                answers.append(detect_spots(image, polarity))
            finally:
                _fast.ENABLED = True
        fast, ref = (s.take(np.lexsort(s.centroids.T)) for s in answers)
        assert len(fast) == len(ref) > 0
        np.testing.assert_allclose(fast.centroids, ref.centroids, atol=1e-3)
        assert (fast.at_border, fast.threshold) == (ref.at_border, ref.threshold)


@pytest.mark.parametrize("value, error", [("otsu", ValueError), (1, TypeError), (None, TypeError)])
def test_an_unknown_threshold_is_refused_by_name(value, error):
    image = np.full((64, 64), 200, np.uint8)
    with pytest.raises(error, match="threshold"):
        detect_spots(image, threshold=value)


def test_a_noisy_frame_is_not_cut_through_its_own_noise():
    """σ = 8 grey levels on a whole 768×576 frame with one spot: plain paper must not
    take a threshold of its own from the noise (it then falls apart into blobs and the
    spot's window grows); the local threshold is then as good as the global one."""
    from labkit import vision

    camera, spot = vision.Camera.pal(), vision.DotGrid.single_spot()
    rng = np.random.default_rng(0)
    errors = {"local": [], "global": []}
    for _ in range(20):
        pose = vision.target_pose(0.5, 0.0, 0.0, 0.0, tuple(rng.uniform(-0.05, 0.05, 2)))
        frame = vision.render(camera, spot, pose, rng=rng, noise=8.0, blur=0.8)
        for threshold, found in errors.items():
            spots = vision.detect_spots(frame.image, threshold=threshold)
            assert len(spots.centroids) == 1
            found.append(np.linalg.norm(spots.centroids[0] - frame.centres[0]))
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errors.items()}
    assert rms["local"] < 0.07 and rms["local"] <= 1.2 * rms["global"]
