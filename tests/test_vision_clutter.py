"""The template in a cluttered scene: found as often as OpenCV finds it, never in a wrong order.

The scenes are the rendered template on a white sheet composited into ViSP's real
photographs (:mod:`labkit.vision.scenes`); without the shared data set the tests skip.
"""

import cv2
import numpy as np
import pytest

from labkit.vision import Camera, GridNotFound, detect_grid, grid_rotations
from labkit.vision._ordering import ALIKE, NEIGHBOUR, lattice_groups
from labkit.vision.scenes import photographs, scene_set

CAM = Camera.pal()


@pytest.fixture(scope="module")
def scenes():
    try:
        photographs()
    except FileNotFoundError as exc:
        pytest.skip(f"the real photographs are not here: {exc}")
    return scene_set(CAM, 60, np.random.default_rng(7))


def _right(points, truth) -> bool:
    return any(np.max(np.abs(points - truth[r])) < 1.5 for r in grid_rotations((5, 5)))


def test_the_grid_is_found_among_clutter_as_often_as_opencv_finds_it_and_never_wrong(scenes):
    ours = opencv = wrong = 0
    for scene in scenes:
        ok, _ = cv2.findCirclesGrid(scene.image, (5, 5), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        opencv += bool(ok)
        try:
            points = detect_grid(scene.image, (5, 5))
        except GridNotFound:
            continue
        ours += 1
        wrong += not _right(points, scene.centres)
    assert wrong == 0
    assert ours >= 0.98 * opencv and opencv >= 0.9 * len(scenes)


def test_a_blob_of_clutter_one_spacing_past_a_corner_is_not_taken_for_a_spot(scenes):
    # The same scenes with a dark disc pasted one spacing beyond the grid's first corner,
    # on the line of its first row: a grid spot's size and depth, a lattice neighbour of
    # that corner only. The answer is the true grid or an error, never the shifted one.
    for scene in scenes[:20]:
        c = scene.centres.reshape(5, 5, 2)
        blob = c[0, 0] + (c[0, 0] - c[0, 1])
        image = scene.image.copy()
        radius = max(2, int(round(np.linalg.norm(c[0, 1] - c[0, 0]) / 4)))
        cv2.circle(image, tuple(int(v) for v in np.round(blob)), radius, 20, -1, cv2.LINE_AA)
        try:
            points = detect_grid(image, (5, 5))
        except GridNotFound:
            continue
        assert _right(points, scene.centres)


def _lattice_groups_numpy(centres, sizes, need, depths, alike):
    """The lattice groups written out with numpy and Python sets: neighbour links, the
    spots with fewer than two links dropped pass after pass, connected groups."""
    c = np.asarray(centres, float)
    d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(axis=2))
    np.fill_diagonal(d, np.inf)
    own = np.sort(d, axis=1)[:, :2].mean(axis=1)
    link = d <= NEIGHBOUR * np.minimum(own[:, None], own[None])
    for v in (sizes,) if depths is None else (sizes, depths):
        link &= np.maximum(v[:, None], v[None]) <= alike * np.minimum(v[:, None], v[None])
    keep = np.ones(len(c), bool)
    while True:
        few = keep & ((link & keep[None, :]).sum(axis=1) < 2)
        if not few.any():
            break
        keep &= ~few
    left, groups = set(np.flatnonzero(keep).tolist()), []
    while left:
        todo, members = [min(left)], set()
        while todo:
            i = todo.pop()
            if i in members:
                continue
            members.add(i)
            todo.extend(j for j in np.flatnonzero(link[i] & keep) if j not in members)
        left -= members
        groups.append(sorted(members))
    return sorted((g for g in groups if len(g) >= need), key=len)


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_lattice_groups_are_the_written_out_ones(seed):
    rng = np.random.default_rng(seed)
    # Two grids (one jittered, one smaller and brighter) among random blobs.
    u, v = np.meshgrid(np.arange(5), np.arange(5))
    grid = np.stack([u.ravel(), v.ravel()], axis=1).astype(float)
    centres = np.concatenate([100 + 40 * grid + rng.normal(0, 2, grid.shape), 400 + 25 * grid,
                              rng.uniform(0, 768, (int(rng.integers(5, 80)), 2))])
    sizes = np.concatenate([np.full(25, 300.0), np.full(25, 120.0), rng.uniform(20, 600, len(centres) - 50)])
    depths = np.concatenate([np.full(25, 150.0), np.full(25, 60.0), rng.uniform(10, 200, len(centres) - 50)])
    order = rng.permutation(len(centres))
    centres, sizes, depths = centres[order], sizes[order], depths[order]
    found = 0
    for d in (None, depths):
        for alike in (ALIKE, 3.0):
            got = [g.tolist() for g in lattice_groups(centres, sizes, 9, d, alike)]
            assert got == _lattice_groups_numpy(centres, sizes, 9, d, alike)
            found += len(got)
    # (Not a comparison of empty answers.)
    assert found >= 1
