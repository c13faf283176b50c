"""detect_target: any layout found in rendered (synthetic) images, in the target's order
up to its symmetries, or a documented error; never a wrong order; then tracked.

The truth is each frame's projected spot centres (``Frame.centres``, from
``Camera.project_object``). Whether an answer's order is right is checked here without
the library's symmetry group: the permutation that takes the truth to the answer must
be a rotation of the layout (a proper rotation, fitted by least squares, that puts
every spot on a spot of its own diameter).
"""

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.distance import cdist

from labkit import vision
from labkit.vision import (
    Camera,
    DotGrid,
    DotTarget,
    GridNotFound,
    SpotTracker,
    TargetNotFound,
    detect_target,
    random_target_pose,
    render,
    target_pose,
    target_spots,
    twist_motion,
)

CAM = Camera.pal()
RING = DotTarget.square_ring()
FOUR = DotTarget.four_dots()
MARKED = DotTarget.marked_grid()
LAYOUTS = {"ring of 12": RING, "four dots": FOUR, "marked 5x5": MARKED, "5x5 grid": DotGrid(),
           "4x6 grid": DotGrid(4, 6)}
#: Distance of each layout, m: about a third of the image's width (ViSP's 12 cm square
#: further off).
DISTANCE = {"four dots": 1.2}
MAX_TILT = np.radians(35.0)
#: Largest distance, px, of a detected point from its spot's projected centre: the
#: centroid's projected-centre bias at 35° of tilt (largest for the marked grid's large
#: spot) and the noise's (0.02 px). Measured over 100 seeded poses per layout: at most
#: 0.08 px (ring), 0.06 px (four dots), 0.16 px (marked grid).
POINT_TOLERANCE = 0.25


def _rotation_of_layout(target, perm) -> bool:
    """Whether spot ``perm[k]`` being reported as spot ``k`` is a rotation of the layout:
    the least-squares proper rotation (Kabsch) taking spot ``k`` to spot ``perm[k]``
    about the centroid leaves every spot within a micrometre, on a spot of its diameter."""
    rel = target.positions - target.positions.mean(axis=0)
    a, b = rel, rel[perm]
    u, _, vt = np.linalg.svd(b.T @ a)
    R = u @ np.diag([1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return bool(np.abs(a @ R.T - b).max() < 1e-6 and (target.diameters[perm] == target.diameters).all())


def _permutation(points, truth, tol=POINT_TOLERANCE):
    """``perm`` with ``points[k]`` within ``tol`` of ``truth[perm[k]]``, or None."""
    d = cdist(points, truth)
    perm = d.argmin(axis=1)
    if len(set(perm)) != len(truth) or d[np.arange(len(points)), perm].max() > tol:
        return None
    return perm


def _frames(name, count, seed):
    target = LAYOUTS[name]
    rng = np.random.default_rng(seed)
    for _ in range(count):
        pose = random_target_pose(rng, DISTANCE.get(name, 0.5), MAX_TILT)
        yield target, render(CAM, target, pose, rng=rng, noise=2.0, blur=0.8)


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_each_layout_is_found_in_its_order_across_random_poses(name):
    for target, frame in _frames(name, 15, seed=11):
        points = detect_target(frame.image, target)
        perm = _permutation(points, frame.centres)
        assert perm is not None, "a point is off its spot's centre"
        assert _rotation_of_layout(target, perm), "the order is not a rotation of the layout"
        if name == "marked 5x5":
            np.testing.assert_array_equal(perm, np.arange(target.n))  # its large spot tells every spot


@pytest.mark.parametrize("name", ["ring of 12", "four dots"])
def test_the_rotation_returned_starts_nearest_the_top_left(name):
    """Among the layout's rotations (found here by brute force over the truth), the one
    whose spot 0 has the smallest u + v, away from ties."""
    for target, frame in _frames(name, 10, seed=12):
        points = detect_target(frame.image, target)
        candidates = [p for p in _all_permutations_by_rotation(target)]
        firsts = sorted(frame.centres[p[0]].sum() for p in candidates)
        if firsts[1] - firsts[0] < 2.0:
            continue  # a tie within noise: either may come
        best = min(candidates, key=lambda p: frame.centres[p[0]].sum())
        np.testing.assert_allclose(points, frame.centres[best], atol=POINT_TOLERANCE)


def _all_permutations_by_rotation(target):
    """The layout's rotations, tried as cyclic shifts of its border order (these layouts
    are numbered round their outline, n/4 spots a side)."""
    n = target.n
    return [np.roll(np.arange(n), -k * n // 4) for k in range(4)]


def test_a_reference_picks_the_rotation_nearest_it():
    target, frame = next(_frames("ring of 12", 1, seed=13))
    for k in range(4):
        shift = np.roll(np.arange(12), -3 * k)
        reference = frame.centres[shift] + 1.0  # a pixel off: a previous frame
        points = detect_target(frame.image, target, reference=reference)
        np.testing.assert_allclose(points, frame.centres[shift], atol=POINT_TOLERANCE)
    partial = frame.centres[np.roll(np.arange(12), -3)].copy()
    partial[1:] = np.nan  # one spot known is enough
    np.testing.assert_allclose(detect_target(frame.image, target, reference=partial),
                               frame.centres[np.roll(np.arange(12), -3)], atol=POINT_TOLERANCE)


def test_the_batched_homographies_are_opencvs():
    from labkit.vision.target_detect import _frames

    rng = np.random.default_rng(26)
    src = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) + rng.normal(0, 0.1, (4, 2))
    dst = rng.uniform(0, 500, (50, 4, 2))
    H = _frames(dst) @ np.linalg.inv(_frames(src))
    for h, d in zip(H, dst):
        ref = cv2.getPerspectiveTransform(src.astype(np.float32), d.astype(np.float32))
        np.testing.assert_allclose(h / h[2, 2], ref / ref[2, 2], rtol=1e-4, atol=1e-6 * np.abs(ref).max())


def test_a_grid_is_found_by_detect_grid():
    target, frame = next(_frames("4x6 grid", 1, seed=14))
    np.testing.assert_array_equal(detect_target(frame.image, target), vision.detect_grid(frame.image, (4, 6)))
    spots = target_spots(frame.image, target)
    np.testing.assert_array_equal(spots.centroids, vision.grid_spots(frame.image, (4, 6)).centroids)
    with pytest.raises(TargetNotFound) as info:
        detect_target(np.full((200, 200), 200, np.uint8), target)
    assert isinstance(info.value, GridNotFound) and info.value.expected == 24


def test_a_grid_given_spot_by_spot_is_found_as_detect_grid_finds_it():
    """The hypothesis path on a grid's layout (a DotTarget, not a DotGrid) agrees with
    the grid detector, up to the grid's rotations."""
    grid = DotGrid()
    same = DotTarget(grid.positions, grid.diameter)
    for _, frame in _frames("5x5 grid", 5, seed=25):
        points = detect_target(frame.image, same)
        by_grid = vision.detect_grid(frame.image)
        assert min(np.abs(points - by_grid[p]).max() for p in vision.grid_rotations((5, 5))) < 1e-9


def test_white_spots_on_black_are_found_with_bright_polarity():
    pose = target_pose(0.5, 0.4, 1.1, 0.6)
    frame = render(CAM, MARKED, pose, rng=np.random.default_rng(27), noise=2.0, blur=0.8, polarity="bright")
    np.testing.assert_allclose(detect_target(frame.image, MARKED, "bright"), frame.centres, atol=POINT_TOLERANCE)
    with pytest.raises(TargetNotFound):
        detect_target(frame.image, MARKED, "dark")


def test_target_spots_carry_each_spots_size():
    target, frame = next(_frames("marked 5x5", 1, seed=15))
    spots = target_spots(frame.image, target)
    np.testing.assert_allclose(spots.centroids, frame.centres, atol=POINT_TOLERANCE)
    assert spots.areas[0] > 2 * np.median(spots.areas[1:])  # the large spot, first


def test_a_mirrored_view_is_refused():
    """A layout with no mirror symmetry seen mirrored (the back of a transparency):
    no rotation explains it, so no answer."""
    target = DotTarget.marked_grid(marks=((0, 1),))
    frame = render(CAM, target, target_pose(0.5, 0.2, 0.3, 0.4), rng=np.random.default_rng(16), noise=2.0, blur=0.8)
    assert _permutation(detect_target(frame.image, target), frame.centres) is not None
    with pytest.raises(TargetNotFound):
        detect_target(np.ascontiguousarray(frame.image[:, ::-1]), target)


def test_too_few_spots_and_blank_images_are_errors():
    target, frame = next(_frames("ring of 12", 1, seed=17))
    image = frame.image.copy()
    u, v = np.rint(frame.centres[5]).astype(int)
    image[v - 15:v + 16, u - 15:u + 16] = 220  # one spot painted over
    with pytest.raises(TargetNotFound, match="too few spots"):
        detect_target(image, target)
    with pytest.raises(TargetNotFound):
        detect_target(np.full((120, 160), 220, np.uint8), MARKED)


def test_a_layout_with_no_four_spots_in_convex_position_is_refused():
    with pytest.raises(ValueError, match="no four in convex position"):
        detect_target(np.full((120, 160), 220, np.uint8), DotTarget([[0.0, 0.0], [0.05, 0.0], [0.0, 0.05]]))
    with pytest.raises(ValueError, match="no four in convex position"):
        detect_target(np.full((120, 160), 220, np.uint8), DotTarget([[0.0, 0.0], [0.03, 0.0], [0.06, 0.0],
                                                                     [0.09, 0.0]]))


# --- clutter ------------------------------------------------------------------------


def _cluttered(frame, target, distance, rng, count=10):
    """The frame with ``count`` dark round blobs added around the target (2.5 px to 1.5
    times a spot's image radius, clear of the spots by 4 px), blurred as the optics."""
    image = frame.image.copy()
    radius = CAM.fx * target.radii.min() / distance
    big = CAM.fx * target.radii.max() / distance
    lo, hi = frame.centres.min(axis=0) - 60, frame.centres.max(axis=0) + 60
    placed = 0
    for _ in range(1000):
        p, r = rng.uniform(lo, hi), rng.uniform(2.5, 1.5 * radius)
        if placed == count or np.min(np.linalg.norm(frame.centres - p, axis=1)) < big * 1.2 + r + 4:
            if placed == count:
                break
            continue
        cv2.circle(image, tuple(int(round(x * 16)) for x in p), int(round(r * 16)), 30, -1, cv2.LINE_AA, 4)
        placed += 1
    return cv2.GaussianBlur(image, (0, 0), 0.8)


@pytest.mark.parametrize("name, found_at_least", [("ring of 12", 0.9), ("marked 5x5", 0.9), ("four dots", 0.0)])
def test_clutter_never_gives_a_wrong_order(name, found_at_least):
    rng = np.random.default_rng(18)
    found = 0
    frames = list(_frames(name, 25, seed=19))
    for target, frame in frames:
        image = _cluttered(frame, target, DISTANCE.get(name, 0.5), rng)
        try:
            points = detect_target(image, target)
        except TargetNotFound:
            continue
        perm = _permutation(points, frame.centres)
        assert perm is not None and _rotation_of_layout(target, perm), "a wrong answer among clutter"
        found += 1
    assert found >= found_at_least * len(frames)


def test_four_dots_among_other_blobs_are_ambiguous():
    target, frame = next(_frames("four dots", 1, seed=20))
    image = _cluttered(frame, target, 1.2, np.random.default_rng(21), count=3)
    with pytest.raises(TargetNotFound, match="ambiguous"):
        detect_target(image, target)


def test_two_copies_of_a_layout_are_ambiguous():
    target, frame = next(_frames("ring of 12", 1, seed=22))
    twice = np.minimum(frame.image, np.roll(frame.image, 200, axis=1))
    with pytest.raises(TargetNotFound, match="ambiguous"):
        detect_target(twice, target)


# --- fuzz ---------------------------------------------------------------------------


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(image=hnp.arrays(np.uint8, st.tuples(st.integers(16, 96), st.integers(16, 96))),
       name=st.sampled_from(["ring of 12", "four dots", "marked 5x5"]), polarity=st.sampled_from(["dark", "bright"]))
def test_arbitrary_images_give_only_the_documented_error(image, name, polarity):
    try:
        points = detect_target(image, LAYOUTS[name], polarity, downsample=2)
    except TargetNotFound:
        return
    assert points.shape == (LAYOUTS[name].n, 2) and np.isfinite(points).all()


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), blobs=st.integers(0, 30))
def test_random_blobs_give_only_the_documented_error(seed, blobs):
    rng = np.random.default_rng(seed)
    image = np.full((200, 260), 220, np.uint8)
    for _ in range(blobs):
        centre = tuple(int(x) for x in rng.uniform(0, [260, 200]))
        cv2.circle(image, centre, int(rng.integers(2, 12)), int(rng.integers(0, 120)), -1, cv2.LINE_AA)
    for target in (RING, MARKED, FOUR):
        try:
            points = detect_target(image, target)
        except TargetNotFound:
            continue
        assert points.shape == (target.n, 2)


# --- tracking -----------------------------------------------------------------------


def test_a_detected_ring_is_tracked_through_a_rendered_motion():
    """Detected once, then followed by SpotTracker frame by frame (the camera moving and
    turning): every spot tracked, each within POINT_TOLERANCE of its projected centre,
    in the order detection gave."""
    rng = np.random.default_rng(23)
    pose = target_pose(0.5, 0.3, 0.5, 0.2)
    velocity = np.array([0.01, -0.008, 0.005, 0.02, 0.015, 0.1])  # m/s and rad/s: up to 2.3 px a frame
    dt = 0.04
    frame = render(CAM, RING, pose, rng=rng, noise=2.0, blur=0.8)
    points = detect_target(frame.image, RING)
    perm = _permutation(points, frame.centres)
    assert perm is not None and _rotation_of_layout(RING, perm)
    tracker = SpotTracker("dark")
    update = tracker.start(frame.image, points)
    assert update.tracked.all()
    for _ in range(25):
        pose = twist_motion(pose, velocity, dt)
        frame = render(CAM, RING, pose, rng=rng, noise=2.0, blur=0.8)
        update = tracker.update(frame.image)
        assert update.tracked.all(), [e for e in update.events]
        np.testing.assert_allclose(update.points, frame.centres[perm], atol=POINT_TOLERANCE)


def test_mixed_sizes_are_tracked_each_at_its_own_size():
    rng = np.random.default_rng(24)
    pose = target_pose(0.5, 0.2, 0.1, 0.3)
    velocity = np.array([-0.02, 0.01, 0.0, 0.0, 0.04, -0.15])  # up to 1.4 px a frame
    frame = render(CAM, MARKED, pose, rng=rng, noise=2.0, blur=0.8)
    tracker = SpotTracker()
    tracker.start(frame.image, detect_target(frame.image, MARKED))
    for _ in range(15):
        pose = twist_motion(pose, velocity, 0.04)
        frame = render(CAM, MARKED, pose, rng=rng, noise=2.0, blur=0.8)
        update = tracker.update(frame.image)
        assert update.tracked.all()
        np.testing.assert_allclose(update.points, frame.centres, atol=POINT_TOLERANCE)
    radii = tracker.radii
    assert radii[0] / np.median(radii[1:]) == pytest.approx(1.6, rel=0.1)
