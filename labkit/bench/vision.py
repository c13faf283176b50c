"""``python -m labkit bench vision``: grid detection and tracking against OpenCV.

On one sequence of synthetic 768×576 frames of the paper's 5×5 template (noise σ = 2
grey levels, blur σ = 0.8 px, spots of about 19 px, the template tilted 25° and drifting
across the image as it would between vision samples), measured in the same run:

* :func:`labkit.vision.detect_grid` against ``cv2.findCirclesGrid`` (symmetric grid),
  both on every frame;
* one :class:`labkit.vision.GridTracker` update against ``detect_grid``.

OpenCV is limited to one thread for both sides (``cv2.setNumThreads(1)``), so neither
gains from the machine's cores. Each side is timed over the whole sequence, in rounds
that alternate the three, and the best round is kept (the least disturbed by other
work on the machine). Within a round each side's timed pass follows an untimed pass
over the same frames, so that no side pays for the caches the previous one filled
(findCirclesGrid's buffers evict the detector's matrices from the caches; the untimed
pass brings them back). The frames themselves are twenty different images, 8.8 MB in
all, more than the caches keep: each is read from memory, as a new camera frame would
be.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from labkit.bench import Measurement, benchmark

__all__ = ["frames", "vision"]

#: Targets, printed beside the measurements (checked only by ``bench --check``).
DETECT_SPEEDUP_TARGET = 40.0  # x, findCirclesGrid time / detect_grid time
TRACK_TIME_TARGET = 0.1e-3  # s per tracking update
#: Frames in the sequence and rounds of timing.
N_FRAMES = 20
ROUNDS = 15
#: Seed of the sequence's noise; any fixed value makes the frames reproducible.
SEED = 5


def frames(n: int = N_FRAMES, seed: int = SEED) -> list[np.ndarray]:
    """The benchmark's frames: the 5×5 template tilted 25°, drifting 1 px and turning
    0.3° a frame."""
    from labkit import vision

    rng = np.random.default_rng(seed)
    camera, target = vision.Camera.pal(), vision.DotGrid()
    out = []
    for k in range(n):
        pose = vision.target_pose(0.5, np.radians(25), 0.6, 0.3 + np.radians(0.3) * k,
                                  (-0.01 + 0.0005 * k, 0.005 - 0.0002 * k))
        out.append(vision.render(camera, target, pose, rng=rng, noise=2.0, blur=0.8).image)
    return out


def _per_frame(run, n_frames: int) -> float:
    start = time.perf_counter()
    run()
    return (time.perf_counter() - start) / n_frames


@benchmark("vision")
def vision() -> list[Measurement]:
    """Time detect_grid, findCirclesGrid and the tracker on the same frames."""
    from labkit import vision as V

    images = frames()
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        flags = cv2.CALIB_CB_SYMMETRIC_GRID
        found = [cv2.findCirclesGrid(img, (5, 5), flags=flags)[0] for img in images]
        if not all(found):
            raise RuntimeError(f"findCirclesGrid missed {found.count(False)} of the benchmark frames")
        for img in images:
            # Warm-up: fills the caches of window matrices, and compiles (or loads from
            # the disk cache) the detector's numba kernels, which is slow on a fresh
            # installation and must not count as detection time.
            V.detect_grid(img, (5, 5))

        def opencv():
            for img in images:
                cv2.findCirclesGrid(img, (5, 5), flags=flags)

        def labkit_detect():
            for img in images:
                V.detect_grid(img, (5, 5))

        def warm_then_time(run):
            run()
            return _per_frame(run, len(images))

        def labkit_track():
            tracker = V.GridTracker((5, 5))
            tracker.update(images[0])
            start = time.perf_counter()
            for img in images[1:]:
                update = tracker.update(img)
                if not update.complete:
                    raise RuntimeError("the tracker lost spots in the benchmark sequence")
            return (time.perf_counter() - start) / (len(images) - 1)

        t_cv = t_det = t_trk = float("inf")
        for _ in range(ROUNDS):
            t_cv = min(t_cv, warm_then_time(opencv))
            t_det = min(t_det, warm_then_time(labkit_detect))
            labkit_track()
            t_trk = min(t_trk, labkit_track())
    finally:
        cv2.setNumThreads(threads)

    speedup = t_cv / t_det
    return [
        Measurement("cv2.findCirclesGrid, 5x5, 768x576, 1 thread", t_cv * 1e3, "ms"),
        Measurement("labkit detect_grid, same frames", t_det * 1e3, "ms"),
        Measurement("detect_grid speed-up over findCirclesGrid", speedup, "x",
                    f">= {DETECT_SPEEDUP_TARGET:g} x", speedup >= DETECT_SPEEDUP_TARGET),
        Measurement("GridTracker.update, same frames", t_trk * 1e3, "ms",
                    f"<= {TRACK_TIME_TARGET * 1e3:g} ms", t_trk <= TRACK_TIME_TARGET),
        Measurement("tracking update speed-up over detect_grid", t_det / t_trk, "x"),
    ]
