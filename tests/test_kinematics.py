"""The PUMA 560's kinematics: the forward kinematics held to the standard DH product
written out here, the inverse to the forward, and the refusals (limits, the wrist
singularity, out of reach)."""

import numpy as np
import pytest

from labkit import geometry
from labkit.kinematics import WRIST_MARGIN, KinematicsRefused, Puma560, world_axes_pose, world_axes_step

ARM = Puma560()
# The PUMA 560's standard DH parameters (Corke, Robotics, Vision and Control): a, d, alpha.
DH = [(0.0, 0.67183, np.pi / 2), (0.4318, 0.0, 0.0), (0.0203, 0.15005, -np.pi / 2),
      (0.0, 0.4318, np.pi / 2), (0.0, 0.0, -np.pi / 2), (0.0, 0.0, 0.0)]


def _dh_product(q):
    T = np.eye(4)
    for (a, d, alpha), theta in zip(DH, q):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
    return T


def _random_joints(rng, n):
    lo, hi = ARM.joint_limits.T
    out = []
    while len(out) < n:
        q = rng.uniform(lo + 0.2, hi - 0.2)
        if abs(q[4]) > 3 * WRIST_MARGIN:
            out.append(q)
    return out


def test_forward_kinematics_is_the_standard_dh_product():
    for q in _random_joints(np.random.default_rng(0), 20) + [ARM.ready, np.zeros(6)]:
        np.testing.assert_allclose(ARM.forward(q), _dh_product(q), atol=1e-12)


def test_the_link_frames_are_the_dh_product_link_by_link_and_end_at_the_gripper():
    for q in _random_joints(np.random.default_rng(5), 5) + [ARM.ready]:
        frames = ARM.link_frames(q)
        assert frames.shape == (7, 4, 4)
        for k in range(7):  # (zip stops at the k-th link: the product of the first k)
            np.testing.assert_allclose(frames[k], _dh_product(q[:k]), atol=1e-12)
        np.testing.assert_allclose(frames[-1], ARM.forward(q), atol=1e-12)


def test_inverse_kinematics_returns_the_joints_it_started_near():
    rng = np.random.default_rng(1)
    for q in _random_joints(rng, 10):
        H = ARM.forward(q)
        found = ARM.inverse(H, q + rng.uniform(-0.05, 0.05, 6))
        np.testing.assert_allclose(ARM.forward(found), H, atol=1e-6)
        np.testing.assert_allclose(found, q, atol=1e-5)


def test_a_small_correction_moves_the_gripper_by_it_and_the_joints_a_little():
    correction = geometry.from_pose_vector([0.01, -0.005, 0.002, 0.01, 0.0, -0.02])
    q = ARM.move(ARM.ready, correction)
    np.testing.assert_allclose(ARM.forward(q), correction @ ARM.forward(ARM.ready), atol=1e-6)
    assert np.abs(q - ARM.ready).max() < 0.1


def test_corrections_the_arm_must_not_take_are_refused_with_the_reason():
    q = ARM.ready.copy()
    # Joint 5 brought to 2 degrees: the wrist singularity.
    near = q.copy()
    near[4] = np.radians(2.0)
    with pytest.raises(KinematicsRefused, match="wrist singularity"):
        ARM.check(near)
    beyond = q.copy()
    beyond[0] = np.radians(170.0)
    with pytest.raises(KinematicsRefused, match="joint 1 would be at 170.0 deg"):
        ARM.check(beyond)
    # Two metres away: out of reach.
    with pytest.raises(KinematicsRefused, match="out of the arm's reach"):
        ARM.move(q, geometry.transform(None, (2.0, 0.0, 0.0)))
    # A pose whose solution has joint 5 at 1 degree: reached, and refused.
    target = q.copy()
    target[4] = np.radians(1.0)
    with pytest.raises(KinematicsRefused, match="wrist singularity"):
        ARM.inverse(ARM.forward(target), target)
    # (A refusal is a ValueError: one except clause takes every bad value.)
    assert issubclass(KinematicsRefused, ValueError)


@pytest.mark.parametrize("call, error, match", [
    (lambda: ARM.forward([0.0] * 5), ValueError, r"q must hold 6 values \(rad\)"),
    (lambda: ARM.forward("q"), TypeError, "q must"),
    (lambda: ARM.link_frames([0.0] * 7), ValueError, r"q must hold 6 values \(rad\)"),
    (lambda: ARM.inverse(np.eye(3), ARM.ready), ValueError, "4x4"),
    (lambda: ARM.move(ARM.ready, "H"), TypeError, "correction must"),
])
def test_bad_arguments_are_refused_by_name(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_world_axes_increments_of_a_correction_reach_the_corrected_pose():
    rng = np.random.default_rng(4)
    for _ in range(20):
        H = geometry.from_pose_vector(np.r_[rng.uniform(-0.8, 0.8, 3), rng.uniform(-2, 2, 3)])
        D = geometry.from_pose_vector(np.r_[rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.5, 0.5, 3)])
        step = world_axes_step(D, H)
        np.testing.assert_allclose(world_axes_pose(H, step), D @ H, atol=1e-12)
        # The rotation axes take the correction's rotation vector unchanged.
        np.testing.assert_allclose(step[3:], geometry.pose_vector(D)[3:], atol=1e-12)


def test_on_turned_axes_the_increments_are_those_of_the_axes_own_coordinates():
    """Once the rotation axes have turned, the correction's rotation vector is not the
    change of their coordinates; with the axes' start given, the increments reach the
    corrected pose from the axes' present offsets."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    for _ in range(20):
        S = geometry.from_pose_vector(np.r_[rng.uniform(-0.8, 0.8, 3), rng.uniform(-2, 2, 3)])
        offset = np.r_[rng.uniform(-0.1, 0.1, 3), rng.uniform(-1, 1, 3)]
        H = world_axes_pose(S, offset)
        D = geometry.from_pose_vector(np.r_[rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.5, 0.5, 3)])
        step = world_axes_step(D, H, S)
        np.testing.assert_allclose(world_axes_pose(S, offset + step), D @ H, atol=1e-12)
        # the reference: the rotation vector of the corrected orientation relative to the start, by scipy
        goal = Rotation.from_matrix((D @ H)[:3, :3] @ S[:3, :3].T).as_rotvec()
        np.testing.assert_allclose(offset[3:] + step[3:], goal, atol=1e-12)
    # past half a turn the coordinates go on instead of wrapping
    S = np.eye(4)
    H = world_axes_pose(S, [0, 0, 0, 0, 0, 3.1])
    turn = geometry.from_pose_vector([0, 0, 0, 0, 0, 0.1])
    np.testing.assert_allclose(world_axes_step(turn, H, S)[3:], [0, 0, 0.1], atol=1e-12)


def test_the_rates_of_the_rotation_coordinates_are_the_angular_velocity_mapped_by_the_inverse_jacobian():
    from scipy.spatial.transform import Rotation

    from labkit.kinematics import _rotation_rates

    rng = np.random.default_rng(6)
    for r in (np.zeros(3), np.array([1e-8, 0, 0]), *rng.uniform(-1.5, 1.5, (5, 3))):
        w, h = rng.normal(size=3), 1e-6
        ahead = (Rotation.from_rotvec(h * w) * Rotation.from_rotvec(r)).as_rotvec()
        behind = (Rotation.from_rotvec(-h * w) * Rotation.from_rotvec(r)).as_rotvec()
        np.testing.assert_allclose(_rotation_rates(w, r), (ahead - behind) / (2 * h), atol=1e-8)


def test_a_turn_about_the_gripper_shows_on_the_rotation_axes_only():
    H = geometry.from_pose_vector([0.6, -0.2, 0.4, 0.3, 2.0, -0.5])
    turn = geometry.transform(geometry.from_pose_vector([0, 0, 0, 0.1, -0.05, 0.2])[:3, :3])
    p = H[:3, 3]
    D = geometry.transform(turn[:3, :3], p - turn[:3, :3] @ p)  # the turn, about axes through p
    step = world_axes_step(D, H)
    np.testing.assert_allclose(step[:3], 0.0, atol=1e-15)
    np.testing.assert_allclose(step[3:], [0.1, -0.05, 0.2], atol=1e-12)
    # A translation moves the origin by itself, whatever the orientation.
    np.testing.assert_allclose(world_axes_step(geometry.transform(None, [0.01, 0.02, -0.03]), H),
                               [0.01, 0.02, -0.03, 0, 0, 0], atol=1e-15)


def test_a_joint_past_its_limit_is_refused_not_taken_a_turn_back():
    """The solver would return joint 6 at 267° as -93°, inside its limits: a whole turn
    in one step. The angle is kept within half a turn of where the joint is."""
    q = ARM.ready.copy()
    q[5] = np.radians(265.0)
    H = ARM.forward(q)
    turn = H @ geometry.from_pose_vector([0, 0, 0, 0, 0, np.radians(2.0)]) @ geometry.inverse(H)
    with pytest.raises(KinematicsRefused, match=r"joint 6 would be at 267.0 deg"):
        ARM.move(q, turn)
    back = ARM.move(q, geometry.inverse(turn))  # the other way is free
    assert np.degrees(back[5]) == pytest.approx(263.0, abs=1e-4)
