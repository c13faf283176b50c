"""The tracker: windows around predicted positions, losses, recoveries, identities."""

import cv2
import numpy as np
import pytest

from labkit.vision import (
    Camera,
    DotGrid,
    GridNotFound,
    GridTracker,
    detect_grid,
    grid_rotations,
    projected_spot_centroids,
    render,
    target_pose,
)
from labkit.vision import tracking
from labkit.vision.grid import grid_spots
from labkit.vision.moments import RING
from labkit.vision.tracking import HOLD_FRAMES, HOLD_SPOTS

CAM = Camera.pal()
GRID = DotGrid()


def _sequence(n, rng, start=(-0.04, -0.02), step=(0.002, 0.001), roll_step=0.01, tilt=0.35):
    frames = []
    for k in range(n):
        pose = target_pose(0.5, tilt, 0.4, 0.2 + roll_step * k,
                           (start[0] + step[0] * k, start[1] + step[1] * k))
        frames.append(render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8))
    return frames


def _rotation(points, truth):
    for i, rot in enumerate(grid_rotations((5, 5))):
        if np.nanmax(np.abs(points - truth[rot])) < 1.0:
            return i
    return None


@pytest.fixture(scope="module")
def frames():
    return _sequence(24, np.random.default_rng(7))


def test_tracks_a_moving_grid_without_events_and_keeps_identities(frames):
    tracker = GridTracker((5, 5))
    rotations = set()
    err_track, err_full = [], []
    for k, frame in enumerate(frames):
        update = tracker.update(frame.image)
        assert update.complete
        assert [e.kind for e in update.events] == (["acquired"] if k == 0 else [])
        assert update.detected == (k == 0)
        rot = _rotation(update.points, frame.centres)
        rotations.add(rot)
        # What an ideal centroid detector reads (the bias is not the tracker's to fix).
        ideal = projected_spot_centroids(CAM, GRID, frame.pose)
        err_track.append(update.points - ideal[grid_rotations((5, 5))[rot]])
        full = detect_grid(frame.image)
        err_full.append(full - ideal[grid_rotations((5, 5))[_rotation(full, frame.centres)]])
    assert len(rotations) == 1 and None not in rotations
    rms = lambda e: float(np.sqrt(np.mean(np.sum(np.concatenate(e) ** 2, axis=1))))  # noqa: E731
    # Nearly as accurate as a full detection (its windows are a little wider, so a
    # little noisier).
    assert rms(err_track) < 0.03
    assert rms(err_track) < 1.5 * rms(err_full)


def test_the_compiled_frame_is_the_general_paths_frame(frames):
    fast, general = GridTracker((5, 5)), GridTracker((5, 5))
    used = 0
    for frame in frames:
        used += fast._fast
        general._fast = False  # every frame through the numpy path
        a, b = fast.update(frame.image), general.update(frame.image)
        assert a.complete and b.complete and not a.events[1:] and not b.events[1:]
        # The same float32 products (another BLAS build: the last bits differ).
        np.testing.assert_allclose(a.points, b.points, atol=1e-4)
        np.testing.assert_allclose(fast._mass, general._mass, rtol=1e-5)
        np.testing.assert_allclose(fast._vel, general._vel, atol=1e-4)
    assert used == len(frames) - 1


def test_a_hidden_spot_is_lost_then_recovered_with_its_identity(frames):
    tracker = GridTracker((5, 5))
    tracker.update(frames[0].image)
    rot = _rotation(tracker.points, frames[0].centres)
    k = 12  # the spot at grid index 12 of the tracker
    truth_index = grid_rotations((5, 5))[rot][k]
    for i, frame in enumerate(frames[1:12], start=1):
        img = frame.image.copy()
        hidden = 5 <= i < 9
        if hidden:
            cv2.circle(img, tuple(int(round(c)) for c in frame.centres[truth_index]), 14, 220, -1)
        update = tracker.update(img)
        kinds = [(e.kind, e.spot) for e in update.events]
        if i == 5:
            assert ("lost", k) in kinds
            assert ("detection failed", -1) in kinds
            lost = next(e for e in update.events if e.kind == "lost")
            assert "hidden" in lost.reason
        if hidden:
            assert not update.tracked[k] and np.isnan(update.points[k]).all()
            assert update.tracked.sum() == 24
        if i == 9:
            assert ("recovered", k) in kinds
            # The same physical spot, measured as accurately as the others.
            assert np.abs(update.points[k] - frame.centres[truth_index]).max() < 0.3
        if not hidden:
            assert update.complete
            assert _rotation(update.points, frame.centres) == rot


def test_spots_leaving_the_image_are_reported_lost():
    rng = np.random.default_rng(3)
    tracker = GridTracker((5, 5))
    reasons = []
    perm = None
    for k in range(30):
        frame = render(CAM, GRID, target_pose(0.5, offset=(0.12 + 0.003 * k, 0.0)), rng=rng, noise=2.0)
        update = tracker.update(frame.image)
        reasons += [e.reason for e in update.events if e.kind == "lost"]
        if k == 0:
            assert update.complete
            perm = grid_rotations((5, 5))[_rotation(update.points, frame.centres)]
        # A spot is measured while its whole window (disc plus background ring) is in
        # the image, and the window is wider than the spot: every spot whose window
        # fits, with a pixel to spare for rounding and the frame's 6 px of motion, must
        # be tracked; those nearer the border may be lost while still "inside".
        h = tracker._radius.max() + RING + 1 + 6
        u = frame.centres[perm, 0]
        fits = frame.inside[perm] & (u >= h) & (u < CAM.width - h)
        assert update.tracked[fits].all()
    assert any("left the image" in r for r in reasons)


def test_a_jump_beyond_the_windows_is_recovered_by_a_detection_around_the_grid(frames):
    tracker = GridTracker((5, 5))
    tracker.update(frames[0].image)
    rot = _rotation(tracker.points, frames[0].centres)
    update = tracker.update(frames[6].image)  # about 29 px away: three quarters of a spacing
    assert update.detected and update.complete
    assert {e.kind for e in update.events} == {"lost", "recovered"}
    # The identities are the same physical spots, and accurate.
    assert _rotation(update.points, frames[6].centres) == rot
    truth = frames[6].centres[grid_rotations((5, 5))[rot]]
    assert np.abs(update.points - truth).max() < 0.3


def _record_detections(monkeypatch):
    """The shapes of the images the tracker's detections read, in order."""
    shapes = []

    def recording(image, *args, **kwargs):
        shapes.append(image.shape)
        return grid_spots(image, *args, **kwargs)

    monkeypatch.setattr(tracking, "grid_spots", recording)
    return shapes


def test_a_jump_of_several_spacings_out_of_the_region_is_found_in_the_whole_frame_later(frames, monkeypatch):
    tracker = GridTracker((5, 5))
    tracker.update(frames[0].image)
    start = tracker.points
    shapes = _record_detections(monkeypatch)
    # The grid jumps about 2.8 spacings (turned 0.23 rad) and stays there: most of it
    # lies beyond the region around where it was.
    far = frames[-1]
    assert np.min(np.linalg.norm(far.centres[:, None] - start[None], axis=2), axis=1).max() > 2.5 * 36
    edge = []
    for k in range(1, HOLD_FRAMES + 1):
        update = tracker.update(far.image)
        # (A few windows may have caught other spots of the grid: too few to hold it.)
        assert update.tracked.sum() < HOLD_SPOTS and not update.detected
        failed = [e.reason for e in update.events if e.kind == "detection failed"]
        assert len(failed) == 1 and "around the held grid" in failed[0], k
        edge.append("at the region's edge" in failed[0])
    # Each of those detections read only a region around the grid's last place, and
    # left out the spots its edge cut (the grid is not found cut).
    assert len(shapes) == HOLD_FRAMES and all(h < 576 and w < 768 for h, w in shapes)
    assert all(edge)
    update = tracker.update(far.image)  # every spot lost for more than HOLD_FRAMES frames
    assert shapes[-1] == (576, 768)
    assert update.detected and update.complete
    assert np.abs(np.sort(update.points, axis=0) - np.sort(far.centres, axis=0)).max() < 0.3
    kinds = [(e.kind, e.spot) for e in update.events]
    assert kinds == [("acquired", -1)]
    assert "identity uncertain" in update.events[0].reason


def test_a_grid_tracked_then_hidden_is_held_and_after_a_reset_the_whole_frame_is_read(frames, monkeypatch):
    tracker = GridTracker((5, 5))
    for frame in frames[:HOLD_FRAMES + 3]:  # (the compiled frames hold it too)
        assert tracker.update(frame.image).complete
    shapes = _record_detections(monkeypatch)
    tracker.update(np.full((576, 768), 220, np.uint8))  # every spot lost, the grid held: a region
    tracker.reset()
    update = tracker.update(frames[1].image)
    assert shapes == [shapes[0], (576, 768)] and shapes[0] != (576, 768)
    assert [e.kind for e in update.events] == ["acquired"] and not update.events[0].reason


def test_a_turn_while_blind_is_not_reported_as_a_recovery():
    rng = np.random.default_rng(0)
    tracker = GridTracker((5, 5))
    tracker.update(render(CAM, GRID, target_pose(0.5, 0.3, 0, 0.0), rng=rng, noise=2.0, blur=0.8).image)
    blank = tracker.update(np.full((576, 768), 220, np.uint8))
    assert not blank.tracked.any()
    # Turned by 60° while nothing was seen: the order found is a guess at the old
    # identities, so it is a new acquisition.
    update = tracker.update(render(CAM, GRID, target_pose(0.5, 0.3, 0, np.radians(60)), rng=rng, noise=2.0,
                                   blur=0.8).image)
    assert update.complete
    assert [e.kind for e in update.events if e.kind != "lost"] == ["acquired"]
    assert "every spot had been lost" in update.events[-1].reason


def test_a_partly_hidden_or_touched_spot_is_lost_not_tracked_biased():
    rng = np.random.default_rng(0)
    pose = target_pose(0.5, 0.3, 0.2, 0.1)
    for draw in ("occluder", "blob"):
        tracker = GridTracker((5, 5))
        tracker.update(render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8).image)
        frame = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8)
        img = frame.image.copy()
        k = int(np.argmin(np.linalg.norm(tracker.points - frame.centres[12], axis=1)))
        c = frame.centres[12]
        if draw == "occluder":  # a fifth of the spot hidden: its centroid 2 px off
            cv2.circle(img, (int(c[0] + 16), int(c[1])), 12, 220, -1, cv2.LINE_AA)
        else:  # a blob touching it
            cv2.circle(img, (int(c[0] + 13), int(c[1])), 4, 30, -1, cv2.LINE_AA)
        update = tracker.update(img)
        assert ("lost", k) in [(e.kind, e.spot) for e in update.events], draw
        assert not update.tracked[k]


@pytest.mark.parametrize("seed, radius, distance", [(s, 2, 13) for s in range(4)] + [(s, 5, 15) for s in range(4)])
def test_a_small_blob_touching_a_spot_changes_its_shape_and_it_is_lost(seed, radius, distance):
    # A 2 px blob at the spot's edge adds about 5 % to its mass (inside MASS_RANGE) but
    # pulls its centroid 0.65 px: its spread changes. A 5 px blob half inside the
    # window's edge changes mass and spread little but pulls the centroid 0.85 px: its
    # anisotropy changes.
    rng = np.random.default_rng(seed)
    pose = target_pose(0.5, 0.3, 0.2, 0.1)
    tracker = GridTracker((5, 5))
    tracker.update(render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8).image)
    frame = render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8)
    clean = tracker.update(frame.image)
    assert clean.complete and not clean.events
    img = frame.image.copy()
    c = frame.centres[12]
    k = int(np.argmin(np.linalg.norm(tracker.points - c, axis=1)))
    cv2.circle(img, (int(c[0] + distance), int(c[1])), radius, 30, -1, cv2.LINE_AA)
    update = tracker.update(img)
    lost = [e for e in update.events if e.kind == "lost"]
    assert [e.spot for e in lost] == [k]
    assert "shape changed" in lost[0].reason


def test_a_grid_turned_45_degrees_keeps_its_order_given_the_previous_points():
    # At exactly 45° two corners tie for "top-left": detect_grid alone flips between
    # rotations on noise; with reference= it keeps the one nearest the previous frame.
    pose = target_pose(0.5, 0.0, 0.0, np.radians(45))
    first = detect_grid(render(CAM, GRID, pose, rng=np.random.default_rng(0), noise=2.0, blur=0.8).image)
    alone, followed = set(), set()
    for seed in range(1, 21):
        frame = render(CAM, GRID, pose, rng=np.random.default_rng(seed), noise=2.0, blur=0.8)
        alone.add(_rotation(detect_grid(frame.image), frame.centres))
        followed.add(_rotation(detect_grid(frame.image, reference=first), frame.centres))
    assert len(alone) == 2  # the documented tie band
    assert followed == {_rotation(first, frame.centres)}


def test_nothing_to_acquire_then_acquired():
    tracker = GridTracker((5, 5))
    update = tracker.update(np.full((576, 768), 220, np.uint8))
    assert not update.tracked.any() and update.events[0].kind == "detection failed"
    assert "no contrast" in update.events[0].reason
    frame = render(CAM, GRID, target_pose(0.5))
    assert tracker.update(frame.image).events[0].kind == "acquired"


def test_bad_input():
    with pytest.raises(TypeError, match="uint8"):
        GridTracker().update(np.zeros((10, 10)))
    with pytest.raises(ValueError, match="margin"):
        GridTracker(margin=0)


def test_tracks_bright_spots_too():
    rng = np.random.default_rng(8)
    tracker = GridTracker((5, 5), polarity="bright")
    for k in range(5):
        frame = render(CAM, GRID, target_pose(0.5, 0.3, 0.2, 0.1, (0.001 * k, 0.0)), rng=rng, noise=2.0,
                       blur=0.8, polarity="bright")
        update = tracker.update(frame.image)
        assert update.complete and _rotation(update.points, frame.centres) is not None
    assert not update.detected


@pytest.mark.parametrize("speed", [0.012, 0.02])
def test_an_approaching_grid_is_followed_without_losses(speed):
    # The grid comes nearer by `speed` of its distance a frame (0.012: 0.36 m/s at 0.6 m
    # and T2 = 28 ms): every spot's mass grows faster than its running mean follows, by
    # the same ratio for all, which is not a loss.
    rng = np.random.default_rng(3)
    tracker = GridTracker((5, 5))
    for k in range(25):
        pose = target_pose(0.6 * (1 - speed) ** k, 0.35, 0.4, 0.2, (-0.02, -0.01))
        update = tracker.update(render(CAM, GRID, pose, rng=rng, noise=2.0, blur=0.8).image)
        assert update.complete and [e.kind for e in update.events] == (["acquired"] if k == 0 else [])


def test_a_grid_no_detection_can_order_is_started_from_given_positions():
    # A blob one spacing past a corner of a small grid makes its order ambiguous for a
    # detection; positions from a click (1 px off) say which spots are the grid.
    target = DotGrid(3, 3, 0.02, 0.01)
    pose = target_pose(0.5, 0.0, 0.0, 0.1)
    frame = render(CAM, target, pose, rng=np.random.default_rng(3), noise=2.0, blur=0.8)
    image = frame.image.copy()
    e = CAM.project_object([[-0.04, 0.04, 0.0]], pose)[0]  # node (row 2, col -1): past the grid's edge
    cv2.circle(image, (int(round(e[0])), int(round(e[1]))), 10, 30, -1, cv2.LINE_AA)
    with pytest.raises(GridNotFound, match="ambiguous"):
        detect_grid(image, (3, 3))
    clicks = frame.centres + np.random.default_rng(4).uniform(-1, 1, frame.centres.shape)
    tracker = GridTracker((3, 3))
    update = tracker.start(image, clicks)
    assert update.complete and [ev.kind for ev in update.events] == ["acquired"]
    assert np.max(np.abs(update.points - frame.centres)) < 0.3  # in the order given, each at its spot
    again = tracker.update(image)  # followed from there in its own windows
    assert again.complete and np.max(np.abs(again.points - frame.centres)) < 0.3


def test_a_position_with_no_spot_near_it_starts_nothing():
    frame = render(CAM, GRID, target_pose(0.5, 0.2, 0.3, 0.1), rng=np.random.default_rng(5), noise=2.0, blur=0.8)
    clicks = frame.centres.copy()
    clicks[7] += 12.0  # half a spacing away: between spots
    update = GridTracker((5, 5)).start(frame.image, clicks)
    assert not update.tracked.any() and "position 7" in update.events[0].reason
    with pytest.raises(ValueError, match="points"):
        GridTracker((5, 5)).start(frame.image, clicks[:24])


# --- cluttered scenes: a rendered grid on a sheet in front of real photographs -----------
@pytest.fixture(scope="module")
def photo():
    from labkit.vision.scenes import photographs
    try:
        return dict(photographs())["backgrounds/klimt.png"]
    except FileNotFoundError as exc:
        pytest.skip(f"the real photographs are not here: {exc}")


def _cluttered(photo, offset, rng, behind=None):
    """A rendered (synthetic) grid on a sheet in front of ``photo``, 0.8 m away; with
    ``behind`` (an offset), a second grid on a sheet of its own, rendered first (without
    noise or blur, which the composite then takes once)."""
    from labkit.vision.scenes import cluttered_scene
    if behind is not None:
        photo = cluttered_scene(CAM, GRID, target_pose(0.8, 0.2, 0.1, 0.15, behind), photo, rng=rng, noise=0.0,
                                blur=0.0).image
    return cluttered_scene(CAM, GRID, target_pose(0.8, 0.3, 0.2, 0.2, offset), photo, rng=rng)


def test_spots_hidden_in_a_cluttered_scene_come_back_with_their_identities_and_detections_read_a_region(
        photo, monkeypatch):
    rng = np.random.default_rng(11)
    hidden = [6, 12, 18]  # spots of the rendered grid, hidden in frames 4 to 7
    tracker = GridTracker((5, 5))
    shapes = _record_detections(monkeypatch)
    perm = None
    for k in range(12):
        scene = _cluttered(photo, (-0.05 + 0.002 * k, -0.01 + 0.001 * k), rng)
        image = scene.image.copy()
        if 4 <= k < 8:  # paper-white discs, wider than the spots, narrower than the gaps
            for j in hidden:
                cv2.circle(image, tuple(int(round(c)) for c in scene.centres[j]), 9, 220, -1, cv2.LINE_AA)
        update = tracker.update(image)
        if k == 0:
            perm = grid_rotations((5, 5))[_rotation(update.points, scene.centres)]
            index = {int(j): i for i, j in enumerate(perm)}  # rendered spot -> tracker's
        truth = scene.centres[perm]
        if 4 <= k < 8:
            assert not update.tracked[[index[j] for j in hidden]].any(), k
        else:
            assert update.complete, k
        # Every spot it reports is the same physical spot as at the start, accurately.
        assert np.abs(update.points[update.tracked] - truth[update.tracked]).max() < 0.3, k
        if k == 8:
            assert {("recovered", index[j]) for j in hidden} <= {(e.kind, e.spot) for e in update.events}
    # The first detection read the whole frame; those while spots were hidden, only a
    # region around the grid (which spans about 130 px of the 768x576 frame).
    assert shapes[0] == (576, 768) and len(shapes) > 1
    assert all(h * w < 0.25 * 576 * 768 for h, w in shapes[1:])


def test_a_second_grid_in_a_cluttered_scene_is_not_taken_for_the_held_one(photo, monkeypatch):
    # The held grid jumps 0.42 of a spacing (beyond its windows); another grid like it
    # is in view, which a detection of the whole frame returns.
    rng = np.random.default_rng(5)
    other = (-0.06, -0.02)
    scenes = [_cluttered(photo, (0.11 + 0.001 * k, 0.05), rng, behind=other) for k in range(4)]
    scenes.append(_cluttered(photo, (0.11 + 0.003 + 0.006, 0.05 + 0.006), rng, behind=other))
    jump = np.linalg.norm(scenes[4].centres - scenes[3].centres, axis=1)
    spacing = np.linalg.norm(scenes[4].centres[1] - scenes[4].centres[0])
    assert 0.4 < jump.min() / spacing and jump.max() / spacing < 0.45
    whole = detect_grid(scenes[4].image)
    assert np.abs(np.sort(whole, axis=0) - np.sort(scenes[4].centres, axis=0)).max() > 50  # the other grid
    tracker = GridTracker((5, 5))
    clicks = scenes[0].centres + np.random.default_rng(4).uniform(-1, 1, (25, 2))
    assert tracker.start(scenes[0].image, clicks).complete  # in the rendered order
    for scene in scenes[1:4]:
        assert tracker.update(scene.image).complete
    shapes = _record_detections(monkeypatch)
    update = tracker.update(scenes[4].image)
    assert update.detected and update.complete
    # Every window lost its spot (those that caught a neighbour's are nearer to its
    # prediction): the grid is taken again, which it says is a guess at the identities.
    assert [e.spot for e in update.events if e.kind == "lost"] == list(range(25))
    assert update.events[-1].kind == "acquired" and "every spot had been lost" in update.events[-1].reason
    # It is the held grid, in the order given at the start, not the other grid.
    assert np.abs(update.points - scenes[4].centres).max() < 0.3
    assert len(shapes) == 1 and shapes[0][0] < 576 and shapes[0][1] < 768


def test_a_grid_moving_faster_than_its_windows_is_followed_after_one_detection():
    """15 px a frame: the first frame's windows miss it and a detection finds it; the
    motion measured there carries the windows, so the next frames need no detection."""
    frames = _sequence(10, np.random.default_rng(3), start=(-0.04, -0.01), step=(0.008, 0.0), roll_step=0.0)
    tracker = GridTracker((5, 5))
    tracker.update(frames[0].image)
    rot = _rotation(tracker.points, frames[0].centres)
    first = tracker.update(frames[1].image)
    assert first.detected and first.complete
    for frame in frames[2:]:
        update = tracker.update(frame.image)
        assert update.complete and not update.detected
        assert np.abs(update.points - frame.centres[grid_rotations((5, 5))[rot]]).max() < 0.3
