"""The template in a cluttered scene: found as often as OpenCV finds it, never in a wrong order.

The scenes are the rendered template on a white sheet composited into ViSP's real
photographs (:mod:`labkit.vision.scenes`); without the shared data set the tests skip.
"""

import cv2
import numpy as np
import pytest

from labkit.vision import Camera, GridNotFound, detect_grid, grid_rotations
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
