"""Pose estimation: the linear solution exact on exact points, the refined one as
accurate as OpenCV's solvePnP, the projected-centre correction removing its bias."""

import cv2
import numpy as np
import pytest

from labkit.vision import Camera, DotGrid, detect_grid, random_target_pose, render, target_pose
from labkit.vision import pose as pose_module
from labkit.vision.pose import estimate_pose, reprojection_error

DISTORTED = Camera.pal(dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
GRID = DotGrid()


def _errors(H, truth):
    """Translation error, mm, and rotation error, degrees."""
    dR = H[:3, :3] @ truth[:3, :3].T
    return (np.linalg.norm(H[:3, 3] - truth[:3, 3]) * 1e3,
            np.degrees(np.linalg.norm(cv2.Rodrigues(dR)[0])))


def _poses(seed, n):
    rng = np.random.default_rng(seed)
    return rng, [random_target_pose(rng, rng.uniform(0.4, 1.0), np.radians(45), 0.05) for _ in range(n)]


@pytest.mark.parametrize("method", ["linear", "refined"])
def test_exact_points_give_the_exact_pose(method):
    _, poses = _poses(0, 20)
    for truth in poses:
        uv = DISTORTED.project_object(GRID.centres(), truth)
        H = estimate_pose(uv, GRID, DISTORTED, method)
        t, r = _errors(H, truth)
        assert t < 1e-6 and r < 1e-6
        np.testing.assert_allclose(H[3], [0, 0, 0, 1])
        np.testing.assert_allclose(H[:3, :3] @ H[:3, :3].T, np.eye(3), atol=1e-12)


def test_the_linear_system_for_a_template_with_relief_is_exact_on_exact_points():
    rng, poses = _poses(1, 10)
    P = GRID.centres() + np.c_[np.zeros((25, 2)), rng.uniform(-0.01, 0.01, 25)]
    for truth in poses:
        uv = DISTORTED.project_object(P, truth)
        H = pose_module._linear(P, DISTORTED.undistort_pixels(uv))
        t, r = _errors(H, truth)
        assert t < 1e-6 and r < 1e-6


def test_the_refined_pose_is_as_accurate_as_opencvs_iterative_solvepnp():
    rng, poses = _poses(2, 60)
    ours, theirs, linear = [], [], []
    for truth in poses:
        uv = DISTORTED.project_object(GRID.centres(), truth) + rng.normal(0, 0.2, (25, 2))
        ours.append(_errors(estimate_pose(uv, GRID, DISTORTED), truth))
        linear.append(_errors(estimate_pose(uv, GRID, DISTORTED, "linear"), truth))
        _, rvec, tvec = cv2.solvePnP(GRID.centres(), uv, DISTORTED.K, DISTORTED.dist_coeffs,
                                     flags=cv2.SOLVEPNP_ITERATIVE)
        H = np.eye(4)
        H[:3, :3], H[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
        theirs.append(_errors(H, truth))
    rms = [np.sqrt((np.array(e) ** 2).mean(axis=0)) for e in (ours, theirs, linear)]
    assert (rms[0] <= 1.001 * rms[1]).all()
    # The linear solution minimises an algebraic error: clearly less accurate.
    assert (rms[2] > 1.5 * rms[0]).all()


def test_spots_not_seen_are_left_out():
    rng, poses = _poses(3, 5)
    for truth in poses:
        uv = DISTORTED.project_object(GRID.centres(), truth)
        uv[rng.choice(25, 15, replace=False)] = np.nan
        t, r = _errors(estimate_pose(uv, GRID, DISTORTED), truth)
        assert t < 1e-6 and r < 1e-6


def test_the_centre_correction_removes_the_projected_centre_bias_from_the_pose():
    # Rendered frames at a steep tilt, near: the spots' centroids are not the images of
    # their centres, and the pose from them is biased.
    rng = np.random.default_rng(4)
    camera, plain, fixed = Camera.pal(), [], []
    for _ in range(8):
        truth = target_pose(0.3, np.radians(50), rng.uniform(0, np.pi), rng.uniform(0, np.pi))
        image = render(camera, GRID, truth, rng=rng, noise=0.5, blur=0.6).image
        points = detect_grid(image, (5, 5), reference=camera.project_object(GRID.centres(), truth))
        plain.append(_errors(estimate_pose(points, GRID, camera), truth)[0])
        fixed.append(_errors(estimate_pose(points, GRID, camera, correct=True), truth)[0])
    assert np.mean(fixed) < 0.5 * np.mean(plain)


def test_reprojection_error_is_the_distance_to_the_projected_centres():
    truth = target_pose(0.5, 0.3)
    uv = DISTORTED.project_object(GRID.centres(), truth)
    uv[3] += [3.0, 4.0]
    uv[7] = np.nan
    err = reprojection_error(uv, GRID, DISTORTED, truth)
    assert err[3] == pytest.approx(5.0) and np.isnan(err[7])
    np.testing.assert_allclose(np.delete(err, [3, 7]), 0.0, atol=1e-9)


@pytest.mark.parametrize("change, error, match", [
    (lambda uv: uv[:10], ValueError, "points"),
    (lambda uv: np.where(np.arange(25)[:, None] < 22, np.nan, uv), ValueError, "at least 4 finite"),
    (lambda uv: np.where(np.arange(25)[:, None] < 5, uv, np.nan), ValueError, "lie on a line"),
    (lambda uv: uv.astype(str), TypeError, "points"),
])
def test_bad_points_are_refused_by_name(change, error, match):
    uv = DISTORTED.project_object(GRID.centres(), target_pose(0.5))
    with pytest.raises(error, match=match):
        estimate_pose(change(uv), GRID, DISTORTED)


def test_bad_options_are_refused_by_name():
    uv = DISTORTED.project_object(GRID.centres(), target_pose(0.5))
    with pytest.raises(ValueError, match="method"):
        estimate_pose(uv, GRID, DISTORTED, "dlt")
    with pytest.raises(TypeError, match="correct"):
        estimate_pose(uv, GRID, DISTORTED, correct=1)
    with pytest.raises(TypeError, match="target"):
        estimate_pose(uv, "grid", DISTORTED)
    with pytest.raises(TypeError, match="camera"):
        estimate_pose(uv, GRID, None)
