"""Cluttered scenes: the template on a sheet in front of real photographs, and their bench.

The photographs are ViSP's shared data set (``visp-images``, GPL-2.0-or-later), found
through :func:`labkit.data_path`; a fresh clone does not have them, and then the tests
that need them skip.
"""

import cv2
import numpy as np
import pytest

from labkit.vision import Camera, DotGrid, render, target_pose
from labkit.vision.scenes import Scene, cluttered_scene, fit_background, photographs, scene_set

CAM = Camera.pal()
GRID = DotGrid()
POSE = target_pose(0.8, np.radians(25), 0.7, 0.4, (0.03, -0.02))
# A synthetic "photograph" of another size and aspect ratio: a gradient with blobs.
_yy, _xx = np.mgrid[0:300, 0:500]
PHOTO = ((_xx * 0.3 + _yy * 0.2) % 200 + 20).astype(np.uint8)
for _k in range(12):
    cv2.circle(PHOTO, (40 * _k + 20, 150 + (-1) ** _k * 60), 8, 10, -1)


def _visp():
    try:
        return photographs()
    except FileNotFoundError as exc:
        pytest.skip(f"the real photographs are not here: {exc}")


def _off_sheet(scene: Scene, distance: float) -> np.ndarray:
    """Mask of the pixels at least ``distance`` px outside the sheet's outline."""
    inside = np.zeros(scene.image.shape, np.uint8)
    cv2.fillPoly(inside, [np.round(scene.sheet).astype(np.int32)], 1)
    far = cv2.distanceTransform((1 - inside).astype(np.uint8), cv2.DIST_L2, 5)
    return far >= distance


def test_the_dot_centres_are_those_of_render_for_the_same_pose():
    scene = cluttered_scene(CAM, GRID, POSE, PHOTO, rng=np.random.default_rng(3))
    frame = render(CAM, GRID, POSE)
    np.testing.assert_array_equal(scene.centres, frame.centres)
    np.testing.assert_array_equal(scene.inside, frame.inside)
    np.testing.assert_array_equal(scene.pose, frame.pose)
    assert scene.image.shape == (CAM.height, CAM.width) and scene.image.dtype == np.uint8
    assert scene.source == "rendered"


def test_off_the_sheet_the_pixels_are_the_fitted_background_and_on_it_the_rendered_sheet():
    scene = cluttered_scene(CAM, GRID, POSE, PHOTO, rng=np.random.default_rng(0), noise=0.0, blur=0.0)
    behind = fit_background(PHOTO, CAM)
    assert behind.shape == (CAM.height, CAM.width)
    far = _off_sheet(scene, 2.0)
    assert far.mean() > 0.8  # the sheet is a small part of the frame at 0.8 m
    np.testing.assert_array_equal(scene.image[far], behind[far])
    # Well inside the sheet, the pixels are render's (the same paper, the same spots).
    frame = render(CAM, GRID, POSE)
    inside = np.zeros(scene.image.shape, np.uint8)
    cv2.fillPoly(inside, [np.round(scene.sheet).astype(np.int32)], 1)
    deep = cv2.distanceTransform(inside, cv2.DIST_L2, 5) >= 2.0
    assert np.abs(scene.image[deep].astype(int) - frame.image[deep]).max() <= 1
    # The sheet's edge is within it: the sheet sits one spacing beyond the outer centres.
    corners = scene.sheet[:: len(scene.sheet) // 4]
    outer = scene.centres[[0, 4, 24, 20]]
    spacing_px = np.linalg.norm(scene.centres[1] - scene.centres[0])
    assert np.all(np.linalg.norm(corners - outer, axis=1) > 0.9 * spacing_px)


def test_fit_background_covers_the_image_and_keeps_the_middle():
    small = fit_background(PHOTO, CAM.crop(0, 0, 250, 150))  # half size: scaled down exactly 2x
    np.testing.assert_allclose(small.astype(float).mean(), PHOTO.astype(float).mean(), atol=1.0)
    same = fit_background(PHOTO, CAM.crop(0, 0, 500, 300))
    np.testing.assert_array_equal(same, PHOTO)
    tall = fit_background(PHOTO, CAM.crop(0, 0, 100, 300))  # the middle 100 columns, unscaled
    np.testing.assert_array_equal(tall, PHOTO[:, 200:300])


def test_the_set_is_reproducible_from_the_seed_and_keeps_the_grid_in_the_image():
    a = scene_set(CAM, 3, np.random.default_rng(11), backgrounds=[PHOTO, PHOTO[::-1]])
    b = scene_set(CAM, 3, np.random.default_rng(11), backgrounds=[PHOTO, PHOTO[::-1]])
    c = scene_set(CAM, 3, np.random.default_rng(12), backgrounds=[PHOTO, PHOTO[::-1]])
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.image, y.image)
        np.testing.assert_array_equal(x.pose, y.pose)
        assert x.background == y.background
    assert not all(np.array_equal(x.image, z.image) for x, z in zip(a, c))
    for s in a:
        assert s.inside.all()
        assert (s.centres >= 24).all() and (s.centres[:, 0] <= CAM.width - 25).all() and \
            (s.centres[:, 1] <= CAM.height - 25).all()
        assert s.background in ("backgrounds[0]", "backgrounds[1]")
        depth = s.pose[2, 3]
        assert 0.6 <= depth <= 1.2
        assert np.degrees(np.arccos(s.pose[2, 2])) <= 35.0


def test_the_default_set_uses_visps_photographs():
    pool = _visp()
    names = {name for name, _ in pool}
    assert {"backgrounds/klimt.png", "backgrounds/solvay-1927.png", "backgrounds/office-desk.png"} <= names
    assert sum(name.startswith("cube/") for name in names) == 80
    a = scene_set(CAM, 4, np.random.default_rng(5))
    b = scene_set(CAM, 4, np.random.default_rng(5))
    assert all(s.background in names for s in a)
    assert all(np.array_equal(x.image, y.image) for x, y in zip(a, b))


def test_the_bench_counts_add_up(monkeypatch):
    _visp()
    from labkit.bench import clutter

    monkeypatch.setenv(clutter.SCENES_ENV, "6")
    assert clutter.scene_count() == 6
    result = clutter.measure(scene_set(CAM, 6, np.random.default_rng(clutter.SEED)), rounds=1)
    assert result.scenes == 6
    for rate in (result.labkit_rate, result.opencv_rate):
        assert 0.0 <= rate <= 1.0
    assert 0 <= result.labkit_found <= 6 and 0 <= result.opencv_found <= 6
    assert result.labkit_right + result.labkit_wrong == result.labkit_found
    assert result.opencv_right + result.opencv_off == result.opencv_found
    assert result.labkit_time > 0 and result.opencv_time > 0
    lines = clutter.clutter()
    assert all(m.line() for m in lines)
    assert any("find rate" in m.name for m in lines)


def test_a_bad_scene_count_is_refused(monkeypatch):
    from labkit.bench import clutter

    monkeypatch.setenv(clutter.SCENES_ENV, "many")
    with pytest.raises(ValueError, match="LABKIT_BENCH_CLUTTER_SCENES must be a whole number"):
        clutter.scene_count()
    monkeypatch.setenv(clutter.SCENES_ENV, "0")
    with pytest.raises(ValueError, match="LABKIT_BENCH_CLUTTER_SCENES must be 1 to"):
        clutter.scene_count()
