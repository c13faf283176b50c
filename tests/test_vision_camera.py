"""The camera model: OpenCV's projection and distortion, the paper's lens gain."""

import cv2
import numpy as np
import pytest

from labkit.vision import Camera, DotGrid, target_pose

DIST5 = (-0.25, 0.12, 0.001, -0.0015, -0.03)
DIST8 = (-0.25, 0.12, 0.001, -0.0015, -0.03, 0.05, 0.01, 0.002)


def _points(rng, n=200):
    return np.column_stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0.4, 1.5, n)])


@pytest.mark.parametrize("dist", [(0, 0, 0, 0, 0), DIST5, DIST8, DIST5[:4]])
def test_projection_matches_cv2_projectPoints(dist):
    rng = np.random.default_rng(0)
    cam = Camera(900.0, 910.0, 380.0, 290.0, 768, 576, dist)
    P = _points(rng)
    ref, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), cam.K, cam.dist_coeffs)
    np.testing.assert_allclose(cam.project(P), ref.reshape(-1, 2), atol=1e-6)


def test_project_object_matches_cv2_with_a_pose():
    cam = Camera(900.0, 900.0, 383.5, 287.5, dist=DIST5)
    H = target_pose(0.6, tilt=0.5, tilt_axis=0.7, roll=0.3, offset=(0.02, -0.01))
    P = DotGrid().centres()
    rvec, _ = cv2.Rodrigues(H[:3, :3])
    ref, _ = cv2.projectPoints(P, rvec, H[:3, 3], cam.K, cam.dist_coeffs)
    np.testing.assert_allclose(cam.project_object(P, H), ref.reshape(-1, 2), atol=1e-6)


def test_undistort_inverts_distort_to_convergence():
    rng = np.random.default_rng(2)
    cam = Camera(900.0, 900.0, 383.5, 287.5, dist=DIST5)
    P = _points(rng)
    uv = cam.project(P)
    np.testing.assert_allclose(cam.undistort_pixels(uv), P[:, :2] / P[:, 2:], atol=1e-9)


def test_calibration_output_plugs_in():
    # Calibrate from synthetic views of a grid, then the camera built from OpenCV's
    # output reprojects exactly as OpenCV does.
    true = Camera(950.0, 950.0, 390.0, 280.0, dist=(-0.2, 0.05, 0, 0, 0))
    obj = DotGrid(7, 9, 0.02, 0.01).centres().astype(np.float32)
    views = [target_pose(0.5, t, a, r) for t, a, r in [(0.3, 0, 0.1), (0.4, 1.5, -0.2), (0.5, 3.0, 0.3),
                                                        (0.35, 4.5, 0.0), (0.2, 2.2, 0.5)]]
    img = [true.project_object(obj, H).astype(np.float32) for H in views]
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera([obj] * len(img), img, true.size, None, None)
    cam = Camera.from_opencv(K, dist, true.size)
    assert rms < 1e-3
    ref, _ = cv2.projectPoints(obj, rvecs[0], tvecs[0], K, dist)
    H = np.eye(4)
    H[:3, :3] = cv2.Rodrigues(rvecs[0])[0]
    H[:3, 3] = tvecs[0].ravel()
    np.testing.assert_allclose(cam.project_object(obj, H), ref.reshape(-1, 2), atol=1e-6)


def test_lens_gain_is_pixels_per_metre_near_the_axis():
    cam = Camera.pal()
    depth, dx = 0.5, 1e-3
    a = cam.project([[0.0, 0.0, depth]])
    b = cam.project([[dx, 0.0, depth]])
    assert (b - a)[0, 0] / dx == pytest.approx(cam.lens_gain(depth), rel=1e-9)
    assert cam.lens_gain(depth) == pytest.approx(960.0 / 0.5)


def test_world_to_screen_is_projection_through_the_inverse_camera_pose():
    cam = Camera.pal()
    world_H_cam = target_pose(1.0, tilt=0.2, roll=0.4, offset=(0.1, 0.0))
    P = np.array([[0.05, 0.02, 2.5], [0.0, 0.0, 2.0]])
    inv = np.linalg.inv(world_H_cam)
    expected = cam.project(P @ inv[:3, :3].T + inv[:3, 3])
    np.testing.assert_allclose(cam.world_to_screen(P, world_H_cam), expected)


def test_crop_sees_the_same_pixels():
    cam = Camera(900.0, 900.0, 383.5, 287.5, dist=DIST5)
    P = _points(np.random.default_rng(3), 20)
    np.testing.assert_allclose(cam.crop(100, 50, 200, 200).project(P), cam.project(P) - [100, 50])


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="dist"):
        Camera(900, 900, 1, 1, dist=(0.1,) * 12)
    with pytest.raises(ValueError, match="fx"):
        Camera(-1, 900, 1, 1)
    with pytest.raises(ValueError, match="in front"):
        Camera.pal().project([[0, 0, -1.0]])
    with pytest.raises(ValueError, match="shape"):
        Camera.pal().project([[0, 0]])
    with pytest.raises(ValueError, match="depth"):
        Camera.pal().lens_gain(0.0)
    with pytest.raises(ValueError, match="4x4"):
        Camera.pal().project_object([[0, 0, 0.0]], np.eye(3))


def test_scalar_and_array_inputs_are_checked_by_name():
    from labkit.vision import compensate_exposure, random_target_pose, tilt_of, twist_motion

    nan = float("nan")
    with pytest.raises(ValueError, match="cx must be finite"):
        Camera(900.0, 900.0, nan, 0.0)
    with pytest.raises(TypeError, match="fx must be a number"):
        Camera("a", 900.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="last row"):
        Camera.from_opencv(np.array([[900, 0, 300], [0, 900, 200], [0, 0, 2.0]]), np.zeros(5), (640, 480))
    with pytest.raises(TypeError, match="width must be an integer in px"):
        Camera.pal().crop(0, 0, 10.5, 10)
    with pytest.raises(TypeError, match="depth must be a number"):
        Camera.pal().lens_gain("x")
    with pytest.raises(ValueError, match="tilt must be finite"):
        target_pose(0.5, nan)
    with pytest.raises(ValueError, match="max_tilt must be >= 0"):
        random_target_pose(np.random.default_rng(0), 0.5, -1.0)
    with pytest.raises(ValueError, match="dt must be finite"):
        twist_motion(np.eye(4), np.zeros(6), nan)
    with pytest.raises(ValueError, match="finite"):
        tilt_of(np.full((4, 4), nan))
    with pytest.raises(ValueError, match="exposure must be finite"):
        compensate_exposure(np.zeros((1, 2)), [1.0, 1.0], nan)
    with pytest.raises(ValueError, match="spacing must be finite"):
        DotGrid(5, 5, nan, 0.01)
    with pytest.raises(ValueError, match="points_camera must be finite"):
        Camera.pal().project([[0.0, 0.0, nan]])
