"""The projected-centre bias and the exposure's motion, and their corrections."""

import numpy as np
import pytest

from labkit.vision import (
    Camera,
    DotGrid,
    compensate_exposure,
    correct_centroids,
    detect_spots,
    exposure_shift,
    image_velocity,
    projected_centre_bias,
    render,
    target_pose,
)

CAM = Camera.pal()
SPOT = DotGrid.single_spot(0.01)


def test_no_bias_for_a_frontal_spot_and_a_growing_one_with_tilt():
    assert np.abs(projected_centre_bias(CAM, SPOT, target_pose(0.5))).max() < 1e-6
    sizes = [np.linalg.norm(projected_centre_bias(CAM, SPOT, target_pose(0.5, t)))
             for t in (0.2, 0.4, 0.6, 0.8)]
    assert np.all(np.diff(sizes) > 0) and sizes[-1] > 0.03


def test_bias_scales_with_the_square_of_the_spot_size():
    pose = target_pose(0.5, 0.6)
    small = np.linalg.norm(projected_centre_bias(CAM, DotGrid.single_spot(0.005), pose))
    large = np.linalg.norm(projected_centre_bias(CAM, DotGrid.single_spot(0.010), pose))
    assert large / small == pytest.approx(4.0, rel=0.02)


def test_the_tilted_spot_centroid_shifts_towards_its_nearer_side():
    # Tilted about the camera's x axis: one of the spot's ±y edges comes nearer the
    # camera, is magnified more, and pulls the centroid its way.
    pose = target_pose(0.5, 0.6)
    edges = np.array([[0.0, 0.005, 0.0], [0.0, -0.005, 0.0]])
    depth = (edges @ pose[:3, :3].T + pose[:3, 3])[:, 2]
    near = CAM.project_object(edges[[np.argmin(depth)]], pose)[0] - CAM.project_object([[0, 0, 0.0]], pose)[0]
    bias = projected_centre_bias(CAM, SPOT, pose)[0]
    assert np.sign(bias[1]) == np.sign(near[1]) and abs(bias[0]) < 1e-6


def test_correcting_a_rendered_spot_recovers_its_centre():
    pose = target_pose(0.5, 0.7, 1.0, offset=(0.04, -0.03))
    frame = render(CAM, SPOT, pose, supersample=8)
    c = detect_spots(frame.image).centroids
    assert np.linalg.norm(c - frame.centres) > 0.03
    assert np.linalg.norm(correct_centroids(c, CAM, SPOT, pose) - frame.centres) < 0.01
    with pytest.raises(ValueError, match="spots"):
        correct_centroids(np.zeros((2, 2)), CAM, SPOT, pose)


VEL = np.array([0.3, -0.1, 0.05, 0.0, 0.0, 0.4])  # m/s and rad/s


def test_exposure_shift_is_half_the_exposure_times_the_image_velocity_to_first_order():
    pose = target_pose(0.5, 0.2, offset=(0.02, 0.01))
    v = image_velocity(CAM, SPOT, pose, VEL)
    for T in (0.001, 0.004):
        np.testing.assert_allclose(exposure_shift(CAM, SPOT, pose, VEL, T), -v * T / 2, atol=0.02 * np.abs(v * T).max())
    assert np.abs(exposure_shift(CAM, SPOT, pose, VEL, 0.0)).max() == 0


@pytest.mark.parametrize("exposure", [0.004, 0.012])
def test_knowing_the_exposure_time_compensates_the_motion(exposure):
    rng = np.random.default_rng(4)
    pose = target_pose(0.5, 0.2, offset=(0.02, 0.01))
    frame = render(CAM, SPOT, pose, rng=rng, noise=2.0, blur=0.8, velocity=VEL, exposure=exposure)
    c = detect_spots(frame.image).centroids
    ideal = frame.centres + projected_centre_bias(CAM, SPOT, pose)
    deviation = np.linalg.norm(c - ideal)
    assert deviation > 1.0  # the smear moves the centroid by pixels
    assert np.linalg.norm(c - exposure_shift(CAM, SPOT, pose, VEL, exposure) - ideal) < 0.05
    v = image_velocity(CAM, SPOT, pose, VEL)
    assert np.linalg.norm(compensate_exposure(c, v, exposure) - ideal) < 0.1
    with pytest.raises(ValueError, match="exposure"):
        compensate_exposure(c, v, -1.0)
