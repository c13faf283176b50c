"""Rigid transforms: checked against OpenCV's Rodrigues formula, rotation matrices
written out by hand, and the algebra the conventions promise."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labkit import geometry


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _random_pose(rng):
    rvec = rng.normal(size=3)
    rvec *= rng.uniform(0, np.pi - 1e-3) / np.linalg.norm(rvec)
    R, _ = cv2.Rodrigues(rvec)
    H = np.eye(4)
    H[:3, :3], H[:3, 3] = R, rng.uniform(-1, 1, 3)
    return H, rvec


POSE_VECTORS = st.tuples(*[st.floats(-2, 2)] * 3, *[st.floats(-1.7, 1.7)] * 3).map(np.array)


@pytest.mark.parametrize("seed", range(5))
def test_pose_vector_is_the_translation_and_opencvs_rotation_vector(seed):
    H, rvec = _random_pose(np.random.default_rng(seed))
    p = geometry.pose_vector(H)
    np.testing.assert_allclose(p[:3], H[:3, 3], atol=1e-12)
    np.testing.assert_allclose(p[3:], rvec, atol=1e-9)
    np.testing.assert_allclose(geometry.from_pose_vector(p), H, atol=1e-12)


@given(POSE_VECTORS)
@settings(max_examples=200, deadline=None)
def test_from_pose_vector_matches_opencv_and_round_trips(p):
    H = geometry.from_pose_vector(p)
    R, _ = cv2.Rodrigues(p[3:])
    np.testing.assert_allclose(H[:3, :3], R, atol=1e-9)
    np.testing.assert_allclose(H[:3, 3], p[:3])
    np.testing.assert_allclose(H[3], [0, 0, 0, 1])
    np.testing.assert_allclose(geometry.from_pose_vector(geometry.pose_vector(H)), H, atol=1e-9)


def test_inverse_and_compose_follow_the_frames():
    rng = np.random.default_rng(1)
    aHb, _ = _random_pose(rng)
    bHc, _ = _random_pose(rng)
    cHd, _ = _random_pose(rng)
    np.testing.assert_allclose(geometry.compose(aHb, geometry.inverse(aHb)), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(geometry.inverse(aHb), np.linalg.inv(aHb), atol=1e-12)
    aHc = geometry.compose(aHb, bHc)
    p_c = rng.normal(size=(7, 3))
    # A point of C seen in A, directly and through B.
    np.testing.assert_allclose(geometry.apply(aHc, p_c), geometry.apply(aHb, geometry.apply(bHc, p_c)), atol=1e-12)
    np.testing.assert_allclose(geometry.compose(aHb, bHc, cHd), geometry.compose(aHc, cHd), atol=1e-12)
    assert geometry.apply(aHb, p_c[0]).shape == (3,)


def test_rpy_is_roll_about_x_then_pitch_about_y_then_yaw_about_z():
    rng = np.random.default_rng(2)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi)
        H = geometry.transform(_rz(yaw) @ _ry(pitch) @ _rx(roll))
        np.testing.assert_allclose(geometry.rpy(H), [roll, pitch, yaw], atol=1e-9)


def test_rpy_at_gimbal_lock_still_gives_the_rotation():
    H = geometry.transform(_rz(0.3) @ _ry(np.pi / 2) @ _rx(0.5))
    roll, pitch, yaw = geometry.rpy(H)
    assert pitch == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(_rz(yaw) @ _ry(pitch) @ _rx(roll), H[:3, :3], atol=1e-9)


def test_difference_is_the_motion_from_the_desired_pose_to_the_measured_one():
    rng = np.random.default_rng(3)
    desired, _ = _random_pose(rng)
    motion = geometry.from_pose_vector([0.01, -0.02, 0.005, 0.02, 0.0, -0.01])
    measured = motion @ desired
    np.testing.assert_allclose(geometry.difference(measured, desired), motion, atol=1e-12)
    np.testing.assert_allclose(geometry.difference(desired, desired), np.eye(4), atol=1e-12)


def test_transform_error_is_the_angle_between_orientations_and_the_distance_between_origins():
    rng = np.random.default_rng(5)
    a, _ = _random_pose(rng)
    turn = rng.normal(size=3)
    turn *= 0.3 / np.linalg.norm(turn)
    b = a.copy()
    b[:3, :3] = cv2.Rodrigues(turn)[0] @ a[:3, :3]
    b[:3, 3] += [0.003, -0.004, 0.0]
    angle, distance = geometry.transform_error(b, a)
    assert angle == pytest.approx(0.3) and distance == pytest.approx(0.005)
    assert geometry.transform_error(a, a) == (0.0, 0.0)


def test_average_of_poses_spread_evenly_about_one_is_that_one():
    rng = np.random.default_rng(4)
    centre, _ = _random_pose(rng)
    poses = []
    for _ in range(10):
        d = rng.normal(0, 0.05, 6)
        poses += [geometry.from_pose_vector(d) @ centre, geometry.from_pose_vector(-d) @ centre]
    mean = geometry.average(poses)
    # Rotation by ±d about the same axis is symmetric; the translations of d and -d
    # composed with the centre average to the centre's within the second order of d.
    np.testing.assert_allclose(mean[:3, :3], centre[:3, :3], atol=1e-4)
    np.testing.assert_allclose(mean[:3, 3], centre[:3, 3], atol=5e-3)
    # Weights: all on one pose gives that pose.
    w = np.zeros(len(poses))
    w[3] = 2.0
    np.testing.assert_allclose(geometry.average(poses, w), poses[3], atol=1e-12)


def test_average_of_two_rotations_about_one_axis_is_the_half_way_rotation():
    a = geometry.transform(_rz(0.2), (0.0, 0.0, 1.0))
    b = geometry.transform(_rz(0.8), (0.2, 0.0, 1.0))
    mean = geometry.average([a, b])
    np.testing.assert_allclose(mean[:3, :3], _rz(0.5), atol=1e-12)
    np.testing.assert_allclose(mean[:3, 3], [0.1, 0.0, 1.0])


@pytest.mark.parametrize("value, error, match", [
    ("not", TypeError, "H must"),
    (np.eye(3), ValueError, "4x4"),
    (np.diag([2.0, 1.0, 1.0, 1.0]), ValueError, "orthonormal"),
    (np.diag([-1.0, 1.0, 1.0, 1.0]), ValueError, "determinant"),
    (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), ValueError, "last row"),
    (np.full((4, 4), np.nan), ValueError, "finite"),
])
def test_a_transform_that_is_not_rigid_is_refused_by_name(value, error, match):
    with pytest.raises(error, match=match):
        geometry.inverse(value)


@pytest.mark.parametrize("call, error, match", [
    (lambda: geometry.compose(), ValueError, "at least one"),
    (lambda: geometry.compose(np.eye(4), "x"), TypeError, r"transforms\[1\]"),
    (lambda: geometry.from_pose_vector([1, 2, 3]), ValueError, "6 values"),
    (lambda: geometry.from_pose_vector(["a"] * 6), TypeError, "p must"),
    (lambda: geometry.transform(np.eye(3) * 2), ValueError, "rotation"),
    (lambda: geometry.transform(None, (1, 2)), ValueError, "translation"),
    (lambda: geometry.apply(np.eye(4), np.zeros((3, 2))), ValueError, "points"),
    (lambda: geometry.average(np.zeros((0, 4, 4))), ValueError, "n >= 1"),
    (lambda: geometry.average([np.eye(4)], [-1.0]), ValueError, "weights"),
    (lambda: geometry.average([np.eye(4)], [0.0]), ValueError, "all zero"),
    (lambda: geometry.average([np.eye(4)] * 2, [1.0]), ValueError, "one value per transform"),
])
def test_bad_arguments_are_named(call, error, match):
    with pytest.raises(error, match=match):
        call()
