"""Image-based servoing's building blocks (labkit.ibvs), against references written here:
a pinhole projection of 3-D points, finite differences of it, OpenCV's projectPoints for
a distorted lens, a kinematic servo loop, and the closed forms of the first step for a
rotation about the optical axis."""

import math

import cv2
import numpy as np
import pytest

from labkit import geometry, ibvs, vision

GRID = vision.DotGrid()  # the paper's 5×5 template, 8 cm across
#: The desired camera pose in the target's frame: 0.5 m in front of its printed face,
#: looking at its centre (the template's z points away from the camera, into the target).
WORLD_H_DESIRED = geometry.from_pose_vector([0.0, 0.0, -0.5, 0.0, 0.0, 0.0])


def _see(world_H_cam, points=None):
    """Features (N, 2) and depths (N,) of the template's centres from a camera pose:
    the pinhole model written out, P_c = Rᵀ (P_w - t), x = X/Z, y = Y/Z."""
    P = GRID.centres() if points is None else points
    R, t = world_H_cam[:3, :3], world_H_cam[:3, 3]
    Pc = (P - t) @ R
    return Pc[:, :2] / Pc[:, 2:], Pc[:, 2]


S_STAR, Z_STAR = _see(WORLD_H_DESIRED)


def _servo(offset, interaction, gain, steps):
    """The kinematic image-based loop: the camera starts at ʷH_d · from_pose_vector(offset),
    sees exact features and moves by from_pose_vector(gain · camera_motion) each step.
    Returns the final pose and the camera's distance from the target's plane per step."""
    world_H_cam = WORLD_H_DESIRED @ geometry.from_pose_vector(offset)
    distance, lateral = [], []
    for _ in range(steps):
        s, Z = _see(world_H_cam)
        assert Z.min() > 0, "the target went behind the camera"
        delta = ibvs.camera_motion(s, S_STAR, Z, desired_depths=Z_STAR, interaction=interaction)
        world_H_cam = world_H_cam @ geometry.from_pose_vector(gain * delta)
        distance.append(-world_H_cam[2, 3])
        lateral.append(float(np.hypot(*world_H_cam[:2, 3])))
    return world_H_cam, np.array(distance), np.array(lateral)


# --- the features ------------------------------------------------------------------------


def test_features_of_an_ideal_pinhole_are_the_centred_scaled_pixels():
    camera = vision.Camera(800.0, 780.0, 383.5, 287.5)
    uv = np.array([[383.5, 287.5], [0.0, 0.0], [700.0, 100.0]])
    expected = np.column_stack([(uv[:, 0] - 383.5) / 800.0, (uv[:, 1] - 287.5) / 780.0])
    np.testing.assert_allclose(ibvs.features(uv, camera), expected, rtol=0, atol=1e-15)


def test_features_undo_the_lens_distortion_that_opencv_applies():
    camera = vision.Camera(700.0, 700.0, 380.0, 290.0, dist=(-0.25, 0.08, 0.001, -0.0005, 0.0))
    rng = np.random.default_rng(3)
    P = np.column_stack([rng.uniform(-0.2, 0.2, 30), rng.uniform(-0.15, 0.15, 30), rng.uniform(0.5, 1.0, 30)])
    uv, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), camera.K, camera.dist_coeffs)
    np.testing.assert_allclose(ibvs.features(uv.reshape(-1, 2), camera), P[:, :2] / P[:, 2:], rtol=0, atol=1e-10)


def test_target_features_and_depths_are_the_pinhole_projection_of_the_centres():
    world_H_cam = WORLD_H_DESIRED @ geometry.from_pose_vector([0.02, -0.01, 0.05, 0.1, -0.2, 0.3])
    cam_H_obj = geometry.inverse(world_H_cam)  # the target's frame is the world here
    s, Z = _see(world_H_cam)
    np.testing.assert_allclose(ibvs.target_features(cam_H_obj, GRID), s, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ibvs.target_depths(cam_H_obj, GRID), Z, rtol=0, atol=1e-15)


# --- the interaction matrix -----------------------------------------------------------------


def test_interaction_matrix_is_written_as_chaumette_and_hutchinson_give_it():
    x, y, Z = 0.2, -0.1, 2.0
    expected = [[-1 / Z, 0, x / Z, x * y, -(1 + x * x), y], [0, -1 / Z, y / Z, 1 + y * y, -x * y, -x]]
    np.testing.assert_allclose(ibvs.interaction_matrix([[x, y]], [Z]), expected, rtol=0, atol=1e-15)
    # rows (x1, y1, x2, y2, ...), and one depth may stand for all
    L = ibvs.interaction_matrix([[x, y], [0.0, 0.0]], Z)
    assert L.shape == (4, 6)
    np.testing.assert_allclose(L[:2], expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_interaction_matrix_is_the_derivative_of_the_projection(seed):
    """Central differences of the real projection: the camera moves by the twist
    (v, ω) for ±dt, ʷH_c' = ʷH_c · from_pose_vector((v, ω)·dt), the still points are
    projected again, and Δs / (2 dt) is compared with L · (v, ω)."""
    rng = np.random.default_rng(seed)
    world_H_cam = geometry.from_pose_vector(np.concatenate([rng.normal(0, 0.3, 3), rng.normal(0, 0.5, 3)]))
    n = 12
    Pc = np.column_stack([rng.uniform(-0.4, 0.4, n), rng.uniform(-0.3, 0.3, n), rng.uniform(0.3, 3.0, n)])
    P = geometry.apply(world_H_cam, Pc)
    twist = np.concatenate([rng.normal(0, 0.2, 3), rng.normal(0, 0.5, 3)])  # m/s, rad/s
    dt = 1e-5
    s_plus, _ = _see(world_H_cam @ geometry.from_pose_vector(twist * dt), P)
    s_minus, _ = _see(world_H_cam @ geometry.from_pose_vector(-twist * dt), P)
    numeric = ((s_plus - s_minus) / (2 * dt)).ravel()
    s, Z = _see(world_H_cam, P)
    np.testing.assert_allclose(s, Pc[:, :2] / Pc[:, 2:], atol=1e-12)
    predicted = ibvs.interaction_matrix(s, Z) @ twist
    assert np.linalg.norm(predicted - numeric) / np.linalg.norm(numeric) < 1e-8


def test_moving_the_camera_right_moves_the_features_left():
    # the sign convention the docstring states: vx > 0 gives ẋ < 0 for every point
    L = ibvs.interaction_matrix([[0.1, 0.1], [-0.2, 0.0], [0.0, 0.3]], [1.0, 2.0, 0.5])
    assert np.all((L @ [1.0, 0, 0, 0, 0, 0])[0::2] < 0)


# --- the camera's displacement -----------------------------------------------------------------


@pytest.mark.parametrize("scale", [1e-2, 1e-3, 1e-4])
def test_camera_motion_is_the_position_based_difference_to_first_order(scale):
    """For a small offset from the desired pose the displacement is ΔH_C = ᶜH_o · H_d⁻¹
    (§3.3) up to terms of second order in the offset."""
    offset = np.random.default_rng(7).normal(size=6)
    offset *= scale / np.linalg.norm(offset)
    desired = geometry.inverse(WORLD_H_DESIRED)
    cam_H_obj = geometry.from_pose_vector(offset) @ desired
    delta = ibvs.camera_motion(ibvs.target_features(cam_H_obj, GRID), ibvs.target_features(desired, GRID),
                               ibvs.target_depths(cam_H_obj, GRID))
    reference = geometry.pose_vector(geometry.difference(cam_H_obj, desired))
    assert np.linalg.norm(delta - reference) < 5 * scale**2


@pytest.mark.parametrize("interaction", ibvs.INTERACTIONS)
@pytest.mark.parametrize("offset", [
    [0.01, -0.01, 0.02, 0.03, -0.03, 0.05],  # small, in all six coordinates (m, rad)
    [0.05, -0.04, 0.1, 0.2, -0.2, 0.4],  # moderate
    [-0.08, 0.06, -0.15, -0.3, 0.25, -0.8],  # moderate, the other way, nearer the target
])
def test_the_kinematic_loop_converges_to_the_desired_pose(offset, interaction):
    world_H_cam, _, _ = _servo(offset, interaction, gain=0.5, steps=120)
    rotation, translation = geometry.transform_error(world_H_cam, WORLD_H_DESIRED)
    assert rotation < 1e-6 and translation < 1e-6


@pytest.mark.parametrize("degrees", [90.0, 170.0])
def test_first_step_for_a_rotation_about_the_optical_axis(degrees):
    """The camera turned by θ about its optical axis, the target parallel to the image
    (all depths Z): each feature s must go to s* = Rot(θ) s along the chord s* - s.

    * "current", L(s, Z): its ωz column moves s along J s, tangent to the circle through
      s, and its vz column along s / Z, radially; the chord's tangential part is r sin θ,
      its radial part r (cos θ - 1), inwards: δ = (0, 0, Z (cos θ - 1), 0, 0, -sin θ),
      a retreat, and almost no rotation near π.
    * "desired", L(s*, Z*): the same in s*'s own basis, where the radial part is
      outwards: δ = (0, 0, Z (1 - cos θ), 0, 0, -sin θ), an advance.
    * "mean": its ωz column is J (s + s*) / 2, parallel to the chord (s + s* ⟂ s* - s
      as |s| = |s*|), so a pure rotation solves the equations exactly:
      δ = (0, 0, 0, 0, 0, -2 tan(θ/2)).
    """
    theta = math.radians(degrees)
    s, Z = _see(WORLD_H_DESIRED @ geometry.from_pose_vector([0, 0, 0, 0, 0, theta]))
    expected = {"current": [0, 0, 0.5 * (math.cos(theta) - 1), 0, 0, -math.sin(theta)],
                "desired": [0, 0, 0.5 * (1 - math.cos(theta)), 0, 0, -math.sin(theta)],
                "mean": [0, 0, 0, 0, 0, -2 * math.tan(theta / 2)]}
    for interaction, delta in expected.items():
        got = ibvs.camera_motion(s, S_STAR, Z, desired_depths=Z_STAR, interaction=interaction)
        np.testing.assert_allclose(got, delta, rtol=0, atol=1e-12, err_msg=interaction)


def test_a_rotation_near_pi_about_the_optical_axis_makes_the_camera_retreat():
    """The known failure of L̂ = L(s, Z) (Chaumette 1998; Chaumette & Hutchinson 2006,
    Part I): turned by 170° about its optical axis, the camera is first sent backwards
    by almost twice its distance per unit gain and turned by only sin 170° = 0.17 rad
    (the closed form above). At a gain of 0.1 it backs away along the optical axis,
    staying on it, to more than ten times its distance (8.1 m from 0.5 m, measured)
    before the rotation, growing as the features shrink towards the centre, takes
    over and brings it back. (At π exactly it would retreat for ever; at gains of 0.2
    and 1 the steps overshoot and the target ends up behind the camera.)"""
    world_H_cam, distance, lateral = _servo([0, 0, 0, 0, 0, math.radians(170)], "current", gain=0.1, steps=300)
    assert distance.max() > 10 * 0.5
    assert lateral.max() < 1e-9  # straight back along the optical axis
    rotation, translation = geometry.transform_error(world_H_cam, WORLD_H_DESIRED)
    assert rotation < 1e-6 and translation < 1e-6  # and, here, back in the end


def test_a_quarter_turn_current_retreats_where_the_mean_turns_in_place():
    """Turned by 90° about the optical axis, at a gain of 0.1. With "current" the camera
    backs away along its axis, by 46 % of its distance (0.73 m from 0.5 m, measured),
    then returns; with "mean" every step is a pure rotation about the optical axis (the
    closed form above holds at every step, since the depths stay equal), so the camera
    never leaves its place. Both reach the desired pose, the mean in fewer steps."""
    quarter = [0, 0, 0, 0, 0, math.radians(90)]
    current, distance_c, lateral_c = _servo(quarter, "current", gain=0.1, steps=250)
    mean, distance_m, lateral_m = _servo(quarter, "mean", gain=0.1, steps=250)
    assert distance_c.max() > 1.4 * 0.5
    assert np.abs(distance_m - 0.5).max() < 1e-12 and lateral_m.max() < 1e-12
    assert lateral_c.max() < 1e-12  # the retreat too is along the axis
    for world_H_cam in (current, mean):
        rotation, translation = geometry.transform_error(world_H_cam, WORLD_H_DESIRED)
        assert rotation < 1e-6 and translation < 1e-6
    settled_c = np.flatnonzero(np.abs(distance_c - 0.5) > 1e-6)[-1]
    assert settled_c > 100  # the retreat takes time to undo; the mean had none


# --- bad input ---------------------------------------------------------------------------


PAL = vision.Camera.pal()
FOUR = [[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]]


@pytest.mark.parametrize("call, raises, match", [
    (lambda: ibvs.features([["a", "b"]], PAL), TypeError, r"pixels must hold real numbers \(a number in px\)"),
    (lambda: ibvs.features([[1.0, 2.0]], "camera"), TypeError, r"camera must be a labkit.vision.Camera, got 'camera'"),
    (lambda: ibvs.features([1.0, 2.0, 3.0], PAL), ValueError, r"pixels must have shape \(N, 2\), got \(3,\)"),
    (lambda: ibvs.features(np.zeros((0, 2)), PAL), ValueError, r"pixels must hold at least one point"),
    (lambda: ibvs.features([[math.nan, 1.0]], PAL), ValueError, r"pixels must be finite \(a number in px\)"),
    (lambda: ibvs.interaction_matrix(FOUR, "1"), TypeError, r"depths must hold numbers \(a number in m\)"),
    (lambda: ibvs.interaction_matrix([[True, 0.1]], 1.0), TypeError, r"features must hold"),
    (lambda: ibvs.interaction_matrix(FOUR, [1.0, 1.0, -0.5, 1.0]), ValueError,
     r"depths must be >= 1e-06 m everywhere \(points in front of the camera\), got -0.5 for point 2"),
    (lambda: ibvs.interaction_matrix(FOUR, [1.0, 1.0]), ValueError,
     r"depths must be one depth per point, shape \(4,\), m, or a single number, got shape \(2,\)"),
    (lambda: ibvs.interaction_matrix([[0.0, 0.0], [400.0, 3e3]], 1.0), ValueError,
     r"features must be normalised image coordinates within ±1000 \(x = X/Z, dimensionless\), "
     r"got \[400.0, 3000.0\] for point 1; pixels\? use ibvs.features"),
    (lambda: ibvs.camera_motion(FOUR, FOUR, 1.0, interaction=1), TypeError, r"interaction must be a string"),
    (lambda: ibvs.camera_motion(FOUR, FOUR, 1.0, interaction="median"), ValueError, r"interaction must be one of"),
    (lambda: ibvs.camera_motion(FOUR[:2], FOUR[:2], 1.0), ValueError,
     r"features must hold at least 3 points \(N, 2\).*got 2"),
    (lambda: ibvs.camera_motion(FOUR, FOUR[:3], 1.0), ValueError, r"desired must have the shape of features, \(4, 2\), "
                                                                  r"got \(3, 2\)"),
    (lambda: ibvs.camera_motion(FOUR, FOUR, 0.0), ValueError, r"depths must be >= 1e-06 m everywhere"),
    (lambda: ibvs.camera_motion(FOUR, FOUR, 1.0, desired_depths=[1.0, 2.0, 3.0, "4"]), TypeError,
     r"desired_depths must hold"),
    (lambda: ibvs.camera_motion(FOUR, FOUR, 1.0, interaction="mean"), ValueError,
     r"desired_depths .* are needed by interaction='mean', got None"),
    (lambda: ibvs.target_depths(np.eye(4), GRID.centres()), TypeError, r"target must be a labkit.vision.DotTarget"),
    (lambda: ibvs.target_depths(np.eye(3), GRID), ValueError, r"cam_H_obj must be a 4x4 homogeneous transform"),
    (lambda: ibvs.target_features("H", GRID), TypeError, r"cam_H_obj must hold numbers \(a number in m\)"),
    (lambda: ibvs.target_features(np.eye(4), GRID), ValueError, r"depths must be >= 1e-06 m everywhere"),
])
def test_bad_input_is_refused_by_name(call, raises, match):
    with pytest.raises(raises, match=match) as info:
        call()
    assert type(info.value) is raises


def test_collinear_points_give_the_smallest_displacement_not_an_error():
    # three points on a line leave L without full rank: lstsq's minimum-norm answer
    line = [[-0.1, 0.0], [0.0, 0.0], [0.1, 0.0]]
    delta = ibvs.camera_motion(line, [[-0.1, 0.01], [0.0, 0.01], [0.1, 0.01]], 1.0)
    assert np.isfinite(delta).all() and delta.shape == (6,)
