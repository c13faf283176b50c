"""Grid detection: accuracy against the truth, order over many poses, clear failures."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit.vision import (
    Camera,
    DotGrid,
    GridNotFound,
    correct_centroids,
    detect_grid,
    grid_rotations,
    order_grid,
    crop_to_target,
    random_target_pose,
    render,
    target_pose,
    tilt_of,
)

CAM = Camera.pal()
GRID = DotGrid()  # 5×5, 20 mm spacing, 10 mm spots: 19 px across at 0.5 m


def _match(points, truth, shape):
    """``points`` re-ordered to ``truth``'s numbering, and the rotation used, when the
    detected order is the truth's up to one of the grid's rotations; else None."""
    for rot in grid_rotations(shape):
        if np.abs(points - truth[rot]).max() < 1.0:
            inv = np.empty_like(rot)
            inv[rot] = np.arange(len(rot))
            return points[inv]
    return None


def _view(rng, camera, target, max_tilt, distance=(0.4, 0.7), margin=12):
    """A random pose with the whole grid in view, and the crop of the frame holding it."""
    while True:
        pose = random_target_pose(rng, rng.uniform(*distance), max_tilt, 0.06)
        ring = target.boundaries(32).reshape(-1, 3)
        uv = camera.project_object(ring, pose)
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        if (lo >= 1).all() and hi[0] < camera.width - 1 and hi[1] < camera.height - 1:
            x0, y0 = np.maximum(np.floor(lo).astype(int) - margin, 0)
            x1 = min(int(hi[0]) + margin, camera.width)
            y1 = min(int(hi[1]) + margin, camera.height)
            return pose, camera.crop(x0, y0, x1 - x0, y1 - y0), np.array([x0, y0])


def test_centroid_accuracy_without_and_with_the_projected_centre_correction():
    # The accuracy conditions: 768×576, noise σ = 2 grey levels, blur σ = 0.8 px,
    # spots of about 19 px, tilts up to 45°.
    rng = np.random.default_rng(2026)
    obj = GRID.centres()
    raw, corrected = [], []
    for _ in range(16):
        pose = random_target_pose(rng, 0.5, np.radians(45), 0.03)
        frame = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8, supersample=8)
        assert frame.inside.all()
        points = detect_grid(frame.image, (5, 5))
        # The correction needs only a pose estimate: solvePnP on the raw centroids, in
        # whichever of the grid's rotations detect_grid returned (the template is
        # symmetric, so every one gives the same correction).
        ok, rvec, tvec = cv2.solvePnP(obj, points, CAM.K, CAM.dist_coeffs)
        est = np.eye(4)
        est[:3, :3], est[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
        fixed = correct_centroids(points, CAM, GRID, est)
        raw.append(_match(points, frame.centres, (5, 5)) - frame.centres)
        corrected.append(_match(fixed, frame.centres, (5, 5)) - frame.centres)
    rms = lambda e: float(np.sqrt(np.mean(np.sum(np.concatenate(e) ** 2, axis=1))))  # noqa: E731
    assert rms(raw) <= 0.06
    assert rms(corrected) <= 0.02
    # The correction is needed: the raw error is mostly the bias it removes.
    assert rms(raw) > 1.5 * rms(corrected)


def test_never_a_wrongly_ordered_grid_over_1000_poses():
    rng = np.random.default_rng(50)
    found = wrong = 0
    tilts = []
    for _ in range(1000):
        pose, crop, origin = _view(rng, CAM, GRID, np.radians(50))
        frame = render(crop, GRID, pose, rng=rng, noise=2.0, blur=0.8, supersample=2)
        try:
            points = detect_grid(frame.image, (5, 5))
        except GridNotFound:
            continue
        found += 1
        tilts.append(tilt_of(pose))
        if _match(points, frame.centres, (5, 5)) is None:
            wrong += 1
    assert wrong == 0
    assert found >= 990
    assert max(tilts) > np.radians(48)


@pytest.mark.parametrize("shape", [(4, 6), (6, 4), (3, 7), (2, 2), (2, 5)])
def test_rectangular_and_small_grids_come_in_row_order(shape):
    rng = np.random.default_rng(sum(shape))
    target = DotGrid(*shape, spacing=0.02, diameter=0.01)
    for _ in range(40):
        pose, crop, _ = _view(rng, CAM, target, np.radians(45))
        frame = render(crop, target, pose, rng=rng, noise=2.0, blur=0.8, supersample=2)
        points = detect_grid(frame.image, shape)
        assert _match(points, frame.centres, shape) is not None


def test_the_documented_first_spot_and_row_direction():
    frame = render(CAM, GRID, target_pose(0.5, roll=0.2))
    points = detect_grid(frame.image)
    np.testing.assert_allclose(points, frame.centres, atol=0.1)  # no rotation needed
    # Turned by a quarter turn the same rule picks the spot nearest the top-left.
    turned = render(CAM, GRID, target_pose(0.5, roll=0.2 + np.pi / 2))
    p = detect_grid(turned.image)
    assert np.argmin(turned.centres.sum(axis=1)) == np.argmin(
        np.linalg.norm(turned.centres - p[0], axis=1))
    # ... and its first row runs along the top, to the right (screen clockwise from
    # the first spot): the row direction is the image's u, the column direction its v.
    row, col = p[1] - p[0], p[5] - p[0]
    assert row[0] > abs(row[1]) and col[1] > abs(col[0])
    assert row[0] * col[1] - row[1] * col[0] > 0  # not mirrored
    rot = next((r for r in grid_rotations((5, 5)) if np.abs(p - turned.centres[r]).max() < 0.1), None)
    assert rot is not None


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    rows=st.integers(2, 7), cols=st.integers(2, 7),
    tilt=st.floats(0, 1.0), axis=st.floats(0, 6.3), roll=st.floats(0, 6.3),
    seed=st.integers(0, 2**31 - 1),
)
def test_order_grid_recovers_any_projected_grid_from_shuffled_points(rows, cols, tilt, axis, roll, seed):
    target = DotGrid(rows, cols, 0.02, 0.01)
    truth = CAM.project_object(target.centres(), target_pose(0.6, tilt, axis, roll))
    rng = np.random.default_rng(seed)
    noisy = truth + rng.normal(0, 0.05, truth.shape)
    perm = rng.permutation(len(truth))
    order = order_grid(noisy[perm], (rows, cols))
    assert _match(noisy[perm][order], truth, (rows, cols)) is not None


def _hide(image, point, radius=14):
    img = image.copy()
    cv2.circle(img, tuple(int(round(c)) for c in point), radius, 220, -1)
    return img


def test_a_hidden_spot_gives_a_reason_with_the_count():
    frame = render(CAM, GRID, target_pose(0.5, tilt=0.3))
    with pytest.raises(GridNotFound, match="found 24 spots") as info:
        detect_grid(_hide(frame.image, frame.centres[12]))
    assert info.value.n_spots == 24 and info.value.expected == 25


def test_a_wrong_shape_is_refused_not_forced():
    frame = render(CAM, GRID, target_pose(0.5, tilt=0.3))
    with pytest.raises(GridNotFound, match="do not form a 4x6 grid"):
        detect_grid(frame.image, (4, 6))
    with pytest.raises(GridNotFound, match="too few"):
        detect_grid(frame.image, (6, 6))


def test_extra_blobs_off_the_grid_are_ignored():
    frame = render(CAM, GRID, target_pose(0.5, tilt=0.3))
    img = frame.image.copy()
    cv2.circle(img, (40, 40), 9, 30, -1)          # a spot far away
    cv2.circle(img, (700, 500), 3, 30, -1)        # a speck
    mid = (frame.centres[0] + frame.centres[6]) / 2  # in the middle of a cell
    cv2.circle(img, tuple(int(round(c)) for c in mid), 4, 30, -1)
    points = detect_grid(img)
    assert _match(points, frame.centres, (5, 5)) is not None


def test_an_extra_blob_on_a_grid_node_is_an_error_not_a_guess():
    frame = render(CAM, GRID, target_pose(0.5))
    img = _hide(frame.image, frame.centres[7])
    # Two blobs share node 7 where one spot was.
    for dx in (-6, 6):
        cv2.circle(img, (int(frame.centres[7][0]) + dx, int(frame.centres[7][1])), 4, 30, -1)
    with pytest.raises(GridNotFound, match="same grid node"):
        detect_grid(img)


def test_a_grid_partly_outside_the_image_is_not_found():
    frame = render(CAM, GRID, target_pose(0.5, offset=(0.17, 0.0)))
    assert not frame.inside.all()
    with pytest.raises(GridNotFound, match="image border|too few"):
        detect_grid(frame.image)


def test_saturated_and_blank_images_say_so():
    for value in (0, 255):
        with pytest.raises(GridNotFound, match="no contrast"):
            detect_grid(np.full((576, 768), value, np.uint8))


def test_bad_shapes_and_images():
    img = np.full((100, 100), 200, np.uint8)
    with pytest.raises(ValueError, match="at least 2"):
        detect_grid(img, (1, 5))
    with pytest.raises(TypeError, match="shape rows must be an integer"):
        detect_grid(img, (2.5, 5))
    with pytest.raises(TypeError, match="rows, cols"):
        detect_grid(img, 5)
    with pytest.raises(TypeError, match="uint8"):
        detect_grid(img.astype(np.int32))


def test_homography_residual_tells_a_projected_grid_from_a_bent_one():
    from labkit.vision.grid import homography_residual, lattice

    nodes = lattice(5, 5)
    truth = CAM.project_object(GRID.centres(), target_pose(0.5, 0.6, 1.0, 0.3))
    assert homography_residual(truth, nodes) < 1e-6
    bent = truth.copy()
    bent[12] += [3.0, 0.0]  # one spot 3 px off: about 0.08 of a 38 px cell
    assert homography_residual(bent, nodes) > 0.03


def test_bright_grids_distorted_lenses_small_spots_and_odd_image_sizes():
    rng = np.random.default_rng(11)
    # White spots on black.
    frame = render(CAM, GRID, target_pose(0.5, 0.4, 1.0, 0.2), rng=rng, noise=2.0, blur=0.8, polarity="bright")
    assert _match(detect_grid(frame.image, polarity="bright"), frame.centres, (5, 5)) is not None
    # A lens with strong barrel distortion, the grid near a corner of the image.
    lens = Camera(960.0, 960.0, 383.5, 287.5, dist=(-0.3, 0.1, 0.0, 0.0, 0.0))
    pose = target_pose(0.5, 0.3, 2.0, 0.5, offset=(-0.11, -0.07))
    frame = render(lens, GRID, pose, rng=rng, noise=2.0, blur=0.8)
    points = _match(detect_grid(frame.image), frame.centres, (5, 5))
    assert points is not None
    from labkit.vision import projected_spot_centroids
    assert np.abs(points - projected_spot_centroids(lens, GRID, pose)).max() < 0.1
    # Spots of 8 px need a smaller shrink factor.
    far = target_pose(1.2, 0.3)
    frame = render(CAM, GRID, far, rng=rng, noise=2.0, blur=0.8)
    assert _match(detect_grid(frame.image, downsample=2), frame.centres, (5, 5)) is not None
    # An image whose size is not a multiple of the shrink factor.
    odd = Camera(960.0, 960.0, 320.0, 240.0, 641, 483)
    frame = render(odd, GRID, target_pose(0.5, 0.2, offset=(0.08, 0.05)), rng=rng, noise=2.0, blur=0.8)
    assert _match(detect_grid(frame.image), frame.centres, (5, 5)) is not None


def _blob_at_node(shape, node, radius=9):
    """A frontal grid and a spot-sized blob where lattice node ``node`` (row, col),
    outside the grid, would be."""
    target = DotGrid(*shape, 0.02, 0.01)
    pose = target_pose(0.5, 0.0, 0.0, 0.1)
    frame = render(CAM, target, pose)
    x = (node[1] - (shape[1] - 1) / 2) * target.spacing
    y = (node[0] - (shape[0] - 1) / 2) * target.spacing
    e = CAM.project_object([[x, y, 0.0]], pose)[0]
    img = frame.image.copy()
    cv2.circle(img, (int(round(e[0])), int(round(e[1]))), radius, 30, -1, cv2.LINE_AA)
    return frame, img


@pytest.mark.parametrize("shape, node", [((2, 4), (0, -1)), ((3, 3), (-1, -1))])
def test_a_blob_at_a_node_next_to_a_small_grid_is_an_error_not_a_wrong_order(shape, node):
    # The blob and the grid without one of its corner spots make a grid as good as the
    # true one: the answer must say so, not pick one.
    frame, img = _blob_at_node(shape, node)
    with pytest.raises(GridNotFound, match="ambiguous"):
        detect_grid(img, shape)


@pytest.mark.parametrize("shape", [(2, 4), (3, 3), (2, 6), (3, 5), (5, 5)])
def test_extra_blobs_around_the_outline_never_give_a_wrong_order(shape):
    rng = np.random.default_rng(sum(shape) + 100)
    rows, cols = shape
    big = DotGrid(rows + 4, cols + 4, 0.02, 0.01)  # the grid with two more nodes on each side
    rr, cc = np.divmod(np.arange(big.n), cols + 4)
    inner = (rr >= 2) & (rr < rows + 2) & (cc >= 2) & (cc < cols + 2)
    ring = np.flatnonzero(~inner & (rr >= 1) & (rr <= rows + 2) & (cc >= 1) & (cc <= cols + 2))
    ok = 0
    for _ in range(120):
        pose = target_pose(0.6, rng.uniform(0, np.radians(60)), rng.uniform(0, 6.3), rng.uniform(0, 6.3))
        nodes = CAM.project_object(big.centres(), pose)
        truth = nodes[inner]
        n_extra = rng.integers(1, 3)
        extra = nodes[rng.choice(ring, n_extra, replace=False)] + rng.normal(0, 3.0, (n_extra, 2))
        pts = np.vstack([truth + rng.normal(0, 0.05, truth.shape), extra])
        pts = pts[rng.permutation(len(pts))]
        try:
            order = order_grid(pts, shape)
        except GridNotFound:
            continue
        assert _match(pts[order], truth, shape) is not None
        ok += 1
    assert ok >= 20  # not by refusing everything


def test_a_spot_next_to_the_outline_does_not_hide_the_reason():
    frame = render(CAM, GRID, target_pose(0.5, 0.3, 0.2, 0.1), rng=np.random.default_rng(0), noise=2, blur=0.8)
    c = frame.centres.reshape(5, 5, 2)
    # A blob one spacing beyond the top-right corner, along the diagonal: the grid is
    # still found (the fit is retried without it).
    img = frame.image.copy()
    p = c[0, 4] + (c[0, 4] - c[0, 3]) + (c[0, 4] - c[1, 4])
    cv2.circle(img, (int(p[0]), int(p[1])), 9, 30, -1, cv2.LINE_AA)
    assert _match(detect_grid(img), frame.centres, (5, 5)) is not None
    # 24 spots and a far blob: too few spots, and where the blob is.
    img = _hide(frame.image, frame.centres[12])
    cv2.circle(img, (40, 40), 9, 30, -1)
    with pytest.raises(GridNotFound, match=r"too few spots: 24 .*blob\(s\) at \(40, 40\)"):
        detect_grid(img)


def test_a_partly_hidden_or_touched_spot_is_refused_not_returned_biased():
    frame = render(CAM, GRID, target_pose(0.5, 0.3, 0.2, 0.1), rng=np.random.default_rng(0), noise=2, blur=0.8)
    c = frame.centres[12]
    # A white occluder covering about a fifth of spot 12 (its centroid 2 px off).
    hidden = frame.image.copy()
    cv2.circle(hidden, (int(c[0] + 16), int(c[1])), 12, 220, -1, cv2.LINE_AA)
    # A 3 px blob touching it (centroid 1.3 px off).
    touched = frame.image.copy()
    cv2.circle(touched, (int(c[0] + 12), int(c[1])), 3, 30, -1, cv2.LINE_AA)
    for img in (hidden, touched):
        with pytest.raises(GridNotFound, match="(unlike the others|lopsided)") as err:
            detect_grid(img)
        assert np.abs(_named_spot(err.value) - c).max() <= 3


@pytest.mark.parametrize("seed", range(6))
def test_a_small_blob_pulling_a_spot_half_a_pixel_is_refused_as_lopsided(seed):
    # A 2 px blob at the edge of a spot of a tilted grid: area and roundness stay
    # within their tolerances, the centroid moves 0.5 px or more, the shape gives it away.
    rng = np.random.default_rng(seed)
    frame = render(CAM, GRID, target_pose(0.5, 0.6, 0.3 + seed, 0.2), rng=rng, noise=2, blur=0.8)
    points = _match(detect_grid(frame.image), frame.centres, (5, 5))
    c = frame.centres[12]
    touched = frame.image.copy()
    cv2.circle(touched, (int(c[0] + 11), int(c[1])), 2, 30, -1, cv2.LINE_AA)
    assert points is not None
    with pytest.raises(GridNotFound, match="is lopsided for the view") as err:
        detect_grid(touched)
    assert np.abs(_named_spot(err.value) - c).max() <= 2


def _named_spot(error):
    """The spot position a GridNotFound names, px."""
    import re

    u, v = re.search(r"the spot at \((\d+), (\d+)\)", str(error)).groups()
    return np.array([float(u), float(v)])


def test_not_finite_points_are_refused_by_name():
    truth = CAM.project_object(GRID.centres(), target_pose(0.5))
    truth[3] = np.nan
    with pytest.raises(ValueError, match="finite.*rows \\[3\\]"):
        order_grid(truth, (5, 5))


def test_noise_only_says_too_few_spots_without_warnings():
    import warnings

    img = np.random.default_rng(1).integers(0, 256, (576, 768)).astype(np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(GridNotFound, match="too few spots"):
            detect_grid(img)


def test_noisy_clean_grids_are_not_refused_as_lopsided():
    # At noise 8 every spot's shape is noisier, alike: the test is relative to the grid's
    # median, so clean grids still pass.
    rng = np.random.default_rng(8)
    for _ in range(20):
        pose = random_target_pose(rng, rng.uniform(0.4, 0.7), np.radians(50), 0.03)
        crop = crop_to_target(CAM, GRID, pose)
        frame = render(crop, GRID, pose, rng=rng, noise=8.0, blur=0.8)
        assert _match(detect_grid(frame.image), frame.centres, (5, 5)) is not None


def test_a_blob_near_a_node_never_leaves_a_spot_half_a_pixel_off():
    # 120 random views, a blob of 2 to 5 px radius within a quarter cell of a random
    # node: the grid is either refused or every point is within 0.5 px of its spot's
    # ideal centroid (before the lopsidedness test, 34 of these 120 were returned with a
    # point 0.5 to 1.3 px off).
    from labkit.vision import projected_spot_centroids

    rng = np.random.default_rng(1)
    refused = returned = 0
    for _ in range(120):
        pose = random_target_pose(rng, 0.5, np.radians(40), 0.03)
        frame = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8)
        img = frame.image.copy()
        c = frame.centres[rng.integers(25)]
        spacing = np.sort(np.linalg.norm(frame.centres - c, axis=1))[1]
        p = c + rng.uniform(-0.25, 0.25, 2) * spacing
        radius = int(rng.integers(2, 6))
        cv2.circle(img, tuple(int(round(x * 16)) for x in p), radius * 16, 30, -1, cv2.LINE_AA, shift=4)
        try:
            points = detect_grid(img)
        except GridNotFound:
            refused += 1
            continue
        returned += 1
        ideal = projected_spot_centroids(CAM, GRID, pose)
        error = min(np.linalg.norm(points - ideal[r], axis=1).max() for r in grid_rotations((5, 5)))
        assert error <= 0.5
    assert refused > 0 and returned > 0


def test_a_reference_orders_the_compiled_grid_as_the_python_path_does():
    from labkit import vision as _vision

    camera, grid = _vision.Camera.pal(), _vision.DotGrid()
    rng = np.random.default_rng(21)
    for roll in np.radians([0.0, 44.0, 46.0, 100.0, 181.0, -89.0]):
        pose = _vision.target_pose(0.5, 0.2, roll=roll)
        frame = _vision.render(camera, grid, pose, rng=rng, noise=2.0)
        reference = camera.project_object(grid.centres(), pose)
        fast = _vision.detect_grid(frame.image, (5, 5), reference=reference)
        slow = _vision.grid_spots(frame.image, (5, 5), reference=reference).centroids
        np.testing.assert_allclose(fast, slow, atol=1e-9)
        # Numbered like the reference: each spot next to its own projection.
        assert np.abs(fast - reference).max() < 0.5
