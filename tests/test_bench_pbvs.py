"""``bench pbvs``: what it measures, on a few frames (its times are not checked here)."""

import numpy as np

from labkit import geometry, vision
from labkit.bench import pbvs as bench_pbvs
from labkit.servo import Servo


def test_the_frames_are_the_step_seen_by_the_camera():
    images, grippers, desired = bench_pbvs.frames(n=3)
    assert len(images) == len(grippers) == 3 and images[0].shape == (576, 768)
    # The first frame is the step: its pose, estimated, is 2 cm and 0.1 rad off the desired.
    points = vision.detect_grid(images[0], (5, 5), reference=Servo(desired, 0.05).desired_points)
    H = vision.estimate_pose(points, vision.DotGrid(), vision.Camera.pal())
    np.testing.assert_allclose(geometry.pose_vector(H @ geometry.inverse(desired)), bench_pbvs.STEP, atol=2e-3)


def test_every_way_of_running_a_period_is_timed(monkeypatch):
    times = bench_pbvs.measure(n=4, rounds=1)
    assert set(times) == {"position", "tracked", "image", "opencv"}
    assert all(0 < t < 1 for t in times.values())
    monkeypatch.setattr(bench_pbvs, "measure", lambda *a: times)
    lines = bench_pbvs.pbvs()
    targets = [line for line in lines if line.target]
    assert [line.unit for line in targets] == ["ms"] and targets[0].met in (True, False)
