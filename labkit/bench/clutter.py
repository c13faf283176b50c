"""``python -m labkit bench clutter``: grid detection in cluttered scenes, against OpenCV.

The scenes are :func:`labkit.vision.scenes.scene_set`'s: the paper's 5×5 template on a
white sheet, 0.6 to 1.2 m from the 768×576 camera, tilted up to 35°, any roll, anywhere
in the image, in front of ViSP's real photographs (a painting, a crowded group
photograph, an office desk, a cube with dots in front of posters), noise σ = 2 grey
levels and blur σ = 0.8 px over the whole frame. There are :data:`N_SCENES` of them, or
as many as the environment variable ``LABKIT_BENCH_CLUTTER_SCENES`` says (1 to
:data:`~labkit.vision.scenes.MAX_SCENES`), drawn from the seed :data:`SEED`.

On each scene, :func:`labkit.vision.detect_grid` and ``cv2.findCirclesGrid`` (symmetric
grid, OpenCV on one thread) are run and timed, each call on its own. In each of
:data:`ROUNDS` rounds, each side makes an untimed pass over all the scenes (which records
its answers, compiles or loads detect_grid's kernels and fills the caches the other side
evicted), then a timed one, as :mod:`labkit.bench.vision` does; each frame keeps its
best time. The default run takes about a minute.

A grid found is *right* when every point is within :data:`TOLERANCE` of the true centre
of the same spot, up to the grid's symmetry: for detect_grid, one of the square's four
rotations (:func:`labkit.vision.grid_rotations`, the orders it promises); for
findCirclesGrid, whose order on a symmetric grid may also be mirrored, any of the
square's eight symmetries.

Printed: the find rate of each; detect_grid's finds as a share of findCirclesGrid's
(target :data:`FOUND_RATIO_TARGET`); detect_grid's grids that are wrongly ordered or off
(target 0); the time per frame of each and the speed-up (target
:data:`SPEEDUP_TARGET`). Without the data set the benchmark prints why and measures
nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from labkit.bench import Measurement, benchmark

__all__ = ["ClutterRun", "measure", "scene_count", "clutter", "N_SCENES", "SEED", "ROUNDS", "TOLERANCE",
           "SCENES_ENV", "FOUND_RATIO_TARGET", "SPEEDUP_TARGET"]

#: Scenes measured by default.
N_SCENES = 200
#: Environment variable setting another number of scenes (a whole number, 1 to
#: :data:`labkit.vision.scenes.MAX_SCENES`; unset or empty: :data:`N_SCENES`).
SCENES_ENV = "LABKIT_BENCH_CLUTTER_SCENES"
#: Seed of the scenes; any fixed value makes them reproducible.
SEED = 2024
#: Timed rounds; each frame keeps its best time over them.
ROUNDS = 2
#: Largest distance of a detected point from its spot's true centre in a right grid, px.
TOLERANCE = 1.5
#: Target: detect_grid finds at least this share of the grids findCirclesGrid finds.
FOUND_RATIO_TARGET = 0.98
#: Target: detect_grid at least this many times faster than findCirclesGrid, x.
SPEEDUP_TARGET = 10.0

_SHAPE = (5, 5)


@dataclass(frozen=True)
class ClutterRun:
    """What :func:`measure` found on a set of scenes.

    Attributes
    ----------
    scenes : int
        Scenes measured.
    labkit_found, opencv_found : int
        Scenes in which detect_grid, findCirclesGrid returned a grid.
    labkit_right, labkit_wrong : int
        detect_grid's grids right and not (wrongly ordered or off by more than
        :data:`TOLERANCE`); they add up to ``labkit_found``.
    labkit_misordered : int
        Of ``labkit_wrong``, the grids whose every point is at a true centre, in the
        wrong order.
    opencv_right, opencv_off : int
        findCirclesGrid's grids at the true centres (any of the square's 8 orders) and
        not; they add up to ``opencv_found``.
    labkit_time, opencv_time : float
        Mean time per frame, s (each frame's best over the rounds).
    outcomes : tuple of str
        detect_grid's result on each scene: ``"right"``, ``"wrong"``, or the message of
        its :class:`~labkit.vision.GridNotFound`.
    """

    scenes: int
    labkit_found: int
    labkit_right: int
    labkit_wrong: int
    labkit_misordered: int
    opencv_found: int
    opencv_right: int
    opencv_off: int
    labkit_time: float
    opencv_time: float
    outcomes: tuple

    @property
    def labkit_rate(self) -> float:
        """Share of the scenes in which detect_grid found a grid, 0 to 1."""
        return self.labkit_found / self.scenes if self.scenes else float("nan")

    @property
    def opencv_rate(self) -> float:
        """Share of the scenes in which findCirclesGrid found a grid, 0 to 1."""
        return self.opencv_found / self.scenes if self.scenes else float("nan")

    @property
    def found_ratio(self) -> float:
        """detect_grid's finds over findCirclesGrid's (NaN when OpenCV found none)."""
        return self.labkit_found / self.opencv_found if self.opencv_found else float("nan")

    @property
    def speedup(self) -> float:
        """findCirclesGrid's time per frame over detect_grid's, x."""
        return self.opencv_time / self.labkit_time


def scene_count() -> int:
    """The number of scenes: ``LABKIT_BENCH_CLUTTER_SCENES``, or :data:`N_SCENES`.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If the variable is set to other than a whole number from 1 to
        :data:`labkit.vision.scenes.MAX_SCENES`.
    """
    from labkit.bench import count_setting
    from labkit.vision.scenes import MAX_SCENES

    return count_setting(SCENES_ENV, N_SCENES, 1, MAX_SCENES, "scenes")


def _symmetries() -> tuple[list, list]:
    """Orders of a 5×5 grid: detect_grid's four rotations, and all eight of the square."""
    from labkit.vision import grid_rotations

    rotations = grid_rotations(_SHAPE)
    return rotations, rotations + [r.reshape(_SHAPE).T.ravel() for r in rotations]


def _at_truth(points: np.ndarray, truth: np.ndarray, orders) -> bool:
    return any(np.linalg.norm(points - truth[p], axis=1).max() <= TOLERANCE for p in orders)


def _on_centres(points: np.ndarray, truth: np.ndarray) -> bool:
    """Whether every point is within the tolerance of some true centre, each of a different one."""
    d = np.linalg.norm(points[:, None, :] - truth[None, :, :], axis=2)
    nearest = d.argmin(axis=1)
    return bool((d.min(axis=1) <= TOLERANCE).all() and len(set(nearest.tolist())) == len(points))


def _labkit(image):
    from labkit.vision import GridNotFound, detect_grid

    try:
        return detect_grid(image, _SHAPE)
    except GridNotFound as exc:
        return str(exc)


def _opencv(image):
    ok, centres = cv2.findCirclesGrid(image, _SHAPE, flags=cv2.CALIB_CB_SYMMETRIC_GRID)
    return centres.reshape(-1, 2).astype(np.float64) if ok else None


def _timed(detect, images) -> tuple[list, np.ndarray]:
    """The answers of an untimed pass over ``images``, then the time of each call, s,
    in a second pass over the same images."""
    answers = [detect(image) for image in images]
    times = np.empty(len(images))
    for k, image in enumerate(images):
        start = time.perf_counter()
        detect(image)
        times[k] = time.perf_counter() - start
    return answers, times


def measure(scenes, rounds: int = ROUNDS) -> ClutterRun:
    """Run and time detect_grid and findCirclesGrid on ``scenes``, and judge their grids.

    Parameters
    ----------
    scenes : list of labkit.vision.scenes.Scene
        The scenes (their ``image`` and true ``centres``), at least one.
    rounds : int
        Timed rounds, >= 1; each frame keeps its best time.

    Returns
    -------
    ClutterRun

    Raises
    ------
    TypeError
        If ``rounds`` is not an integer.
    ValueError
        If ``scenes`` is empty or ``rounds`` below 1.
    """
    from labkit import _checks

    rounds = _checks.integer("rounds", rounds, minimum=1)
    if len(scenes) == 0:
        raise ValueError("scenes must hold at least one scene")
    images = [s.image for s in scenes]
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        t_lk = t_cv = np.full(len(images), np.inf)
        for _ in range(rounds):
            # Each timed pass follows an untimed one of the same side (its answers, kept:
            # they are the same every round), which compiles or loads detect_grid's
            # kernels and fills the caches the other side's pass evicted.
            cv, times = _timed(_opencv, images)
            t_cv = np.minimum(t_cv, times)
            lk, times = _timed(_labkit, images)
            t_lk = np.minimum(t_lk, times)
    finally:
        cv2.setNumThreads(threads)
    rotations, square = _symmetries()
    outcomes, misordered = [], 0
    for points, scene in zip(lk, scenes):
        if isinstance(points, str):
            outcomes.append(points)
        elif _at_truth(points, scene.centres, rotations):
            outcomes.append("right")
        else:
            outcomes.append("wrong")
            misordered += _on_centres(points, scene.centres)
    cv_found = [(p, s) for p, s in zip(cv, scenes) if p is not None]
    cv_right = sum(_at_truth(p, s.centres, square) for p, s in cv_found)
    return ClutterRun(len(scenes), outcomes.count("right") + outcomes.count("wrong"), outcomes.count("right"),
                      outcomes.count("wrong"), misordered, len(cv_found), cv_right, len(cv_found) - cv_right,
                      float(t_lk.mean()), float(t_cv.mean()), tuple(outcomes))


def _lines(run: ClutterRun) -> list[Measurement]:
    ratio_target = f">= {FOUND_RATIO_TARGET * 100:g} %"
    if run.opencv_found:
        ratio = Measurement("detect_grid finds / findCirclesGrid finds", run.found_ratio * 100, "%", ratio_target,
                            run.found_ratio >= FOUND_RATIO_TARGET)
    else:
        ratio = Measurement.note(f"detect_grid finds / findCirclesGrid finds: undefined, findCirclesGrid found "
                                 f"none (target {ratio_target})")
    return [
        Measurement("cv2.findCirclesGrid find rate", run.opencv_rate * 100, "%"),
        Measurement("labkit detect_grid find rate", run.labkit_rate * 100, "%"),
        ratio,
        Measurement(f"detect_grid grids wrongly ordered or off (> {TOLERANCE:g} px)", run.labkit_wrong, "grids",
                    "0", run.labkit_wrong == 0),
        Measurement("  of which at the true centres, wrongly ordered", run.labkit_misordered, "grids"),
        Measurement(f"findCirclesGrid grids off the true centres (> {TOLERANCE:g} px)", run.opencv_off, "grids"),
        Measurement("cv2.findCirclesGrid, 5x5, 768x576, 1 thread, per frame", run.opencv_time * 1e3, "ms"),
        Measurement("labkit detect_grid, same frames, per frame", run.labkit_time * 1e3, "ms"),
        Measurement("detect_grid speed-up over findCirclesGrid", run.speedup, "x", f">= {SPEEDUP_TARGET:g} x",
                    run.speedup >= SPEEDUP_TARGET),
    ]


@benchmark("clutter")
def clutter() -> list[Measurement]:
    """detect_grid and findCirclesGrid on seeded cluttered scenes: finds, wrong grids, time."""
    from labkit import vision
    from labkit.vision.scenes import scene_set

    n = scene_count()
    try:
        scenes = scene_set(vision.Camera.pal(), n, np.random.default_rng(SEED))
    except FileNotFoundError as exc:
        return [Measurement.note(f"skipped: {exc}")]
    head = Measurement.note(f"{n} scenes, 768x576: 5x5 grid on a sheet at 0.6-1.2 m, tilt <= 35 deg, in front of "
                            f"ViSP's photographs, noise 2, blur 0.8 (seed {SEED})")
    return [head] + _lines(measure(scenes))
