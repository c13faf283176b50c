"""Intrinsic calibration: the rendered camera's true parameters recovered, at least as
closely as OpenCV's own circle-grid calibration; the real views agree with OpenCV's;
views that cannot determine a camera refused."""

import cv2
import numpy as np
import pytest

import labkit
from labkit.vision import Camera, DotGrid, calibrate, detect_grid, random_target_pose, render, target_pose

TRUE = Camera(800.0, 805.0, 390.0, 280.0, 768, 576, (-0.15, 0.04, 0.0005, -0.0008, 0.0))
GRID = DotGrid(5, 5, 0.02, 0.01)


def _views(seed, n=15):
    """Rendered views wholly in the image, 0.3 to 0.5 m, tilted up to 45°, and their poses."""
    rng = np.random.default_rng(seed)
    images, poses = [], []
    while len(images) < n:
        pose = random_target_pose(rng, rng.uniform(0.3, 0.5), np.radians(45), 0.04)
        frame = render(TRUE, GRID, pose, rng=rng, noise=2.0, blur=0.8)
        if frame.inside.all():
            images.append(frame.image)
            poses.append(pose)
    return images, poses


def _errors(camera):
    return np.array([camera.fx - TRUE.fx, camera.fy - TRUE.fy, camera.cx - TRUE.cx, camera.cy - TRUE.cy])


def _opencv(images, shape, target):
    points = []
    for image in images:
        found, centres = cv2.findCirclesGrid(image, shape, flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        assert found
        points.append(centres)
    obj = [target.centres().astype(np.float32)] * len(points)
    _, K, dist, _, _ = cv2.calibrateCamera(obj, points, images[0].shape[::-1], None, None)
    return K, dist


@pytest.fixture(scope="module")
def synthetic():
    """Per seed: labkit's errors with and without the centre correction, OpenCV's, and
    one calibration with its views' true poses."""
    out = {"corrected": [], "plain": [], "opencv": []}
    for seed in range(4):
        images, poses = _views(seed)
        cal = calibrate(images, GRID)
        out["corrected"].append(_errors(cal.camera))
        out["plain"].append(_errors(calibrate(images, GRID, correct=False).camera))
        K, _ = _opencv(images, (5, 5), GRID)
        out["opencv"].append(np.array([K[0, 0] - 800, K[1, 1] - 805, K[0, 2] - 390, K[1, 2] - 280]))
        if seed == 0:
            out["example"] = (cal, poses, images)
    return {k: (np.array(v) if k != "example" else v) for k, v in out.items()}


def test_the_rendered_camera_is_recovered(synthetic):
    err = synthetic["corrected"]
    assert (np.abs(err[:, 0]) <= 0.002 * TRUE.fx).all() and (np.abs(err[:, 1]) <= 0.002 * TRUE.fy).all()
    assert (np.abs(err[:, 2:]) <= 0.5).all()


def test_focal_lengths_are_at_least_as_close_as_opencvs_circle_grid_calibration(synthetic):
    rms = {k: np.sqrt((synthetic[k][:, :2] ** 2).mean()) for k in ("corrected", "plain", "opencv")}
    assert rms["corrected"] <= rms["opencv"]
    # The correction is what does it: without it the centroids' bias stays in.
    assert rms["corrected"] < rms["plain"]


def test_the_views_poses_and_errors_are_reported(synthetic):
    cal, poses, images = synthetic["example"]
    assert len(cal.poses) == len(cal.points) == len(cal.view_errors) == len(images)
    for H, truth in zip(cal.poses, poses):
        # Poses up to the target's quarter turns (the detector's order): the origin is the centre.
        assert np.linalg.norm(H[:3, 3] - truth[:3, 3]) < 1e-3
    assert cal.rms == pytest.approx(np.sqrt((cal.view_errors**2).mean()), rel=0.05)
    assert 0 < cal.std["fx"] < 2 and 0 < cal.std["cx"] < 2 and cal.corrected


def test_points_given_instead_of_images_give_the_same_calibration(synthetic):
    _, _, images = synthetic["example"]
    points = [detect_grid(image, (5, 5)) for image in images]
    a = calibrate(images, GRID, correct=False).camera
    b = calibrate(points, GRID, image_size=(768, 576), correct=False).camera
    np.testing.assert_allclose([a.fx, a.fy, a.cx, a.cy], [b.fx, b.fy, b.cx, b.cy], rtol=1e-9)


def _real_views():
    try:
        folder = labkit.data_path("visp-images", "calibration")
    except FileNotFoundError as exc:
        pytest.skip(f"the real calibration views are not here: {exc}")
    images = [cv2.imread(str(folder / f"grid36-0{k}.png"), cv2.IMREAD_GRAYSCALE) for k in range(1, 5)]
    if any(image is None for image in images):
        pytest.skip(f"the real calibration views are not all in {folder}")
    return images


def test_the_real_views_give_opencvs_intrinsics_within_one_percent():
    images = _real_views()
    # The spacing is not given with the views: any one gives the same intrinsics.
    grid = DotGrid(6, 6, 0.03, 0.015)
    K, _ = _opencv(images, (6, 6), grid)
    for correct in (False, True):
        c = calibrate(images, grid, correct=correct).camera
        np.testing.assert_allclose([c.fx, c.fy, c.cx, c.cy], [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], rtol=0.01)


def test_views_that_cannot_determine_a_camera_are_refused():
    rng = np.random.default_rng(9)
    # Fronto-parallel views at different distances and places: focal length and
    # distance cannot be told apart.
    flat = [render(TRUE, GRID, target_pose(rng.uniform(0.3, 0.5), offset=tuple(rng.uniform(-0.03, 0.03, 2))),
                   rng=rng, noise=2.0, blur=0.8).image for _ in range(5)]
    with pytest.raises(ValueError, match="parallel"):
        calibrate(flat, GRID)
    images, _ = _views(5, 3)
    with pytest.raises(ValueError, match="3 to 1000 views"):
        calibrate(images[:2], GRID)
    points = [detect_grid(image, (5, 5)) for image in images]
    points[1][:20] = np.nan
    with pytest.raises(ValueError, match=r"views\[1\] holds 5 spots seen"):
        calibrate(points, GRID, image_size=(768, 576))
    with pytest.raises(ValueError, match="image_size"):
        calibrate(points, GRID)
    with pytest.raises(TypeError, match="mixture"):
        calibrate([images[0], points[1], points[2]], GRID, image_size=(768, 576))
    with pytest.raises(ValueError, match="distortion"):
        calibrate(images, GRID, distortion="fisheye")
    with pytest.raises(TypeError, match="target"):
        calibrate(images, "5x5")
    with pytest.raises(TypeError, match="views"):
        calibrate("views", GRID)
