"""The 6-DOF loop of Fig. 5: convergence, each axis against the 1-DOF multirate
simulation, the calibrations' effect on the pose it settles at, the arm's refusals,
the camera in the loop (rendered images), and the image-based law on the same scenes."""

import numpy as np
import pytest

from labkit import design_plant, geometry, motion, pbvs, pole_placement, sim, vision
from labkit.servo import Servo

HD = vision.target_pose(0.5)  # the target 0.5 m ahead, facing the camera


def _start(*p):
    return geometry.from_pose_vector(p) @ HD


def _world_axes(result, camera_vector):
    """A camera-frame vector on W's axes (the camera's orientation at the start)."""
    return result.camera[0][:3, :3] @ np.asarray(camera_vector, float)


@pytest.mark.parametrize("controller", ["P", "pole placement"])
def test_the_loop_converges_to_the_desired_pose_from_a_step_in_all_six_coordinates(controller):
    c = 0.05 if controller == "P" else pole_placement(design_plant(5), [0.1] * 5)
    r = pbvs.simulate(_start(0.02, -0.01, 0.03, 0.1, -0.15, 0.3), HD, c, n=5, duration=8.0)
    assert r.stopped is None
    assert np.abs(r.final_error).max() < 1e-6
    assert r.source == "simulation"
    # The error at the start is the step itself.
    np.testing.assert_allclose(r.error[0], [0.02, -0.01, 0.03, 0.1, -0.15, 0.3], atol=1e-12)


def test_each_translation_axis_is_the_one_dof_multirate_loop():
    step = np.array([0.02, -0.015, 0.04])
    r = pbvs.simulate(_start(*step, 0, 0, 0), HD, 0.05, n=5, duration=6.0)
    on_axes = _world_axes(r, step)
    for i in range(3):
        one = sim.simulate(on_axes[i], 0.05, n=5, duration=6.0)
        np.testing.assert_allclose(r.axes1[:, i], one.x_c1, atol=1e-12)
        np.testing.assert_allclose(r.destination1[:, i], one.destination1, atol=1e-12)
        np.testing.assert_allclose(r.continuous(28)[1][:, i], one.x_c, atol=1e-12)
    np.testing.assert_allclose(r.axes1[:, 3:], 0.0, atol=1e-12)


@pytest.mark.parametrize("angle", [0.05, 1.5])
def test_a_rotation_about_one_axis_is_the_one_dof_loop_even_when_large(angle):
    """Rotations about one fixed axis add like numbers, so that axis follows the 1-DOF
    loop exactly; the translations it drags along come from the camera's offset."""
    r = pbvs.simulate(_start(0, 0, 0, 0, 0, angle), HD, 0.05, n=5, duration=6.0)
    on_axes = _world_axes(r, [0, 0, angle])
    k = int(np.argmax(np.abs(on_axes)))
    one = sim.simulate(on_axes[k], 0.05, n=5, duration=6.0)
    np.testing.assert_allclose(r.axes1[:, 3 + k], one.x_c1, atol=1e-12)


@pytest.mark.parametrize("angle", [0.01, 0.3])
def test_each_axis_stays_the_one_dof_loop_when_a_large_turn_saturates_it(angle):
    """The servo gives each rotation axis the change of its own coordinate that the
    measured pose asks for, so a speed limit that clips one axis longer than another
    leaves every axis its 1-DOF loop, the limit included."""
    limit = (0.1, 0.2)
    r = pbvs.simulate(_start(0.01, 0, 0, angle, 0, 2 * angle), HD, 0.05, n=5, duration=8.0, speed_limit=limit)
    assert r.stopped is None and np.abs(r.final_error).max() < 1e-5
    clipped = np.abs(r.command[:, 3:]) > limit[1] * 0.028
    assert clipped.any() == (angle > 0.1)  # the large turn is clipped, on some axes longer than others
    goal = r.measured[1]  # each axis's share of the correction: the first measurement
    for i in range(6):
        one = sim.simulate(goal[i], 0.05, n=5, duration=8.0, speed_limit=limit[i >= 3])
        np.testing.assert_allclose(r.axes1[:, i], one.x_c1, atol=1e-12)


def test_a_hand_eye_rotation_error_couples_the_axes():
    """A wrong ᴳĤ_C turns every correction: a step along one axis moves the others on
    the way, in proportion to the error, and the loop still ends at the goal."""

    def dragged(angle):
        hand_eye = geometry.from_pose_vector([0, 0, 0, angle, 0, angle]) @ r0.gripper_H_camera
        r = pbvs.simulate(_start(0.02, 0, 0, 0, 0, 0), HD, 0.05, n=5, duration=8.0, hand_eye_estimate=hand_eye)
        assert np.abs(r.final_error).max() < 1e-6
        x_axis = np.argmax(np.abs(r.measured[1][:3]))
        others = [i for i in range(6) if i != x_axis]
        return np.abs(r.axes1[:, others] - r.axes1[-1, others]).max()

    r0 = pbvs.simulate(_start(0.02, 0, 0, 0, 0, 0), HD, 0.05, n=5, duration=8.0)
    assert dragged(0.0) < 1e-12
    small, large = dragged(0.01), dragged(0.02)
    assert small > 1e-5 and large == pytest.approx(2 * small, rel=0.1)


def test_a_ramp_of_the_object_is_followed_on_its_axis_as_in_one_dof():
    ramp = motion.Ramp(0.01)
    r = pbvs.simulate(HD, HD, 0.05, n=5, duration=5.0, motion=[ramp, None, None, None, None, None])
    one = sim.simulate(ramp, 0.05, n=5, duration=5.0)
    np.testing.assert_allclose(r.axes1[:, 0], one.x_c1, atol=1e-12)


def test_with_wrong_calibrations_it_settles_where_the_estimate_equals_the_desired_pose():
    """A wrong template or camera moves the pose the loop settles at (§3.4); a wrong
    hand-eye transform changes the way there, not the place."""
    camera = vision.Camera.pal()
    wrong_camera = vision.Camera(fx=camera.fx * 1.01, fy=camera.fy * 1.01, cx=camera.cx + 3, cy=camera.cy,
                                 width=camera.width, height=camera.height)
    start = _start(0.01, 0.01, 0.02, 0.05, 0.0, 0.1)
    r = pbvs.simulate(start, HD, 0.05, n=5, duration=10.0, camera_estimate=wrong_camera)
    settled = geometry.inverse(r.camera[-1]) @ r.object[-1]
    seen = camera.project_object(vision.DotGrid().centres(), settled)
    np.testing.assert_allclose(vision.estimate_pose(seen, vision.DotGrid(), wrong_camera), HD, atol=1e-7)
    assert np.abs(r.final_error[:3]).max() > 1e-3  # the true pose is off by millimetres

    hand_eye = geometry.from_pose_vector([0.005, 0.0, 0.0, 0.02, -0.02, 0.0]) @ r.gripper_H_camera
    r = pbvs.simulate(start, HD, 0.05, n=5, duration=10.0, hand_eye_estimate=hand_eye)
    assert np.abs(r.final_error).max() < 1e-6


def test_a_correction_the_arm_must_not_take_stops_the_run_with_the_reason():
    from labkit.kinematics import Puma560

    q = Puma560().ready.copy()
    q[4] = np.radians(8.0)  # the wrist 8 degrees from its singularity
    stopped = []
    for sign in (1, -1):
        r = pbvs.simulate(_start(0, 0, 0, 0, sign * 0.3, 0), HD, 0.05, n=5, duration=4.0, joints=q)
        stopped.append(r.stopped)
    reasons = [s for s in stopped if s]
    assert reasons and "wrist singularity" in reasons[0] and "refused" in reasons[0]
    # Without the kinematics the same run goes on: the six axes alone know no limits.
    r = pbvs.simulate(_start(0, 0, 0, 0, 0.3, 0), HD, 0.05, n=5, duration=4.0, joints=q, kinematics_check=False)
    assert r.stopped is None and r.joints is None


def test_rendered_images_in_the_loop_settle_within_fifty_micrometres():
    r = pbvs.simulate(_start(0.01, -0.01, 0.02, 0.05, -0.05, 0.1), HD, 0.05, n=5, duration=5.0,
                      vision="images")
    assert r.stopped is None
    assert np.abs(r.position_error[-1]).max() < 5e-5 and np.abs(r.final_error[3:]).max() < 1e-3
    # The points it measured are the spots' projections, to a fraction of a pixel.
    camera, grid = vision.Camera.pal(), vision.DotGrid()
    C_o = geometry.inverse(r.camera[3]) @ r.object[3]
    assert np.abs(r.points[3] - camera.project_object(grid.centres(), C_o)).max() < 0.1


def test_a_vision_period_of_one_tick_settles_in_half_the_time_of_five():
    """The paper's best gain at T2 = 5·T1 (K = 0.05) against K = 0.15 at T2 = T1, both
    without overshoot past the 0.2 mm band: fast vision halves the settling time."""
    start = _start(0.02, 0, 0, 0, 0, 0)
    slow = pbvs.simulate(start, HD, 0.05, n=5, duration=4.0)
    fast = pbvs.simulate(start, HD, 0.15, n=1, duration=4.0)
    assert fast.T2 == pytest.approx(0.028)
    t_slow = slow.t[np.flatnonzero(np.abs(slow.error[:, 0]) > 2e-4)[-1]]
    t_fast = fast.t[np.flatnonzero(np.abs(fast.error[:, 0]) > 2e-4)[-1]]
    assert t_fast < 0.5 * t_slow
    assert fast.error[:, 0].min() > -2e-4 and slow.error[:, 0].min() > -2e-4


def test_the_image_based_law_converges_and_its_known_failure_shows():
    small = pbvs.simulate(_start(0.01, -0.01, 0.02, 0.05, -0.05, 0.1), HD, 0.05, n=5, duration=8.0, law="image")
    assert small.stopped is None and np.abs(small.final_error).max() < 1e-6
    # A large turn about the optical axis: with the current interaction matrix the
    # straight-line image trajectories pull the spots towards the centre, which the law
    # reads as the object being farther away: the camera retreats.
    big = pbvs.simulate(_start(0, 0, 0, 0, 0, 1.0), HD, 0.05, n=5, duration=8.0, law="image")
    assert big.error[:, 2].max() > 0.1  # 10 cm or more of retreat, on a 0.5 m distance
    mean = pbvs.simulate(_start(0, 0, 0, 0, 0, 1.0), HD, 0.05, n=5, duration=8.0, law="image", interaction="mean")
    assert np.abs(mean.error[:, 2]).max() < 0.01 and np.abs(mean.final_error).max() < 1e-6


def test_noise_is_seeded_and_settles_at_its_own_level():
    start = _start(0.01, 0, 0, 0, 0, 0)
    a = pbvs.simulate(start, HD, 0.05, duration=6.0, noise_px=0.1, rng=np.random.default_rng(5))
    b = pbvs.simulate(start, HD, 0.05, duration=6.0, noise_px=0.1, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a.error, b.error)
    late = a.position_error[len(a.t) // 2:].std(axis=0)
    assert 1e-7 < late.max() < 1e-4  # tens of micrometres, at most, for 0.1 px
    # The tilt of a target seen face-on is what the centroids fix worst: milliradians.
    assert a.error[len(a.t) // 2:, 3:5].std(axis=0).max() < 5e-3


@pytest.mark.parametrize("kwargs, kind, match", [
    (dict(start="H"), TypeError, r"start must hold"),
    (dict(start=np.eye(3)), ValueError, r"start must be a 4x4"),
    (dict(n=0), ValueError, r"n must be"),
    (dict(law="visual"), ValueError, r"law must be one of"),
    (dict(vision="video"), ValueError, r"vision must be one of"),
    (dict(noise_px=0.1), TypeError, r"noise needs rng"),
    (dict(grey_noise=2.0, rng=np.random.default_rng(0)), ValueError, r"grey_noise applies to vision='images'"),
    (dict(motion=[None] * 5), ValueError, r"motion must hold six"),
    (dict(motion="ramp"), TypeError, r"motion must be a sequence"),
    (dict(speed_limit=-1.0), ValueError, r"speed_limit must be"),
    (dict(controller=[0.05] * 5), ValueError, r"controller must be one controller or six"),
    (dict(start=geometry.from_pose_vector([0, 0, -1.0, 0, 0, 0])), ValueError, r"not in front of the camera"),
])
def test_bad_input_is_refused_naming_the_argument(kwargs, kind, match):
    args = dict(start=HD, desired=HD, controller=0.05)
    args.update(kwargs)
    with pytest.raises(kind, match=match):
        pbvs.simulate(args.pop("start"), args.pop("desired"), args.pop("controller"), duration=0.5, **args)


def test_the_servo_alone_turns_points_into_the_corrections_the_loop_uses():
    servo = Servo(HD, 0.05)
    camera, grid = vision.Camera.pal(), vision.DotGrid()
    C_o = _start(0.01, 0, 0, 0, 0, 0)
    e = servo.error(camera.project_object(grid.centres(), C_o), np.eye(4))
    # W = G here: the camera's x translation on the gripper's axes, no rotation.
    np.testing.assert_allclose(e, [0.01, 0, 0, 0, 0, 0], atol=1e-10)
    np.testing.assert_allclose(servo.step(e), 0.05 * e, atol=1e-15)


def test_a_pose_from_another_estimator_gives_the_same_coordinates():
    servo = Servo(HD, 0.05)
    camera, grid = vision.Camera.pal(), vision.DotGrid()
    C_o = _start(0.01, -0.02, 0.005, 0.03, -0.02, 0.1)
    W_G = geometry.from_pose_vector([0.6, -0.15, 0.65, 0.0, 1.57, 0.0])
    from_points = servo.error(camera.project_object(grid.centres(), C_o), W_G)
    np.testing.assert_allclose(servo.pose_error(C_o, W_G), from_points, atol=1e-9)
    with pytest.raises(ValueError, match="needs the position-based law"):
        Servo(HD, 0.05, law="image").pose_error(C_o, W_G)


def test_the_image_law_maps_its_motion_as_the_pose_chain_does_to_first_order_and_never_wraps():
    from labkit.kinematics import world_axes_pose

    servo = Servo(HD, 0.05, law="image")
    W_G = geometry.from_pose_vector([0.6, -0.15, 0.65, 0.2, 1.5, -0.1])
    turned_from = geometry.from_pose_vector([0.5, -0.1, 0.6, 0.0, 1.2, 0.3])
    turned = world_axes_pose(turned_from, [0.02, 0.0, -0.01, 0.3, -0.4, 0.2])  # axes that have turned
    rng = np.random.default_rng(3)
    for pose, start in ((W_G, W_G), (turned, turned_from)):
        for _ in range(5):
            d = rng.normal(0, 1e-4, 6)
            first_order = servo._twist_on_axes(d, pose, start)
            exact = servo._on_axes(geometry.from_pose_vector(d), pose, start)
            np.testing.assert_allclose(first_order, exact, atol=1e-7)  # second order in 1e-4
    # 4 rad about the optical axis: a turn past half a turn stays one.
    far = servo._twist_on_axes(np.array([0, 0, 0, 0, 0, 4.0]), W_G, W_G)
    axis = W_G[:3, :3] @ servo.gripper_H_camera[:3, :3] @ [0, 0, 1.0]
    np.testing.assert_allclose(far[3:], 4.0 * axis, atol=1e-12)


def test_the_blur_follows_the_mean_relative_motion_over_the_exposure():
    """The object moves along the camera's x axis: each grab's centroids are the spots'
    projections shifted by a constant twist over the exposure, whose speed is the
    relative position's change over the exposure, read on the run's exact continuous
    trace (a 1 ms grid) and the object's motion."""
    speed, exposure = 0.05, 0.01
    probe = pbvs.simulate(HD, HD, 0.05, duration=0.1, kinematics_check=False)
    d = probe.camera[0][:3, :3] @ [1.0, 0, 0]  # the camera's x on W's axes
    moving = [motion.Ramp(speed * d[i]) for i in range(3)] + [None] * 3
    r = pbvs.simulate(HD, HD, 0.05, n=5, duration=3.0, motion=moving, exposure=exposure, kinematics_check=False)
    t, axes = r.continuous(28)
    along = axes[:, :3] @ d
    camera, grid = vision.Camera.pal(), vision.DotGrid()
    for j in (3, 7, 15):
        k = int(round(r.t[j] / 0.001))
        rel_now, rel_before = speed * t[k] - along[k], speed * t[k - 10] - along[k - 10]
        twist = np.array([-(rel_now - rel_before) / exposure, 0, 0, 0, 0, 0])
        assert abs(twist[0]) > 1e-3  # the grab sees motion
        expected = camera.project_object(grid.centres(), r.relative[j])
        expected += vision.exposure_shift(camera, grid, r.relative[j], twist, exposure)
        np.testing.assert_allclose(r.points[j], expected, atol=1e-6)
    with pytest.raises(ValueError, match="exposure must be at most one tick"):
        pbvs.simulate(HD, HD, 0.05, exposure=0.03)


def test_spots_in_view_on_a_line_stop_the_run_not_raise():
    """An object that runs away across the image at 0.43 m/s: one row of five spots is
    the last in view, which gives no pose; the run stops there and says why."""
    probe = pbvs.simulate(HD, HD, 0.05, duration=0.1, kinematics_check=False)
    d = probe.camera[0][:3, :3] @ [0, 1.0, 0]  # the camera's y on W's axes
    away = [motion.Ramp(0.43 * d[i]) for i in range(3)] + [None] * 3
    r = pbvs.simulate(HD, HD, 0.01, duration=2.0, motion=away, kinematics_check=False)
    assert np.isfinite(r.points[-1]).all(axis=1).sum() == 5
    assert r.stopped.startswith("no pose from the spots in view") and "lie on a line" in r.stopped
