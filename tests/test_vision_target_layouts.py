"""DotTarget: the one description of a planar dot target, its layouts, symmetries and
rendered images (synthetic, from :func:`labkit.vision.render`).

References are computed here independently: ViSP's published coordinates, a square
grid's border, rotations tried by brute force, and the spots' images from
``Camera.project_object`` (polygon areas and centroids by OpenCV's moments).
"""

import copy
import pickle

import cv2
import numpy as np
import pytest
from scipy.spatial.distance import cdist

from labkit import vision
from labkit.vision import Camera, DotGrid, DotTarget, render, target_pose, target_symmetries

CAM = Camera.pal()
RING = DotTarget.square_ring()
FOUR = DotTarget.four_dots()
MARKED = DotTarget.marked_grid()
LAYOUTS = {"ring of 12": RING, "four dots": FOUR, "5x5 grid": DotGrid(), "4x6 grid": DotGrid(4, 6),
           "marked 5x5": MARKED}


# --- the description ----------------------------------------------------------------


def test_a_grid_is_a_target_with_its_spots_row_by_row():
    g = DotGrid(4, 6, 0.03, 0.012)
    assert isinstance(g, DotTarget)
    assert DotTarget.grid(4, 6, 0.03, 0.012) == g
    rows, cols = np.divmod(np.arange(24), 6)
    expected = np.stack([(cols - 2.5) * 0.03, (rows - 1.5) * 0.03], axis=1)
    np.testing.assert_allclose(g.positions, expected, atol=1e-15)
    np.testing.assert_array_equal(g.diameters, np.full(24, 0.012))
    np.testing.assert_array_equal(g.radii, np.full(24, 0.006))
    np.testing.assert_array_equal(g.centres()[:, :2], g.positions)
    assert g.n == 24 and g.radius == 0.006 and g.shape == (4, 6)


def test_four_dots_are_visps_square():
    # tutorial-pose-from-points-image.cpp: vpPoint(-0.06, -0.06, 0), (0.06, -0.06), (0.06, 0.06), (-0.06, 0.06)
    np.testing.assert_allclose(FOUR.positions, [[-0.06, -0.06], [0.06, -0.06], [0.06, 0.06], [-0.06, 0.06]])
    assert FOUR.n == 4 and (FOUR.diameters == vision.target.VISP_DIAMETER).all()


def test_the_ring_is_the_border_of_a_4x4_grid_numbered_clockwise():
    grid = DotGrid(4, 4)
    rows, cols = np.divmod(np.arange(16), 4)
    border = grid.positions[(rows == 0) | (rows == 3) | (cols == 0) | (cols == 3)]
    assert RING.n == 12
    assert sorted(map(tuple, np.round(RING.positions, 12))) == sorted(map(tuple, np.round(border, 12)))
    np.testing.assert_allclose(RING.positions[0], grid.positions[0])  # the top-left corner first
    step = np.roll(RING.positions, -1, axis=0) - RING.positions
    np.testing.assert_allclose(np.linalg.norm(step, axis=1), 0.02)  # each the next one along the border
    # clockwise as seen by a camera (x right, y down): the first step goes right, the next corner down
    np.testing.assert_allclose(step[0], [0.02, 0.0], atol=1e-15)
    np.testing.assert_allclose(step[3], [0.0, 0.02], atol=1e-15)


def test_the_marked_grid_has_one_larger_spot_at_its_corner():
    assert MARKED.n == 25
    np.testing.assert_array_equal(MARKED.positions, DotGrid().positions)
    assert MARKED.diameters[0] == vision.target.MARK_DIAMETER
    assert (MARKED.diameters[1:] == 0.01).all()
    two = DotTarget.marked_grid(4, 6, marks=((1, 2), (3, 5)), mark_diameter=0.014)
    assert np.flatnonzero(two.diameters == 0.014).tolist() == [8, 23]


def test_boundaries_lie_on_each_spots_own_circle():
    t = DotTarget([[0.0, 0.0], [0.05, 0.01], [-0.04, 0.03]], [0.01, 0.02, 0.005])
    edge = t.boundaries(16)
    assert edge.shape == (3, 16, 3)
    np.testing.assert_allclose(np.linalg.norm(edge[:, :, :2] - t.positions[:, None], axis=2),
                               np.repeat(t.radii[:, None], 16, axis=1), rtol=1e-12)
    assert (edge[:, :, 2] == 0).all()


def test_targets_are_values_and_cannot_be_changed():
    a = DotTarget([[0.0, 0.0], [0.05, 0.0]], [0.01, 0.02])
    b = DotTarget(np.array([[0.0, 0.0], [0.05, 0.0]]), np.array([0.01, 0.02]))
    assert a == b and hash(a) == hash(b)
    assert a != DotTarget([[0.0, 0.0], [0.05, 0.0]], 0.01)
    with pytest.raises(AttributeError):
        a.foo = 1
    with pytest.raises(ValueError):
        a.positions[0, 0] = 1.0  # read-only


@pytest.mark.parametrize("target", [RING, DotGrid(4, 6, 0.03, 0.012), MARKED])
def test_a_copied_or_pickled_target_is_the_same_and_read_only(target):
    for other in (pickle.loads(pickle.dumps(target)), copy.deepcopy(target)):
        assert type(other) is type(target) and other == target
        assert not other.positions.flags.writeable and not other.diameters.flags.writeable


@pytest.mark.parametrize("positions, diameters", [
    ([[0.0, 0.0], [0.0099, 0.0]], 0.01),  # centres closer than a diameter
    ([[0.0, 0.0], [0.02, 0.0]], [0.01, 0.03]),  # a large spot reaches a small one
    # two large spots overlap, each nearer to a small spot that it clears
    ([[0.0, 0.0], [0.15, 0.0], [-0.12, 0.0], [0.15, 0.12]], [0.2, 0.2, 0.002, 0.002]),
])
def test_spots_that_touch_are_refused(positions, diameters):
    with pytest.raises(ValueError, match=r"spots \d+ and \d+ overlap"):
        DotTarget(positions, diameters)


def test_spots_just_apart_are_taken():
    DotTarget([[0.0, 0.0], [0.0101, 0.0]], 0.01)
    DotTarget([[0.0, 0.0], [0.201, 0.0], [-0.12, 0.0], [0.201, 0.12]], [0.2, 0.2, 0.002, 0.002])


# --- symmetries ---------------------------------------------------------------------


def _brute_force_rotations(target):
    """Every permutation a rotation about the centroid by 2πj/k (k = 1..n) gives, with
    each spot onto one of the same diameter: tried one angle after another."""
    rel = target.positions - target.positions.mean(axis=0)
    tol = 1e-9
    found = set()
    for k in range(1, target.n + 1):
        for j in range(k):
            a = 2 * np.pi * j / k
            R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            d = cdist(rel @ R.T, rel)
            onto = d.argmin(axis=1)
            if (d[np.arange(target.n), onto] < tol).all() and len(set(onto)) == target.n \
                    and (target.diameters[onto] == target.diameters).all():
                p = np.empty(target.n, int)
                p[onto] = np.arange(target.n)
                found.add(tuple(p))
    return found


@pytest.mark.parametrize("name, count", [("ring of 12", 4), ("four dots", 4), ("5x5 grid", 4), ("4x6 grid", 2),
                                         ("marked 5x5", 1)])
def test_symmetry_groups_are_the_rotations_found_by_brute_force(name, count):
    target = LAYOUTS[name]
    group = target_symmetries(target)
    assert len(group) == count
    assert set(map(tuple, group)) == _brute_force_rotations(target)
    np.testing.assert_array_equal(group[0], np.arange(target.n))


@pytest.mark.parametrize("shape", [(5, 5), (4, 6), (2, 2), (3, 7)])
def test_a_grids_symmetries_are_its_grid_rotations(shape):
    grid = DotGrid(*shape)
    assert set(map(tuple, target_symmetries(grid))) == set(map(tuple, vision.grid_rotations(shape)))


def test_two_marks_half_a_turn_apart_leave_half_a_turn():
    marked = DotTarget.marked_grid(marks=((0, 0), (4, 4)))
    group = target_symmetries(marked)
    assert set(map(tuple, group)) == _brute_force_rotations(marked) and len(group) == 2
    np.testing.assert_array_equal(group[1], np.arange(25)[::-1])


def test_a_mirror_is_not_a_symmetry():
    # An arrow: symmetric about its axis, but no rotation maps it onto itself.
    arrow = DotTarget([[0.0, -0.04], [0.0, 0.0], [0.0, 0.04], [-0.02, -0.02], [0.02, -0.02]], 0.01)
    assert _brute_force_rotations(arrow) == {tuple(range(5))}
    assert len(target_symmetries(arrow)) == 1


def test_spot_sizes_break_a_symmetry():
    # A square of four with one larger dot: no turn maps it onto itself; two opposite: half a turn.
    one = DotTarget(FOUR.positions, [0.03, 0.02, 0.02, 0.02])
    two = DotTarget(FOUR.positions, [0.03, 0.02, 0.03, 0.02])
    assert len(target_symmetries(one)) == 1
    assert set(map(tuple, target_symmetries(two))) == {(0, 1, 2, 3), (2, 3, 0, 1)}


# --- rendering ----------------------------------------------------------------------


def test_a_grid_renders_as_the_same_spots_given_one_by_one():
    grid = DotGrid()
    same = DotTarget(grid.positions, grid.diameter)
    pose = target_pose(0.5, 0.4, 0.3, 0.2)
    a = render(CAM, grid, pose, rng=np.random.default_rng(3), noise=2.0, blur=0.8)
    b = render(CAM, same, pose, rng=np.random.default_rng(3), noise=2.0, blur=0.8)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.centres, b.centres)


def _polygon(target, pose, k, samples=4096):
    """Spot ``k``'s image outline, projected point by point (Camera.project_object)."""
    ring = DotTarget(target.positions[k:k + 1], target.diameters[k]).boundaries(samples)[0]
    return CAM.project_object(ring, pose)


@pytest.mark.parametrize("tilt", [0.0, 0.5])
def test_mixed_sizes_render_each_spot_at_its_own_size(tilt):
    """Each spot's coverage (its area and centroid) against its projected outline's
    (OpenCV's polygon moments), the large spot and the small ones alike."""
    pose = target_pose(0.5, tilt, 0.7, 0.3, (0.01, -0.005))
    cov = vision.spot_coverage(CAM, MARKED, pose, supersample=8).astype(np.float64)
    for k in [0, 1, 7, 24]:
        outline = _polygon(MARKED, pose, k)
        m = cv2.moments(outline.astype(np.float32).reshape(-1, 1, 2))
        area, centroid = m["m00"], np.array([m["m10"], m["m01"]]) / m["m00"]
        x0, y0 = np.floor(outline.min(axis=0)).astype(int) - 2
        x1, y1 = np.ceil(outline.max(axis=0)).astype(int) + 3
        patch = cov[y0:y1, x0:x1]
        yy, xx = np.mgrid[y0:y1, x0:x1]
        assert patch.sum() == pytest.approx(area, rel=3e-3)
        got = np.array([(patch * xx).sum(), (patch * yy).sum()]) / patch.sum()
        np.testing.assert_allclose(got, centroid, atol=0.01)
    big, small = (cv2.contourArea(_polygon(MARKED, pose, k).astype(np.float32)) for k in (0, 1))
    assert big / small == pytest.approx((0.016 / 0.01) ** 2, rel=0.1)  # neighbours: nearly the same scale


def test_the_rendered_truth_is_the_projection_of_each_centre():
    pose = target_pose(0.6, 0.3, 1.0, 2.0)
    frame = render(CAM, RING, pose)
    np.testing.assert_allclose(frame.centres, CAM.project_object(RING.centres(), pose), atol=1e-12)
    assert frame.inside.all() and frame.centres.shape == (12, 2)


def test_the_corrections_take_any_target():
    pose = target_pose(0.5, 0.5, 0.2)
    measured = vision.projected_spot_centroids(CAM, MARKED, pose)
    bias = vision.projected_centre_bias(CAM, MARKED, pose)
    # The larger spot's bias is larger, by about the square of its size (Heikkilä & Silvén).
    big, small = np.linalg.norm(bias[0]), np.linalg.norm(bias[1])
    assert big / small == pytest.approx(1.6 ** 2, rel=0.15)
    np.testing.assert_allclose(vision.correct_centroids(measured, CAM, MARKED, pose),
                               CAM.project_object(MARKED.centres(), pose), atol=1e-9)
    velocity = [0.05, 0.0, 0.0, 0.0, 0.0, 0.1]
    shift = vision.exposure_shift(CAM, MARKED, pose, velocity, 0.01)
    v = vision.image_velocity(CAM, MARKED, pose, velocity)
    np.testing.assert_allclose(shift, -v * 0.01 / 2, atol=0.05)


def test_crop_to_target_holds_every_spot_of_a_layout():
    pose = target_pose(0.5, 0.3, 0.4, 0.5)
    crop = vision.crop_to_target(CAM, MARKED, pose, margin=4)
    x0, y0 = CAM.cx - crop.cx, CAM.cy - crop.cy
    outlines = np.concatenate([_polygon(MARKED, pose, k, 64) for k in range(MARKED.n)])
    assert (outlines.min(axis=0) >= [x0, y0]).all()
    assert (outlines.max(axis=0) <= [x0 + crop.width, y0 + crop.height]).all()


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_every_layout_renders_every_spot(name):
    target = LAYOUTS[name]
    distance = 1.2 if target is FOUR else 0.5
    frame = render(CAM, target, target_pose(distance, 0.2))
    spots = vision.detect_spots(frame.image)
    assert len(spots) == target.n
    near = cdist(frame.centres, spots.centroids).min(axis=1)
    assert near.max() < 0.5


def test_layout_numbering_is_stable_under_permutation_of_a_copy():
    # A target is its spots in their order: the same spots in another order render the same image.
    order = np.random.default_rng(4).permutation(MARKED.n)
    shuffled = DotTarget(MARKED.positions[order], MARKED.diameters[order])
    pose = target_pose(0.5, 0.3, 0.1, 0.2)
    a, b = render(CAM, MARKED, pose), render(CAM, shuffled, pose)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_allclose(b.centres, a.centres[order])
    assert len(target_symmetries(shuffled)) == 1
