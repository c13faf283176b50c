"""Hand-eye calibration ᶜH_G: a synthetic ground truth recovered by every OpenCV method,
exactly from exact poses and within 0.1° and 0.5 mm from poses estimated on noisy image
points; motions that cannot determine it refused with the reason."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from labkit import geometry
from labkit.vision import Camera, DotGrid, estimate_pose
from labkit.vision import hand_eye
from labkit.vision.hand_eye import (METHODS, HandEye, HandEyeComparison, calibrate_hand_eye, compare_hand_eye,
                                    hand_eye_stations)

#: The synthetic truth: a camera 8 cm in front of the gripper, turned 86° about its axis.
CAM_H_GRIPPER = geometry.transform(Rotation.from_rotvec([0.1, -0.2, 1.5]), [0.03, -0.05, 0.08])
#: The template on the table, facing up, 0.6 m in front of the robot's base.
WORLD_H_TARGET = geometry.transform(Rotation.from_rotvec([math.pi, 0.0, 0.0]), [0.6, 0.1, 0.0])


def _errors(H, reference=CAM_H_GRIPPER):
    """Rotation, deg, and translation, mm, of H from the reference (written out here)."""
    R = H[:3, :3].T @ reference[:3, :3]
    angle = math.degrees(math.acos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return angle, 1e3 * float(np.linalg.norm(H[:3, 3] - reference[:3, 3]))


def _stations(seed, n=10, **options):
    return hand_eye_stations(np.random.default_rng(seed), CAM_H_GRIPPER, WORLD_H_TARGET, n, **options)


def _turned(turns, seed=0):
    """Robot poses turned from one start by ``(axis, angle in deg)`` each, moved a few
    centimetres, and the exact ᶜH_o."""
    rng = np.random.default_rng(seed)
    start = geometry.compose(WORLD_H_TARGET, geometry.inverse(geometry.transform(None, [0, 0, 0.3])), CAM_H_GRIPPER)
    W = []
    for axis, angle in turns:
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        W.append(geometry.compose(start, geometry.transform(Rotation.from_rotvec(np.radians(angle) * axis),
                                                            rng.uniform(-0.05, 0.05, 3))))
    C = [geometry.compose(CAM_H_GRIPPER, geometry.inverse(w), WORLD_H_TARGET) for w in W]
    return np.array(W), np.array(C)


def _about_one_axis(axis, angles_deg):
    return _turned([(axis, a) for a in angles_deg])


def test_the_chain_takes_a_template_point_to_the_camera_step_by_step():
    # ᶜH_o = ᶜH_G · (ᵂH_G)⁻¹ · ᵂH_o: a template point to the world, to the gripper, to the camera.
    s = _stations(0, 3)
    p_target = np.array([0.02, -0.04, 0.0])
    for W, C in zip(s.world_H_gripper, s.cam_H_target):
        p_world = WORLD_H_TARGET[:3, :3] @ p_target + WORLD_H_TARGET[:3, 3]
        p_gripper = W[:3, :3].T @ (p_world - W[:3, 3])
        p_cam = CAM_H_GRIPPER[:3, :3] @ p_gripper + CAM_H_GRIPPER[:3, 3]
        np.testing.assert_allclose(C[:3, :3] @ p_target + C[:3, 3], p_cam, atol=1e-12)
        assert C[2, 3] == pytest.approx(0.25)  # the stations' distance (the default)


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_recovers_the_truth_from_exact_poses(method):
    s = _stations(1)
    result = calibrate_hand_eye(s.world_H_gripper, s.cam_H_target, method)
    assert isinstance(result, HandEye) and result.method == method
    rotation, translation = _errors(result.cam_H_gripper)
    assert rotation < 1e-6 and translation < 1e-3  # 1e-6 deg and 1e-6 m
    np.testing.assert_allclose(result.gripper_H_cam, np.linalg.inv(CAM_H_GRIPPER), atol=1e-9)
    np.testing.assert_allclose(result.world_H_target, WORLD_H_TARGET, atol=1e-9)
    assert result.pairs.shape == (45, 2) and result.rotation_residuals.shape == (45,)
    assert result.rotation_residuals.max() < 1e-6 and result.translation_residuals.max() < 1e-6
    with pytest.raises(ValueError, match="read-only"):
        result.cam_H_gripper[0, 3] = 1.0


def test_opencvs_direction_is_inverted_into_cam_H_gripper():
    # The transform found takes gripper coordinates to camera ones: the gripper's origin
    # lands where the truth puts it in the camera frame, not at minus it.
    s = _stations(2)
    result = calibrate_hand_eye(s.world_H_gripper, s.cam_H_target)
    origin = result.cam_H_gripper @ [0.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(origin[:3], [0.03, -0.05, 0.08], atol=1e-9)


def test_the_residuals_are_those_of_AX_equals_XB_pair_by_pair():
    # Reference: every pair written out with np.linalg.inv, on poses with noise added.
    rng = np.random.default_rng(3)
    s = _stations(3, 5)
    W = [geometry.compose(w, geometry.from_pose_vector(np.r_[rng.normal(0, 1e-3, 3), rng.normal(0, 1e-3, 3)]))
         for w in s.world_H_gripper]
    result = calibrate_hand_eye(W, s.cam_H_target)
    X = np.linalg.inv(result.cam_H_gripper)
    k = 0
    for i in range(5):
        for j in range(i + 1, 5):
            A = np.linalg.inv(W[i]) @ W[j]
            B = s.cam_H_target[i] @ np.linalg.inv(s.cam_H_target[j])
            assert tuple(result.pairs[k]) == (i, j)
            rotation, translation = _errors(A @ X, X @ B)
            assert result.rotation_residuals[k] == pytest.approx(rotation, abs=1e-6)
            assert result.translation_residuals[k] == pytest.approx(translation, abs=1e-6)
            k += 1
    assert result.rotation_residuals.max() > 0.01  # the noise shows (0.06 deg rms on each pose)


def test_a_station_moved_after_the_fact_shows_in_its_pairs_residuals():
    s = _stations(4, 8)
    W = s.world_H_gripper.copy()
    W[5, :3, 3] += [0.004, 0.0, 0.0]  # the robot's reported pose 4 mm off at station 5
    result = calibrate_hand_eye(W, s.cam_H_target)
    with_5 = (result.pairs == 5).any(axis=1)
    assert result.translation_residuals[with_5].min() > result.translation_residuals[~with_5].max()


def test_robot_poses_in_the_wrong_direction_show_in_the_residuals_or_are_refused():
    # ᴳH_W given for ᵂH_G: no rigid X fits; what the methods answer leaves residuals of
    # degrees where the right poses leave 1e-12, and Park's answer is a reflection.
    s = _stations(13)
    inverted = [np.linalg.inv(W) for W in s.world_H_gripper]
    comparison = compare_hand_eye(inverted, s.cam_H_target)
    assert "park" in comparison.failures and "ᵂH_G, gripper to world" in comparison.failures["park"]
    assert comparison.results and all(r.rotation_rms > 5.0 for r in comparison.results.values())


def test_noisy_poses_give_the_truth_within_a_tenth_of_a_degree_and_half_a_millimetre():
    # Both poses with noise: 0.1 mm per axis, 0.02 deg per axis.
    rng = np.random.default_rng(5)
    s = _stations(5)

    def noisy(H):
        return geometry.compose(H, geometry.from_pose_vector(
            np.r_[rng.normal(0, 1e-4, 3), rng.normal(0, math.radians(0.02), 3)]))

    comparison = compare_hand_eye([noisy(H) for H in s.world_H_gripper], [noisy(H) for H in s.cam_H_target])
    rotation, translation = _errors(comparison.results[comparison.best].cam_H_gripper)
    assert rotation < 0.1 and translation < 0.5


@pytest.mark.parametrize("seed", range(5))
def test_poses_estimated_from_noisy_spots_give_the_truth_within_tolerance(seed):
    # ᶜH_o from the 5x5 grid's projected centres with 0.1 px of noise, PAL camera; 30
    # stations at 0.22 m, ±30 deg. Over 20 seeds the comparison's best method was within
    # 0.075 deg and 0.27 mm (median 0.046 deg, 0.14 mm).
    rng = np.random.default_rng(100 + seed)
    camera, grid = Camera.pal(), DotGrid()
    s = hand_eye_stations(rng, CAM_H_GRIPPER, WORLD_H_TARGET, 30, distance=0.22, max_offset=0.005)
    estimated = []
    for C in s.cam_H_target:
        uv = camera.project_object(grid.centres(), C)
        assert (uv > 0).all() and (uv < [camera.width, camera.height]).all()  # in view
        estimated.append(estimate_pose(uv + rng.normal(0.0, 0.1, uv.shape), grid, camera))
    comparison = compare_hand_eye(s.world_H_gripper, estimated)
    rotation, translation = _errors(comparison.results[comparison.best].cam_H_gripper)
    assert rotation < 0.1 and translation < 0.5
    assert _errors(comparison.results[comparison.best].world_H_target, WORLD_H_TARGET)[1] < 1.0


def test_the_comparison_reports_all_five_methods_as_calibrate_does():
    s = _stations(6)
    comparison = compare_hand_eye(s.world_H_gripper, s.cam_H_target)
    assert isinstance(comparison, HandEyeComparison)
    assert set(comparison.results) == set(METHODS) and not comparison.failures
    table = comparison.table(CAM_H_GRIPPER)
    assert table["method"] == list(METHODS)
    assert all(len(column) == 5 for column in table.values())
    assert max(table["rotation_error_deg"]) < 1e-6 and max(table["translation_error_mm"]) < 1e-6
    for name in METHODS:
        alone = calibrate_hand_eye(s.world_H_gripper, s.cam_H_target, name)
        np.testing.assert_array_equal(alone.cam_H_gripper, comparison.results[name].cam_H_gripper)
    assert "rotation_error_deg" not in comparison.table()
    text = str(comparison)
    assert all(name in text for name in METHODS) and "(best)" in text


def test_tsai_is_refused_for_small_motions_and_reported_as_failed():
    # Within ±8 deg no two stations are 17.25 deg apart: OpenCV's Tsai would return the identity.
    s = _stations(7, 10, max_angle=math.radians(8.0))
    with pytest.raises(ValueError, match=r"method 'tsai'.*less than 17.25 deg"):
        calibrate_hand_eye(s.world_H_gripper, s.cam_H_target, "tsai")
    comparison = compare_hand_eye(s.world_H_gripper, s.cam_H_target)
    assert set(comparison.failures) == {"tsai"} and set(comparison.results) == set(METHODS) - {"tsai"}
    assert math.isnan(comparison.table()["rotation_rms_deg"][0]) and "17.25" in comparison.table()["failure"][0]
    assert "failed" in str(comparison)


@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 0.6, 0.8)])
def test_rotations_about_one_axis_are_refused(axis):
    W, C = _about_one_axis(axis, [0, 20, -15, 35, 10])
    with pytest.raises(ValueError, match=r"world_H_gripper: the rotation axes .* nearly parallel.*about different axes"):
        calibrate_hand_eye(W, C)
    with pytest.raises(ValueError, match=r"nearly parallel"):
        compare_hand_eye(W, C)


def test_axes_a_few_degrees_apart_are_refused_and_farther_accepted():
    # Two 30 deg motions whose axes are 3 deg apart (the third, between them, turns by
    # 1.6 deg and does not count): the spread is the angle between the axes.
    tilt = math.radians(3.0)
    W, C = _turned([((1, 0, 0), 0.0), ((1, 0, 0), 30.0), ((math.cos(tilt), math.sin(tilt), 0), 30.0)])
    with pytest.raises(ValueError, match=r"spread 3.00 deg, less than 5 deg"):
        calibrate_hand_eye(W, C)
    tilt = math.radians(8.0)
    W, C = _turned([((1, 0, 0), 0.0), ((1, 0, 0), 30.0), ((math.cos(tilt), math.sin(tilt), 0), 30.0)])
    result = calibrate_hand_eye(W, C)
    assert result.axis_spread == pytest.approx(8.0, abs=1e-6)
    assert _errors(result.cam_H_gripper)[0] < 1e-6  # exact data: even 8 deg determine it


def test_tiny_rotations_and_pure_translations_are_refused():
    W, C = _about_one_axis((0, 0, 1), [0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"rotations between stations are all tiny \(the largest 0.00 deg"):
        calibrate_hand_eye(W, C)
    W, C = _turned([((1, 0, 0), 0.0), ((0, 1, 0), 2.0), ((0, 0, 1), 2.0), ((1, 1, 1), -2.0)])  # varied axes
    with pytest.raises(ValueError, match=r"all tiny \(the largest 3.\d\d deg.*rotate the gripper by tens of degrees"):
        calibrate_hand_eye(W, C)
    with pytest.raises(ValueError, match=r"all tiny"):
        _stations(9, 10, max_angle=math.radians(1.0))  # the generator refuses what calibrate would


def test_wrong_arguments_are_refused_by_name():
    s = _stations(10, 4)
    W, C = s.world_H_gripper, s.cam_H_target
    with pytest.raises(TypeError, match=r"world_H_gripper must hold real numbers"):
        calibrate_hand_eye([["a"] * 4] * 4, C)
    with pytest.raises(TypeError, match=r"cam_H_target must hold numbers"):
        calibrate_hand_eye(W, "poses")
    with pytest.raises(TypeError, match=r"method must be a string"):
        calibrate_hand_eye(W, C, 3)
    with pytest.raises(ValueError, match=r"method must be one of"):
        calibrate_hand_eye(W, C, "lenz")
    with pytest.raises(ValueError, match=r"world_H_gripper holds 4 stations and cam_H_target 3"):
        calibrate_hand_eye(W, C[:3])
    with pytest.raises(ValueError, match=r"at least 3 stations, got 2"):
        calibrate_hand_eye(W[:2], C[:2])
    with pytest.raises(ValueError, match=r"cam_H_target must hold one 4x4 transform per station"):
        calibrate_hand_eye(W, C[:, :3])
    scaled = W.copy()
    scaled[2, :3, :3] *= 1.01
    with pytest.raises(ValueError, match=r"world_H_gripper\[2\]'s rotation block must be orthonormal"):
        calibrate_hand_eye(scaled, C)
    far = W.copy()
    far[1, 0, 3] = 1e300
    with pytest.raises(ValueError, match=r"world_H_gripper\[1\]'s translation must lie within ±1000 m"):
        calibrate_hand_eye(far, C)
    with pytest.raises(ValueError, match=r"at most 200 stations"):
        calibrate_hand_eye([np.eye(4)] * 201, [np.eye(4)] * 201)
    with pytest.raises(ValueError, match=r"cam_H_target must be finite"):
        compare_hand_eye(W, np.where(np.eye(4, dtype=bool), np.nan, C))


def test_the_generator_is_seeded_and_checks_its_arguments():
    a, b = _stations(11), _stations(11)
    np.testing.assert_array_equal(a.world_H_gripper, b.world_H_gripper)
    assert not np.array_equal(a.world_H_gripper, _stations(12).world_H_gripper)
    with pytest.raises(TypeError, match=r"rng must be a numpy.random.Generator"):
        hand_eye_stations(1, CAM_H_GRIPPER, WORLD_H_TARGET)
    with pytest.raises(ValueError, match=r"max_angle must be <= 1.0472 rad"):
        hand_eye_stations(np.random.default_rng(0), CAM_H_GRIPPER, WORLD_H_TARGET, max_angle=2.0)
    with pytest.raises(ValueError, match=r"n must be >= 3 stations"):
        hand_eye_stations(np.random.default_rng(0), CAM_H_GRIPPER, WORLD_H_TARGET, 2)
    with pytest.raises(ValueError, match=r"cam_H_gripper must be a 4x4"):
        hand_eye_stations(np.random.default_rng(0), np.eye(3), WORLD_H_TARGET)
    angles = np.degrees(np.linalg.norm(Rotation.from_matrix(a.cam_H_target[:, :3, :3]).as_rotvec(), axis=1))
    assert angles.max() <= 30.0 and angles.max() > 15.0  # ±30 deg about varied axes


def test_constants_state_what_they_are():
    assert math.degrees(hand_eye.TSAI_MIN_ANGLE) == pytest.approx(17.25, abs=0.01)
    assert math.degrees(hand_eye.MIN_AXIS_SPREAD) == pytest.approx(5.0)
    assert hand_eye.DEFAULT_METHOD in METHODS
