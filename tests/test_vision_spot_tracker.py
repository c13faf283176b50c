"""SpotTracker: spots started from rough positions, followed, lost rather than off.

The headline test runs on a real sequence, ViSP's ``cube`` (a shared data set outside
the project, GPL-2.0-or-later, see its LICENSE.txt; the tests on it skip when it is
absent), against an independent per-frame measurement made with OpenCV alone. The
others render synthetic frames with :func:`labkit.vision.render`.
"""

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from labkit.vision import (
    Camera,
    DotGrid,
    SpotTracker,
    TrackUpdate,
    projected_spot_centroids,
    render,
    target_pose,
)
from datasets_for_tests import dataset, needs

CUBE, CUBE_MISSING = dataset("visp-images", "cube")
needs_cube = needs("visp-images", "cube")

#: The 12 white dots of the cube's top face in ``cube/image.0000.png``, px, clockwise
#: from the top left. Found once with ``cv2.SimpleBlobDetector`` (white blobs of 5 px²
#: or more) in the face's box, each refined by :func:`_otsu_centroid` below (the
#: detector had put one dot 2.5 px off), rounded to 0.1 px, and checked by eye: drawn
#: over a 6× enlargement of the frame, each cross sits on its dot's centre.
TOP_FACE = np.array([
    [193.0, 86.8], [208.8, 85.6], [224.2, 84.5], [239.8, 83.4], [241.0, 98.5], [242.1, 113.4],
    [243.2, 128.4], [227.7, 129.5], [212.1, 130.6], [196.3, 131.8], [195.1, 116.9], [194.1, 101.8],
])
CUBE_FRAMES = 80
#: Half-size, px, of the window the independent measurement thresholds: the dots'
#: radius (3.3 to 4.1 px) plus their largest motion between frames (2.2 px), with a
#: pixel to spare; their neighbours are 15 px away.
OTSU_HALF = 7


def _otsu_centroid(image, near):
    """An independent centroid of the bright dot nearest ``near``: Otsu's threshold in
    a window around it, the connected component nearest the window's centre, and the
    centroid of its pixels (OpenCV only). None if the component touches the window's
    edge or the window leaves the image."""
    u, v = (int(round(c)) for c in near)
    h = OTSU_HALF
    if u - h < 0 or v - h < 0 or u + h >= image.shape[1] or v + h >= image.shape[0]:
        return None
    patch = image[v - h:v + h + 1, u - h:u + h + 1]
    _, binary = cv2.threshold(patch, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    ys, xs = np.nonzero(labels)
    if not len(xs):
        return None
    k = labels[ys, xs][np.argmin((xs - h) ** 2 + (ys - h) ** 2)]
    x0, y0, w, hh = stats[k, :4]
    if x0 == 0 or y0 == 0 or x0 + w == 2 * h + 1 or y0 + hh == 2 * h + 1:
        return None
    m = cv2.moments((labels == k).astype(np.uint8), binaryImage=True)
    return np.array([u - h + m["m10"] / m["m00"], v - h + m["m01"] / m["m00"]])


@pytest.fixture(scope="module")
def cube():
    """The frames, and each frame's independent measurement of the 12 dots (NaN where
    it failed), each around the dot's measurement in the frame before."""
    frames = [cv2.imread(str(CUBE / f"image.{k:04d}.png"), cv2.IMREAD_GRAYSCALE) for k in range(CUBE_FRAMES)]
    assert all(f is not None and f.shape == (288, 384) for f in frames)
    ref = np.full((CUBE_FRAMES, 12, 2), np.nan)
    near = TOP_FACE.copy()
    for k, frame in enumerate(frames):
        for i in range(12):
            c = _otsu_centroid(frame, near[i])
            if c is not None:
                ref[k, i] = near[i] = c
    return frames, ref


@needs_cube
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cube_dots_followed_within_half_a_pixel_of_an_independent_measurement(cube, seed):
    frames, ref = cube
    # The reference itself sees every dot in every frame: they stay in view.
    assert np.isfinite(ref).all()
    clicks = TOP_FACE + np.random.default_rng(seed).uniform(-1.0, 1.0, TOP_FACE.shape)
    tracker = SpotTracker("bright")
    updates = [tracker.start(frames[0], clicks)] + [tracker.update(f) for f in frames[1:]]
    points = np.array([u.points for u in updates])
    tracked = np.array([u.tracked for u in updates])
    err = np.linalg.norm(points - ref, axis=2)
    assert (tracked & (err <= 0.5)).mean() >= 0.99
    # Never tracked while off.
    assert not (tracked & ~(err <= 2.0)).any()
    assert np.isnan(points[~tracked]).all()
    for u in updates:
        assert all(e.reason for e in u.events if e.kind == "lost")


@needs_cube
@pytest.mark.parametrize("stride, search", [(2, 4.0), (3, 4.0), (3, 8.0), (6, 8.0)])
def test_cube_dots_seen_every_few_frames_are_lost_rather_than_taken_for_others(cube, stride, search):
    # Every third frame the dots move by up to 8 px and their motion changes by up to
    # 6 px when the camera starts (more than their windows' radius: most are empty);
    # every sixth, by 16 and 13 px, about their spacing (15 px): a window may meet
    # another dot than its own. Followed through the first, lost in the second.
    frames, ref = cube
    keep = np.arange(0, CUBE_FRAMES, stride)
    tracker = SpotTracker("bright", search=search)
    updates = [tracker.start(frames[0], TOP_FACE)] + [tracker.update(frames[k]) for k in keep[1:]]
    tracked = np.array([u.tracked for u in updates])
    err = np.linalg.norm(np.array([u.points for u in updates]) - ref[keep], axis=2)
    assert not (tracked & ~(err <= 2.0)).any()
    assert (err[tracked] <= 0.5).all()
    if stride <= 3:
        assert tracked.all()


@needs_cube
def test_cube_clicks_3_px_off_find_the_same_dots(cube):
    frames, _ = cube
    exact = SpotTracker("bright").start(frames[0], TOP_FACE)
    rng = np.random.default_rng(3)
    angle = rng.uniform(0, 2 * np.pi, 12)
    rough = SpotTracker("bright").start(frames[0], TOP_FACE + 3.0 * np.stack([np.cos(angle), np.sin(angle)], 1))
    assert exact.tracked.all() and rough.tracked.all()
    np.testing.assert_allclose(rough.points, exact.points, atol=0.01)


# --- synthetic frames ----------------------------------------------------------------

CAM = Camera(fx=800.0, fy=800.0, cx=160.0, cy=120.0, width=320, height=240)
GRID = DotGrid(3, 3)  # 16 px spots, 40 px apart at 0.5 m


def _pose(k, start=(-0.01, 0.0), step=(0.0004, 0.0002)):
    return target_pose(0.5, 0.3, 0.4, 0.1 + 0.01 * k, (start[0] + step[0] * k, start[1] + step[1] * k))


def _frames(n, seed, **pose):
    rng = np.random.default_rng(seed)
    return [render(CAM, GRID, _pose(k, **pose), rng=rng, noise=2.0, blur=0.8) for k in range(n)]


def _ideal(frame, target=GRID):
    return projected_spot_centroids(CAM, target, frame.pose)


@pytest.fixture(scope="module")
def moving():
    return _frames(40, 7)


def test_follows_a_moving_tilted_grid_from_rough_positions(moving):
    rng = np.random.default_rng(1)
    tracker = SpotTracker("dark")
    first = tracker.start(moving[0].image, moving[0].centres + rng.uniform(-3, 3, (9, 2)))
    assert first.tracked.all() and [e.kind for e in first.events] == ["acquired"]
    err = []
    for frame in moving[1:]:
        update = tracker.update(frame.image)
        assert update.tracked.all() and not update.events and not update.detected
        err.append(update.points - _ideal(frame))
    err = np.linalg.norm(np.array(err), axis=2)
    assert np.sqrt(np.mean(err**2)) < 0.03 and err.max() < 0.1
    # Each window is sized from its spot: 8 px radius, plus the margin.
    np.testing.assert_allclose(tracker.radii, 8.0, atol=0.6)


def test_spots_of_two_sizes_each_get_a_window_of_their_own_size():
    small = DotGrid(1, 2, spacing=0.02, diameter=0.004)  # 6.4 px across at 0.5 m
    large = DotGrid.single_spot(0.03)  # 48 px across
    rng = np.random.default_rng(5)
    tracker = SpotTracker("dark")
    err = []
    for k in range(20):
        pa = target_pose(0.5, roll=0.02 * k, offset=(-0.03 + 0.0005 * k, 0.0))
        pb = target_pose(0.5, 0.2, offset=(0.04 - 0.0004 * k, 0.01))
        a, b = render(CAM, small, pa, blur=0.8), render(CAM, large, pb, blur=0.8)
        image = np.clip(np.minimum(a.image, b.image) + rng.normal(0, 2.0, a.image.shape), 0, 255).astype(np.uint8)
        truth = np.concatenate([projected_spot_centroids(CAM, small, pa), projected_spot_centroids(CAM, large, pb)])
        update = tracker.start(image, truth + 1.5) if k == 0 else tracker.update(image)
        assert update.tracked.all() and all(e.kind == "acquired" for e in update.events)
        err.append(np.linalg.norm(update.points - truth, axis=1))
    assert np.max(err) < 0.1
    radii = tracker.radii
    np.testing.assert_allclose(radii[:2], 3.2, atol=0.5)
    assert 22.0 < radii[2] < 25.0
    assert (tracker._radius[:2] < 7).all() and tracker._radius[2] > 24


def test_a_spot_leaving_the_image_is_lost_with_the_reason_and_never_off():
    frames = _frames(40, 11, start=(0.05, 0.0), step=(0.002, 0.0))
    tracker = SpotTracker("dark")
    tracker.start(frames[0].image, frames[0].centres)
    lost = {}
    for k, frame in enumerate(frames[1:], 1):
        update = tracker.update(frame.image)
        for e in update.events:
            assert e.kind == "lost"
            lost[e.spot] = e.reason
        ok = update.tracked
        assert frame.inside[ok].all()
        assert np.linalg.norm(update.points[ok] - _ideal(frame)[ok], axis=1).max(initial=0) < 0.1
        assert np.isnan(update.points[~ok]).all()
    # The right-hand column left, its windows first.
    assert {2, 5, 8} <= set(lost) and all(lost[i] == "its window left the image" for i in (2, 5, 8))


def _with_blob(image, centre, radius, level):
    """``image`` with a blurred disc of grey ``level`` painted at ``centre``, px."""
    mask = np.zeros(image.shape, np.float32)
    cv2.circle(mask, tuple(int(round(c * 16)) for c in centre), int(radius * 16), 1.0, -1, shift=4)
    mask = cv2.GaussianBlur(mask, (0, 0), 0.8)
    return (image * (1 - mask) + level * mask).astype(np.uint8)


@pytest.mark.parametrize("radius, direction", [(1.5, 0.0), (3.0, 1.0), (5.0, 2.5)])
def test_a_blob_creeping_onto_a_spot_loses_it_rather_than_pulling_it_off(moving, radius, direction):
    tracker = SpotTracker("dark")
    toward = np.array([np.cos(direction), np.sin(direction)])
    lost, err = [], []
    for k, frame in enumerate(moving):
        truth = _ideal(frame)
        # From 6 px clear of the spot's edge to over it, half a pixel a frame.
        image = _with_blob(frame.image, truth[4] + (14 + radius - 0.5 * k) * toward, radius, 25.0)
        update = tracker.start(image, truth) if k == 0 else tracker.update(image)
        lost += [e.reason for e in update.events if e.kind == "lost"]
        assert update.tracked[[0, 1, 2, 3, 5, 6, 7, 8]].all()
        if update.tracked[4]:
            err.append(np.linalg.norm(update.points[4] - truth[4]))
    assert lost and any(word in lost[0] for word in ("touching", "blob"))
    assert max(err) < 1.0


def test_an_edge_slowly_hiding_a_spot_loses_it_before_it_is_1_px_off(moving):
    tracker = SpotTracker("dark")
    y, x = np.mgrid[:CAM.height, :CAM.width]
    lost, err = [], []
    for k, frame in enumerate(moving):
        truth = _ideal(frame)
        # Paper (of the background's grey) sliding over spot 4, 0.3 px a frame.
        cover = np.clip(0.5 + (x - truth[4, 0]) - (12 - 0.3 * k), 0, 1)
        image = (frame.image * (1 - cover) + 220.0 * cover).astype(np.uint8)
        update = tracker.start(image, truth) if k == 0 else tracker.update(image)
        lost += [e.reason for e in update.events if e.kind == "lost"]
        if update.tracked[4]:
            err.append(np.linalg.norm(update.points[4] - truth[4]))
    assert lost and max(err) < 1.0


def test_a_hidden_spot_is_lost_then_recovered_where_the_others_say(moving):
    tracker = SpotTracker("dark")
    events = []
    for k, frame in enumerate(moving[:30]):
        truth = _ideal(frame)
        image = frame.image
        if 5 <= k < 15:  # spot 4 hidden: painted over with paper
            image = _with_blob(image, truth[4], 10.0, 220.0)
        update = tracker.start(image, truth) if k == 0 else tracker.update(image)
        events += [(k, e.kind, e.spot) for e in update.events]
        assert update.tracked[4] == (not 5 <= k < 15) or k == 15
        if update.tracked[4]:
            assert np.linalg.norm(update.points[4] - truth[4]) < 0.1
    assert events[1:] == [(5, "lost", 4), (15, "recovered", 4)]


def test_start_reports_what_it_could_not_take():
    frame = _frames(1, 3)[0]
    pts = np.concatenate([frame.centres[:2], [[10.0, 10.0], frame.centres[2], frame.centres[2] + 1, [-50.0, 0.0]]])
    update = SpotTracker("dark").start(frame.image, pts)
    assert update.tracked.tolist() == [True, True, False, False, False, False]
    reasons = {e.spot: e.reason for e in update.events if e.kind == "lost"}
    assert reasons[2].startswith("no spot within 4 px")
    # Two positions on one spot: neither can be told from the other.
    assert "lies within its window" in reasons[3] and "lies within its window" in reasons[4]
    assert reasons[5] == "its position is outside the image"


def test_errors():
    image = np.full((40, 50), 200, np.uint8)
    tracker = SpotTracker()
    with pytest.raises(RuntimeError, match="call start"):
        tracker.update(image)
    tracker.start(image, [[20.0, 20.0]])
    with pytest.raises(ValueError, match="image must be 50x40 px"):
        tracker.update(np.zeros((40, 60), np.uint8))
    with pytest.raises(ValueError, match="points must hold at least one"):
        tracker.start(image, np.zeros((0, 2)))
    with pytest.raises(ValueError, match="points may hold at most 1,000"):
        tracker.start(image, np.zeros((1001, 2)))
    with pytest.raises(TypeError, match="image must be 8-bit grey"):
        tracker.start(image.astype(float), [[1.0, 1.0]])
    with pytest.raises(TypeError, match="min_contrast must be a number"):
        SpotTracker(min_contrast="20")


# --- any image in, a TrackUpdate out -----------------------------------------------------

_START = _frames(1, 9)[0]
_images = st.one_of(
    hnp.arrays(np.uint8, (CAM.height, CAM.width), elements=st.integers(0, 255)),
    st.builds(lambda v: np.full((CAM.height, CAM.width), v, np.uint8), st.integers(0, 255)),
    st.builds(lambda s, k: np.clip(_START.image.astype(int) + np.random.default_rng(s).integers(-k, k + 1, _START.image.shape),
                                   0, 255).astype(np.uint8), st.integers(0, 99), st.integers(0, 255)),
    st.builds(lambda s: np.roll(_START.image, s, axis=(0, 1)), st.tuples(st.integers(-30, 30), st.integers(-30, 30))),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(images=st.lists(_images, min_size=1, max_size=4),
       offsets=hnp.arrays(np.float64, (9, 2), elements=st.floats(-6, 6)),
       polarity=st.sampled_from(["dark", "bright"]))
def test_any_images_after_a_start_give_a_track_update(images, offsets, polarity):
    tracker = SpotTracker(polarity)
    for update in [tracker.start(_START.image, _START.centres + offsets)] + [tracker.update(i) for i in images]:
        assert isinstance(update, TrackUpdate)
        assert update.points.shape == (9, 2) and update.tracked.shape == (9,)
        assert np.isfinite(update.points[update.tracked]).all() and np.isnan(update.points[~update.tracked]).all()


@settings(max_examples=60, deadline=None)
@given(image=hnp.arrays(np.uint8, st.tuples(st.integers(1, 30), st.integers(1, 30)), elements=st.integers(0, 255)),
       points=hnp.arrays(np.float64, st.tuples(st.integers(1, 5), st.just(2)), elements=st.floats(-40, 70)))
def test_any_small_image_and_positions_start_and_update(image, points):
    tracker = SpotTracker("bright", search=2.0, margin=1.0)
    for update in (tracker.start(image, points), tracker.update(image[::-1].copy())):
        assert update.points.shape == points.shape
        assert np.isnan(update.points[~update.tracked]).all()


@needs_cube
def test_a_start_too_far_from_a_dot_says_how_far_from_the_position_given(cube):
    frames, _ = cube
    tracker = SpotTracker("bright", search=4.0)
    update = tracker.start(frames[0], TOP_FACE + [4.5, 0.0])
    reasons = [e.reason for e in update.events if e.kind == "lost"]
    assert reasons and all("from the position given (more than 4.0 px)" in r for r in reasons)
    assert not any("motion" in r for r in reasons)
