"""``python -m labkit bench pbvs``: one vision and control period of the 6-DOF loop.

The frames are what the camera sees during a simulated 6-DOF step (:func:`labkit.pbvs.simulate`
from 2 cm and 6° off in all six coordinates, P control, T2 = 5·T1): the 5×5 template
rendered at each period's relative pose on the 768×576 camera, with noise σ = 2 grey
levels and optics blur σ = 0.8 px. Rendering is not timed. One period, timed over the
whole sequence in rounds (the best round kept, OpenCV on one thread), is:

* labkit, position-based: :func:`labkit.vision.detect_grid` (numbered like the
  previous frame's points), then :meth:`labkit.servo.Servo.error` (the pose, ΔH_C,
  ΔH_G, ΔH_G(W) on the six axes) and :meth:`~labkit.servo.Servo.step` (six
  controllers) — target :data:`CYCLE_TIME_TARGET`;
* the same with a :class:`labkit.vision.GridTracker` in place of the detection;
* labkit, image-based: the same detection and :class:`~labkit.servo.Servo` with
  ``law="image"`` (the interaction matrix and its pseudo-inverse instead of the pose);
* OpenCV: ``cv2.findCirclesGrid`` and ``cv2.solvePnP`` (``SOLVEPNP_ITERATIVE``), then
  the same chain from the pose (:meth:`~labkit.servo.Servo.pose_error`) and controllers.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from labkit.bench import Measurement, benchmark

__all__ = ["frames", "pbvs", "measure", "CYCLE_TIME_TARGET", "N_PERIODS", "ROUNDS", "SEED"]

#: Target: one vision and control period (detection, pose, control), s.
CYCLE_TIME_TARGET = 0.5e-3
#: Periods of the step (frames) and timed rounds.
N_PERIODS = 20
ROUNDS = 10
#: Seed of the frames' noise.
SEED = 13
#: The step the frames come from: 2 cm and 0.1 rad (about 6°) in every coordinate.
STEP = (0.02, -0.02, 0.02, 0.1, -0.1, 0.1)


def frames(n: int = N_PERIODS, seed: int = SEED):
    """The images of a simulated step, with the gripper's pose at each, and the desired pose.

    Returns
    -------
    (list of numpy.ndarray, list of numpy.ndarray, numpy.ndarray)
        The uint8 images, ᵂH_G at each (m), and H_d.
    """
    from labkit import geometry, pbvs, vision

    desired = vision.target_pose(0.5)
    run = pbvs.simulate(geometry.from_pose_vector(STEP) @ desired, desired, 0.05, n=5,
                        duration=n * 5 * 0.028, kinematics_check=False)
    rng = np.random.default_rng(seed)
    camera, target = vision.Camera.pal(), vision.DotGrid()
    images = [vision.render(camera, target, H, rng=rng, noise=2.0, blur=0.8).image for H in run.relative[:n]]
    C_G = geometry.inverse(run.gripper_H_camera)
    grippers = [W_C @ C_G for W_C in run.camera[:n]]
    return images, grippers, desired


def _periods(images, grippers, detect, servo) -> float:
    """Seconds per period of one pass over the sequence."""
    servo.reset(grippers[0])
    start = time.perf_counter()
    for image, W_G in zip(images, grippers):
        servo.step(servo.error(detect(image), W_G))
    return (time.perf_counter() - start) / len(images)


def measure(n: int = N_PERIODS, rounds: int = ROUNDS, seed: int = SEED) -> dict:
    """Seconds per period of each way: ``{"position", "tracked", "image", "opencv"}``."""
    from labkit import geometry, vision
    from labkit.servo import Servo

    images, grippers, desired = frames(n, seed)
    position, image_based = Servo(desired, 0.05), Servo(desired, 0.05, law="image")
    camera, target = vision.Camera.pal(), vision.DotGrid()
    last = {"points": position.desired_points}

    def detect(image):
        last["points"] = vision.detect_grid(image, (5, 5), reference=last["points"])
        return last["points"]

    def tracked_pass():
        tracker = vision.GridTracker((5, 5))
        return _periods(images, grippers, lambda img: tracker.update(img).points, position)

    def opencv_pass():
        position.reset(grippers[0])
        start = time.perf_counter()
        for image, W_G in zip(images, grippers):
            found, centres = cv2.findCirclesGrid(image, (5, 5), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
            if not found:
                raise RuntimeError("findCirclesGrid missed a frame of the benchmark sequence")
            _, r, t = cv2.solvePnP(target.centres(), centres.reshape(-1, 2), camera.K, camera.dist_coeffs,
                                   flags=cv2.SOLVEPNP_ITERATIVE)
            position.step(position.pose_error(geometry.from_pose_vector(np.r_[t.ravel(), r.ravel()]), W_G))
        return (time.perf_counter() - start) / len(images)

    ways = {
        "position": lambda: _periods(images, grippers, detect, position),
        "tracked": tracked_pass,
        "image": lambda: _periods(images, grippers, detect, image_based),
        "opencv": opencv_pass,
    }
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        best = {name: float("inf") for name in ways}
        for _ in range(rounds):
            for name, run in ways.items():
                last["points"] = position.desired_points
                run()  # warm: compiled kernels, caches
                last["points"] = position.desired_points
                best[name] = min(best[name], run())
    finally:
        cv2.setNumThreads(threads)
    return best


@benchmark("pbvs")
def pbvs() -> list[Measurement]:
    """One vision and control period of the 6-DOF loop, labkit's ways and OpenCV's."""
    t = measure(N_PERIODS, ROUNDS, SEED)
    return [
        Measurement.note(f"{N_PERIODS} frames of a simulated 6-DOF step, 768x576, 5x5 template, rendering "
                         f"not timed (seed {SEED})"),
        Measurement("labkit position-based: detect_grid + pose + six controllers", t["position"] * 1e3, "ms",
                    f"<= {CYCLE_TIME_TARGET * 1e3:g} ms", t["position"] <= CYCLE_TIME_TARGET),
        Measurement("labkit position-based with GridTracker", t["tracked"] * 1e3, "ms"),
        Measurement("labkit image-based: detect_grid + interaction matrix", t["image"] * 1e3, "ms"),
        Measurement("OpenCV findCirclesGrid + solvePnP ITERATIVE + the same chain, 1 thread",
                    t["opencv"] * 1e3, "ms"),
        Measurement("OpenCV period / labkit position-based period", t["opencv"] / t["position"], "x"),
    ]
