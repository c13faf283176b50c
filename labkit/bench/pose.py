"""``python -m labkit bench pose``: the pose from 25 points, against OpenCV's solvePnP.

On :data:`N_VIEWS` random views of the paper's 5×5 template (0.4 to 1.0 m, tilted up to
45°, any roll) seen by the 768×576 camera with lens distortion, the spots' centres are
projected and given Gaussian noise of :data:`NOISE` px. On the same points, in the same
run: :func:`labkit.vision.estimate_pose` (``"linear"``, the paper's linear solution, and
``"refined"``) against ``cv2.solvePnP`` with ``SOLVEPNP_IPPE`` (planar, closed form
then refined) and ``SOLVEPNP_ITERATIVE`` (Levenberg–Marquardt). Printed for each: the
time per pose (each view's best over :data:`ROUNDS` rounds, averaged over the views,
OpenCV on one thread) and the rms error of the translation, mm, and of the rotation,
degrees, against the true poses. Targets: the refined pose in at most
:data:`REFINED_TIME_TARGET`, and as accurate as ``SOLVEPNP_ITERATIVE``
(:data:`ACCURACY_TARGET`).
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from labkit import geometry
from labkit.bench import Measurement, benchmark

__all__ = ["pose", "measure", "N_VIEWS", "NOISE", "ROUNDS", "SEED", "REFINED_TIME_TARGET", "ACCURACY_TARGET"]

#: Views measured.
N_VIEWS = 200
#: Noise of the image points, px (σ): a good detector's centroid error in a real frame.
NOISE = 0.2
#: Timed rounds; each view keeps its best time.
ROUNDS = 5
#: Seed of the views and the noise.
SEED = 11
#: Target: time of one refined pose from 25 points, s.
REFINED_TIME_TARGET = 0.1e-3
#: Target: the refined pose's rms translation error over ITERATIVE's, x. Both minimise
#: the same pixel error; they differ only where each stops (a thousandth of it).
ACCURACY_TARGET = 1.001
#: The lens of the benchmark's camera (OpenCV's k1, k2, p1, p2, k3): a wide-angle lens's
#: barrel distortion, about 8 px at the image's corners.
DISTORTION = (-0.2, 0.05, 0.001, -0.001, 0.0)


def _views(n: int, seed: int):
    from labkit import vision

    rng = np.random.default_rng(seed)
    camera, target = vision.Camera.pal(dist=DISTORTION), vision.DotGrid()
    poses = [vision.random_target_pose(rng, rng.uniform(0.4, 1.0), np.radians(45), 0.05) for _ in range(n)]
    points = [camera.project_object(target.centres(), p) + rng.normal(0, NOISE, (target.n, 2)) for p in poses]
    return camera, target, poses, points


def _opencv(flag):
    def solve(uv, target, camera):
        _, rvec, tvec = cv2.solvePnP(target.centres(), uv, camera.K, camera.dist_coeffs, flags=flag)
        return geometry.from_pose_vector(np.concatenate([tvec.ravel(), rvec.ravel()]))
    return solve


def _errors(H, truth) -> tuple[float, float]:
    """Translation error, mm, and rotation error, deg."""
    angle, distance = geometry.transform_error(H, truth)
    return distance * 1e3, float(np.degrees(angle))


def measure(n: int = N_VIEWS, rounds: int = ROUNDS, seed: int = SEED) -> dict:
    """Time and accuracy of each method: ``{name: (seconds per pose, rms mm, rms deg)}``."""
    from labkit import vision

    camera, target, poses, points = _views(n, seed)
    methods = {
        "linear": lambda uv, t, c: vision.estimate_pose(uv, t, c, "linear"),
        "refined": lambda uv, t, c: vision.estimate_pose(uv, t, c),
        "IPPE": _opencv(cv2.SOLVEPNP_IPPE),
        "ITERATIVE": _opencv(cv2.SOLVEPNP_ITERATIVE),
    }
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        out = {}
        for name, solve in methods.items():
            solve(points[0], target, camera)  # compiles (or loads) the kernels
            best = np.full(n, np.inf)
            for _ in range(rounds):
                for k, uv in enumerate(points):
                    start = time.perf_counter()
                    solve(uv, target, camera)
                    best[k] = min(best[k], time.perf_counter() - start)
            err = np.array([_errors(solve(uv, target, camera), p) for uv, p in zip(points, poses)])
            out[name] = (float(best.mean()), *np.sqrt((err**2).mean(axis=0)).tolist())
    finally:
        cv2.setNumThreads(threads)
    return out


@benchmark("pose")
def pose() -> list[Measurement]:
    """Time and accuracy of estimate_pose and solvePnP on the same points."""
    run = measure(N_VIEWS, ROUNDS, SEED)
    lines = [Measurement.note(f"{N_VIEWS} views of the 5x5 template, 0.4-1.0 m, tilt <= 45 deg, distorted lens, "
                              f"points with noise {NOISE} px (seed {SEED})")]
    labels = {"linear": "labkit estimate_pose, linear", "refined": "labkit estimate_pose, refined",
              "IPPE": "cv2.solvePnP IPPE, 1 thread", "ITERATIVE": "cv2.solvePnP ITERATIVE, 1 thread"}
    for name, (seconds, mm, deg) in run.items():
        if name == "refined":
            lines.append(Measurement(f"{labels[name]}, per pose", seconds * 1e3, "ms",
                                     f"<= {REFINED_TIME_TARGET * 1e3:g} ms", seconds <= REFINED_TIME_TARGET))
        else:
            lines.append(Measurement(f"{labels[name]}, per pose", seconds * 1e3, "ms"))
        lines.append(Measurement("  rms translation error", mm, "mm"))
        lines.append(Measurement("  rms rotation error", deg, "deg"))
    ratio = run["refined"][1] / run["ITERATIVE"][1]
    lines.append(Measurement("refined translation error / ITERATIVE's", ratio, "x", f"<= {ACCURACY_TARGET:g} x",
                             ratio <= ACCURACY_TARGET))
    return lines
